"""The quad count asked for (issue 15): calibration of the edge length."""

import numpy as np
import pytest

from crosslift.field.power_field import smoothest_field
from crosslift.quad.count import COUNT_ACCEPT, COUNT_RERUNS, count_error, next_edge_length, quads_for_count
from quad.helpers import icosphere, torus


def test_a_tie_on_the_count_narrows_the_bracket_instead_of_repeating_a_try():
    # two edge lengths gave 228: the next try lies between the nearer one and the 266 side
    tries = [[0.2374, 266], [0.2449, 228], [0.2404, 228]]
    h = next_edge_length(tries, 250)
    assert 0.2374 < h < 0.2404


def test_next_edge_length_scales_with_the_square_root_then_the_secant():
    assert next_edge_length([[1.0, 900]], 1000) == pytest.approx(np.sqrt(0.9))
    # a count that goes exactly with h^-3: the secant lands on it
    c = 1000.0

    def count(h):
        return c * h ** -3.0

    tries = [[1.0, count(1.0)], [0.9, count(0.9)]]
    h = next_edge_length(tries, 2000)
    assert count(h) == pytest.approx(2000)
    # the slope is kept within [-4, -1]: a flat step of the count does not send h anywhere
    h = next_edge_length([[1.0, 950], [0.99, 950]], 1000)
    assert 0.9 < h < 0.99
    # bracketed (a noisy count: the smaller h gave fewer quads): between the closest on each side
    tries = [[0.1877, 372], [0.1810, 364], [0.1647, 434]]
    h = next_edge_length(tries, 400)
    assert 0.1647 < h < 0.1877
    lo, hi = np.log(0.1647), np.log(0.1877)
    assert lo + 0.1 * (hi - lo) <= np.log(h) <= hi - 0.1 * (hi - lo)


@pytest.mark.parametrize("shape", ["sphere", "torus"])
def test_the_count_lands_within_five_percent(shape, solver_backend):
    V, F = icosphere(3) if shape == "sphere" else torus()
    power = smoothest_field(V, F).field
    for asked in (150, 400):
        param, q, rec = quads_for_count(V, F, power, asked)
        assert rec["got"] == len(q.Q) and param.diagnostics["count"] is rec
        assert len(rec["tries"]) <= 1 + COUNT_RERUNS
        counts = [got for _, got in rec["tries"]]
        within = [abs(count_error(got, asked)) <= COUNT_ACCEPT for got in counts]
        # a try within 5 % is kept where one was made (try_rank)
        assert rec["got"] in counts and (abs(rec["error"]) <= COUNT_ACCEPT) == any(within), rec
        if shape == "sphere":
            assert any(within), rec
            continue
        # The torus's count is a step function of the edge length with steps of whole rings of
        # quads: its grid closes around both cycles, one ring around the tube is 2 pi r / h, about
        # 7 quads (5 % of 150), one along it 2 pi R / h, about 21 (14 %). The greedy integer
        # rounding of the map breaks near-ties by the last bits of the factorization, so CHOLMOD
        # and SuperLU can round the same edge length a ring apart: at 150 quads the first h gives
        # 153 quads with CHOLMOD, 167 with SuperLU, whose next tries give 142 (12 singularities
        # each time). A count within 5 % then need not exist at any h, and what the calibration
        # promises is: a count within 5 %, or the asked count bracketed (tries above and below
        # it) with none of them within 5 % (the count jumps over the band around it).
        if not any(within):
            assert min(counts) < asked < max(counts), rec


def test_no_rerun_when_asked_for_none():
    V, F = icosphere(3)
    power = smoothest_field(V, F).field
    _, q, rec = quads_for_count(V, F, power, 150, reruns=0)
    assert len(rec["tries"]) == 1 and rec["got"] == len(q.Q)


def test_a_try_within_five_percent_without_folds_beats_a_closer_one():
    from types import SimpleNamespace

    from crosslift.quad.count import try_rank

    Vq = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [2, 0, 0], [2, 1, 0]], float)
    good = SimpleNamespace(Vq=Vq, Q=np.array([[0, 1, 2, 3], [1, 4, 5, 2]] * 48))  # 96 quads, 4 % short
    folded = SimpleNamespace(Vq=Vq, Q=np.array([[0, 1, 2, 3], [1, 5, 4, 2]] * 50))  # 100 quads, one inverted
    far = SimpleNamespace(Vq=Vq, Q=np.array([[0, 1, 2, 3]] * 90))  # 10 % short
    ranks = sorted([(try_rank(q, 100), name) for q, name in ((good, "good"), (folded, "folded"), (far, "far"))])
    assert [name for _, name in ranks] == ["good", "folded", "far"]


def test_fallback_shares_and_broken_quads():
    from types import SimpleNamespace

    from crosslift.quad.count import FALLBACK_SHARES, fallback_shares, is_broken

    assert fallback_shares(1.0) == list(FALLBACK_SHARES)
    assert fallback_shares(0.5) == [0.5 * f for f in FALLBACK_SHARES]
    assert fallback_shares(0.0) == [0.0] and fallback_shares(1.0, curl_reduction=False) == [1.0]
    good = dict(Q=np.zeros((4, 4), int), is_pure_quad=True, is_manifold=True, has_holes=False)
    assert not is_broken(SimpleNamespace(**good))
    for bad in ({"has_holes": True}, {"is_pure_quad": False}, {"is_manifold": False}):
        assert is_broken(SimpleNamespace(**{**good, **bad}))
    assert not is_broken(SimpleNamespace(**{**good, "Q": np.zeros((0, 4), int), "has_holes": True}))


def test_only_the_kept_try_is_improved_and_the_choice_is_that_of_the_eager_rank(monkeypatch):
    from types import SimpleNamespace

    import crosslift.quad.count as count

    Vq = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [2, 0, 0], [2, 1, 0]], float)
    flat, folded = np.array([[0, 1, 2, 3], [1, 4, 5, 2]]), np.array([[0, 1, 2, 3], [1, 5, 4, 2]])
    # (quad pairs, what the improvement leaves): the raw quads are never inverted
    plans = {1.0: (45, flat), 2.0: (50, folded), 3.0: (47, flat), 4.0: (49, folded)}
    finished = []

    def quads(Q, finish=None):
        return SimpleNamespace(Vq=Vq, Q=Q, finish=finish, diagnostics={})

    def make(h):
        pairs, improved = plans[h]

        def finish():
            finished.append(h)
            return quads(np.tile(improved, (pairs, 1)))

        return SimpleNamespace(h=h, diagnostics={}), quads(np.tile(flat, (pairs, 1)), finish)

    hs = iter([2.0, 3.0, 4.0])
    monkeypatch.setattr(count, "next_edge_length", lambda tries, target: next(hs))
    param, q, rec = count.calibrate_count(make, 100, 1.0, reruns=3)
    # 90 quads (10 % off): on; 100: within the tolerance but folded once improved: on; 94; 98 (folded)
    assert [t[1] for t in rec["tries"]] == [90, 100, 94, 98]
    eager = min(plans, key=lambda h: (count.try_rank(quads(np.tile(plans[h][1], (plans[h][0], 1))), 100), h))
    assert param.h == eager and q.finish is None and len(q.Q) == 2 * plans[eager][0]
    # within 5 % all tries are folded: the closest (100) is kept; 90 and 94 quads were never improved
    assert eager == 2.0 and sorted(set(finished)) == [2.0, 4.0]
