"""Even quad sizes: the target scale corrected towards the quads per area asked for."""

import numpy as np
import pytest

from crosslift.core.geometry import directions_to_power, face_areas
from crosslift.quad.seamless import parameterize
from quad.helpers import annulus, constant_field, grid_square


def map_density(p):
    """(m,) map area over surface area of every triangle of a parameterization, and the areas."""
    A = face_areas(p.V, p.F)
    c = p.uv[..., 0] + 1j * p.uv[..., 1]
    det = 0.5 * (np.conj(c[:, 1] - c[:, 0]) * (c[:, 2] - c[:, 0])).imag / A
    return det, A


def weighted_cv(x, w):
    mean = np.sum(w * x) / w.sum()
    return float(np.sqrt(np.sum(w * (x - mean) ** 2) / w.sum()) / mean)


def radial_annulus():
    V, F = annulus(n_r=16, n_t=96, r0=1.0, r1=3.0)
    c = V[F].mean(1)
    return V, F, directions_to_power(V, F, np.c_[c[:, 0], c[:, 1], np.zeros(len(c))])


def test_a_uniform_field_on_a_plane_is_left_as_it_is():
    V, F = grid_square(12)
    P = constant_field(V, F, [1.0, 0.0, 0.0])
    p0 = parameterize(V, F, P, target_quads=36, size_uniformity=0.0)
    p1 = parameterize(V, F, P, target_quads=36, size_uniformity=1.0)
    assert p0.diagnostics["even_sizes"] is None
    even = p1.diagnostics["even_sizes"]
    assert even["mismatch_before"] < 1e-6 and even["mismatch_after"] < 1e-6
    det, _ = map_density(p1)
    assert np.allclose(det, det.mean(), rtol=1e-6)
    assert np.allclose(p0.uv, p1.uv, atol=1e-6)


def test_the_radial_field_of_an_annulus_gets_even_sizes():
    # the curl reduction integrates the radial cross conformally, to log z: quads per area go
    # with 1 / r^2, 9x more on the inner rim than on the outer one; evened, the map stretches
    # the rings radially instead
    V, F, P = radial_annulus()
    r = np.linalg.norm(V[F].mean(1), axis=1)
    cv = {}
    for u in (0.0, 1.0):
        p = parameterize(V, F, P, target_quads=1200, size_uniformity=u)
        det, A = map_density(p)
        assert np.all(det > 0)
        cv[u] = weighted_cv(det, A)
        inner, outer = det[r < 1.3].mean(), det[r > 2.6].mean()
        if u == 0.0:
            assert inner / outer > 4.0, inner / outer  # 5.9 measured (9 in the limit)
        else:
            assert inner / outer < 2.5, inner / outer  # 1.85 measured
    assert cv[1.0] < 0.4 * cv[0.0], cv


def test_a_share_between_removes_part_of_the_mismatch():
    V, F, P = radial_annulus()
    p = parameterize(V, F, P, target_quads=1200, size_uniformity=0.5)
    even = p.diagnostics["even_sizes"]
    assert 0.2 * even["mismatch_before"] < even["mismatch_after"] < 0.8 * even["mismatch_before"]


def test_size_uniformity_out_of_range_is_refused():
    from crosslift.errors import InputError
    from crosslift.pipeline.options import QuadOptions

    with pytest.raises(InputError, match="size-uniformity"):
        QuadOptions(size_uniformity=1.5).validate()


def test_broken_even_quads_are_made_again_with_less_even_sizes(monkeypatch):
    import crosslift.quad.count as qc

    V, F = grid_square(12)
    P = constant_field(V, F, [1.0, 0.0, 0.0])
    real = qc.extract_quads
    shares = []

    def extract(param, **kw):
        q = real(param, **kw)
        share = param.diagnostics["even_sizes"]["share"] if param.diagnostics["even_sizes"] else 0.0
        shares.append(share)
        q.has_holes = share > 0.6  # the map at the full share has a hole
        return q

    monkeypatch.setattr(qc, "extract_quads", extract)
    param, q = qc.map_and_quads(V, F, P, target_quads=36, size_uniformity=1.0)
    assert shares == [1.0, 0.9, 0.5] and not q.has_holes and param.diagnostics["even_sizes"]["share"] == 0.5
    # every share broken: the last (the curl reduction's sizes) is returned
    def broken(param, **kw):
        q = extract(param, **kw)
        q.has_holes = True
        return q

    monkeypatch.setattr(qc, "extract_quads", broken)
    shares.clear()
    param, q = qc.map_and_quads(V, F, P, target_quads=36, size_uniformity=1.0)
    assert shares == [1.0, 0.9, 0.5, 0.0] and q.has_holes and param.diagnostics["even_sizes"] is None


def test_the_default_evens_the_sizes():
    # no size_uniformity given: the default (1) evens the annulus' radial map as share 1 does
    from crosslift.quad.seamless import SIZE_UNIFORMITY

    assert SIZE_UNIFORMITY == 1.0
    V, F, P = radial_annulus()
    p = parameterize(V, F, P, target_quads=1200)
    assert p.diagnostics["even_sizes"]["share"] == 1.0
    det, _ = map_density(p)
    r = np.linalg.norm(V[F].mean(1), axis=1)
    assert det[r < 1.3].mean() / det[r > 2.6].mean() < 2.5


def test_an_ellipsoid_at_the_default_has_more_even_quads_than_without():
    # an elongated ellipsoid with the smoothest field's 8 singularities: the conformal scale
    # makes the quads by the tips much smaller than those of the middle (area CV 0.65, largest
    # to smallest 19x); the default evens them (0.48, 9x) and keeps the mesh pure quad
    from crosslift.evaluate.quality import quad_metrics
    from crosslift.field.power_field import smoothest_field
    from crosslift.quad.count import map_and_quads
    from quad.helpers import icosphere

    V, F = icosphere(3)
    V = V * np.array([1.0, 1.0, 2.5])
    P = smoothest_field(V, F).field
    out = {}
    for kw in ({}, {"size_uniformity": 0.0}):
        _, q = map_and_quads(V, F, P, target_quads=400, **kw)
        assert q.is_pure_quad and q.is_manifold and not q.has_holes
        out[bool(kw)] = quad_metrics(q.Vq, q.Q, V, F)
    even, before = out[False], out[True]
    assert even.area_cv < 0.8 * before.area_cv, (even.area_cv, before.area_cv)
    assert even.area_p99_p1 < 0.6 * before.area_p99_p1, (even.area_p99_p1, before.area_p99_p1)
    assert even.irregular == before.irregular == 8
    assert even.sj_min > 0
