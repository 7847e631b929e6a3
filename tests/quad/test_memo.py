"""The seamless map's memo (crosslift.quad.memo): a map that reuses an earlier map's matrix
pieces is the fresh map, bit for bit; another singularity set or cut is made fresh."""

import numpy as np
import pytest

from crosslift.field.power_field import smoothest_field
from crosslift.quad.extract import extract_quads
from crosslift.quad.memo import MapMemo, map_key
from crosslift.quad.seamless import parameterize
from quad.helpers import icosphere


@pytest.fixture(scope="module")
def ellipsoid():
    V, F = icosphere(3)
    V = V * np.array([1.0, 1.0, 2.5])
    return V, F, smoothest_field(V, F).field


def turned(V, F, P, angle):
    """``P`` with every cross turned by ``angle(centroids)`` (a power field turns 4 times as much)."""
    return P * np.exp(4j * angle(V[F].mean(1)))


def same_map(a, b):
    return (np.array_equal(a.uv, b.uv) and np.array_equal(a.cut_edges, b.cut_edges)
            and np.array_equal(a.singular_vertices, b.singular_vertices) and np.array_equal(a.flipped, b.flipped))


def test_a_map_of_a_turned_field_with_the_same_singularities_reuses_the_pieces_and_is_the_fresh_map(ellipsoid):
    V, F, P = ellipsoid
    memo = MapMemo()
    first = parameterize(V, F, P, target_quads=300, memo=memo)
    assert not first.diagnostics["map_kept"] and memo.misses == 1
    # a stroke's change: the crosses turned a little, smoothly, everywhere
    P2 = turned(V, F, P, lambda c: 0.03 * np.sin(2.0 * c[:, 2]))
    again = parameterize(V, F, P2, h=first.h, memo=memo)
    fresh = parameterize(V, F, P2, h=first.h)
    assert again.diagnostics["map_kept"] and memo.hits == 1
    assert not fresh.diagnostics["map_kept"]
    # the field did change the map, and the kept pieces changed nothing of it
    assert not np.array_equal(again.uv, first.uv)
    assert same_map(again, fresh)
    qa, qf = extract_quads(again), extract_quads(fresh)
    assert np.array_equal(qa.Q, qf.Q) and np.array_equal(qa.Vq, qf.Vq)


def test_another_singularity_set_makes_the_map_fresh(ellipsoid):
    V, F, P = ellipsoid
    memo = MapMemo()
    first = parameterize(V, F, P, target_quads=300, memo=memo)
    # turned by the azimuth: a whole turn around each tip changes the indices there
    P2 = turned(V, F, P, lambda c: np.arctan2(c[:, 1], c[:, 0]))
    again = parameterize(V, F, P2, h=first.h, memo=memo)
    fresh = parameterize(V, F, P2, h=first.h)
    assert not np.array_equal(again.singular_vertices, first.singular_vertices)
    assert not again.diagnostics["map_kept"] and memo.hits == 0 and memo.misses == 2
    assert same_map(again, fresh)


def test_another_edge_length_is_another_entry(ellipsoid):
    V, F, P = ellipsoid
    memo = MapMemo(entries=1)
    a = parameterize(V, F, P, target_quads=300, memo=memo)
    parameterize(V, F, P, h=0.9 * a.h, memo=memo)
    assert memo.misses == 2 and len(memo.states) == 1  # the oldest is let go
    b = parameterize(V, F, P, h=a.h, memo=memo)
    assert memo.misses == 3 and not b.diagnostics["map_kept"] and same_map(a, b)


def test_map_key_tells_dtype_shape_and_values_apart():
    x = np.arange(6, dtype=np.int64)
    assert map_key(x) == map_key(x.copy())
    assert map_key(x) != map_key(x.astype(np.int32))
    assert map_key(x) != map_key(x.reshape(2, 3))
    assert map_key(x, np.float64(1.0)) != map_key(x, np.float64(1.0 + 1e-12))


def test_above_the_dense_limit_the_schur_complement_is_not_kept_and_the_map_is_the_same(ellipsoid, monkeypatch):
    import crosslift.quad.rounding as rounding

    V, F, P = ellipsoid
    monkeypatch.setattr(rounding, "MEMO_DENSE_MAX", 0)
    memo = MapMemo()
    first = parameterize(V, F, P, target_quads=300, memo=memo)
    state = next(iter(memo.states.values()))
    assert state.schur is None and state.sigma is None and state.relaxed is not None
    again = parameterize(V, F, P, h=first.h, memo=memo)
    assert again.diagnostics["map_kept"] and same_map(again, first)
