"""Grain boundaries by held rims (crosslift.field.transitions): a capped cylinder whose body
field runs along helical stripes at an angle to its two rims, the rims held on quad edges."""

import numpy as np
import pytest

from crosslift.core.geometry import tangent_basis, to_complex
from crosslift.core.topology import edge_indices, edge_topology
from crosslift.evaluate.quality import face_scaled_jacobian
from crosslift.examples import barber_pole
from crosslift.field.constraints import sharp_edge_constraints
from crosslift.field.power_field import PowerFieldSolver
from crosslift.field.singularities import vertex_indices
from crosslift.field.transitions import transition_constraints
from crosslift.quad.extract import extract_quads
from crosslift.quad.seamless import parameterize

H = 0.15


def helix_case(pitch_deg: float):
    """The barber pole's capped cylinder (radius 1, rims at z = +-2, hard rim constraints) with
    a body field along helices ``pitch_deg`` above the horizontal (soft constraints)."""
    V, F, _, _ = barber_pole(sections=48, rings=30)
    hf, hv, rim_edges = sharp_edge_constraints(V, F, 35.0)
    bx, by, n = tangent_basis(V, F)
    c = V[F].mean(1)
    th = np.arctan2(c[:, 1], c[:, 0])
    a = np.radians(pitch_deg)
    t = np.cos(a) * np.stack([-np.sin(th), np.cos(th), 0 * th], 1) + np.sin(a) * np.array([0, 0, 1.0])
    z = to_complex(t, bx, by)
    body = np.setdiff1d(np.flatnonzero(np.abs(n[:, 2]) < 0.5), hf)
    solver = PowerFieldSolver(V, F)
    target = (z[body] / np.abs(z[body])) ** 4
    power = solver.solve(body, target, np.ones(len(body)), hard_faces=hf, hard_values=hv).field
    return V, F, solver, hf, hv, rim_edges, body, target, power


def rim_length_on_quad_edges(Vq, Q):
    # on the rim polygon (48 sides): its chords come within cos(pi / 48) of the axis
    rim = (np.abs(np.abs(Vq[:, 2]) - 2) < 1e-6) & (np.hypot(Vq[:, 0], Vq[:, 1]) > np.cos(np.pi / 48) - 1e-6)
    e = np.unique(np.sort(np.stack([Q, np.roll(Q, -1, 1)], -1).reshape(-1, 2), 1), axis=0)
    e = e[rim[e].all(1)]
    return float(np.linalg.norm(Vq[e[:, 0]] - Vq[e[:, 1]], axis=1).sum())


def quads(V, F, power, rims, held=None):
    p = parameterize(V, F, power, h=H, feature_edges=rims, held_faces=held)
    q = extract_quads(p)
    return np.asarray(q.Vq), np.asarray(q.Q)


@pytest.mark.parametrize("pitch", [30.0, 43.7])
def test_strips_turn_the_grid_from_the_helix_to_the_rims(pitch):
    V, F, solver, hf, hv, rim_edges, body, target, power = helix_case(pitch)
    topo = edge_topology(F, len(V))
    rims = topo.edges[rim_edges]
    along = solver.solve(hard_faces=hf, hard_values=hv).field
    faces, values, info = transition_constraints(V, F, topo, power, along, rim_edges, H)
    # both rims, body side: the turn measured, the unstrained count of dislocations
    turned = [s for s in info["sides"] if s["dislocations"]]
    assert len(turned) == 2
    for s in turned:
        assert s["turn_deg"] == pytest.approx(pitch, abs=2.0) and s["coherence"] > 0.95
        length = 48 * 2 * np.sin(np.pi / 48)
        a = np.radians(s["turn_deg"])
        assert s["dislocations"] == round(length / H * (np.cos(a) + np.sin(a) - 1))
    new = ~np.isin(faces, hf)
    hard = np.r_[hf, faces[new]]
    soft = np.setdiff1d(body, hard)
    rebuilt = solver.solve(soft, target[np.searchsorted(body, soft)], np.ones(len(soft)), hard_faces=hard,
                           hard_values=np.r_[hv, values[new]]).field
    # the strips give the field +1/4 / -1/4 pairs, index sum unchanged (a sphere: 2)
    idx = vertex_indices(V, F, rebuilt)
    assert idx.sum() == pytest.approx(2.0)
    assert np.sum(idx < 0) >= sum(s["dislocations"] for s in turned) - 4
    Vq, Q = quads(V, F, rebuilt, rims, held=np.unique(faces))
    # the rims are quad-edge loops all the way round, and the quads square
    assert rim_length_on_quad_edges(Vq, Q) == pytest.approx(2 * length, rel=0.01)
    assert face_scaled_jacobian(Vq, Q).mean() > 0.97
    # the map's dipole removal (radius one quad) keeps the pairs only where the strips are held
    kept = parameterize(V, F, rebuilt, h=H, feature_edges=rims, held_faces=np.unique(faces))
    removed = parameterize(V, F, rebuilt, h=H, feature_edges=rims)
    assert kept.diagnostics["field_dipoles_removed"] == 0 < removed.diagnostics["field_dipoles_removed"]
    # without the strips the same rims shear the body's quads
    Vq0, Q0 = quads(V, F, power, rims)
    assert rim_length_on_quad_edges(Vq0, Q0) == pytest.approx(2 * length, rel=0.01)
    assert face_scaled_jacobian(Vq0, Q0).mean() < 0.93


def test_no_strip_where_the_field_follows_the_rims():
    V, F, _, _ = barber_pole(sections=48, rings=30)
    hf, hv, rim_edges = sharp_edge_constraints(V, F, 35.0)
    solver = PowerFieldSolver(V, F)
    along = solver.solve(hard_faces=hf, hard_values=hv).field
    topo = edge_topology(F, len(V))
    faces, values, info = transition_constraints(V, F, topo, along, along, rim_edges, H)
    assert len(faces) == 0 and len(values) == 0
    assert len(info["sides"]) == 4 and all(s["turn_deg"] < 1 for s in info["sides"])
    # a field beyond that turns along the loop (a whole turn round the cylinder) has no one turn
    c = V[F].mean(1)
    spun = along * np.exp(1j * np.arctan2(c[:, 1], c[:, 0]))
    f2, _, info2 = transition_constraints(V, F, topo, spun, along, rim_edges, H)
    assert len(f2) == 0 and all(s["coherence"] < 0.5 for s in info2["sides"])
    # open chains fix no period: no strip either
    half = rim_edges[V[topo.edges[rim_edges]][:, :, 1].min(1) > 0]
    assert len(transition_constraints(V, F, topo, along, along, half, H)[0]) == 0
    assert len(transition_constraints(V, F, topo, along, along, edge_indices(topo, np.zeros((0, 2), int)), H)[0]) == 0


def test_field_file_keeps_the_strip_faces(tmp_path):
    from crosslift.errors import InputError
    from crosslift.io.fieldfiles import FieldData, load_field, save_field

    V, F, _, _ = barber_pole(sections=12, rings=4)
    dirs = np.tile([1.0, 0, 0], (len(F), 1))
    power = np.ones(len(F), complex)
    strips = np.array([3, 5, 8])
    save_field(tmp_path / "f.npz", FieldData(V, F, dirs, power, np.zeros(0, int), np.zeros(0), transition_faces=strips))
    assert np.array_equal(load_field(tmp_path / "f.npz").transition_faces, strips)
    save_field(tmp_path / "g.npz", FieldData(V, F, dirs, power, np.zeros(0, int), np.zeros(0)))
    assert load_field(tmp_path / "g.npz").transition_faces is None
    save_field(tmp_path / "bad.npz", FieldData(V, F, dirs, power, np.zeros(0, int), np.zeros(0),
                                               transition_faces=np.array([len(F)])))
    with pytest.raises(InputError, match="transition_faces .* must be face indices below"):
        load_field(tmp_path / "bad.npz")
