"""Sharp feature chains: CAD rims are found and kept, noise on organic shapes is not."""

import os

import numpy as np
import pytest
import trimesh
from quad.helpers import grid_square

from crosslift.core.topology import edge_topology
from crosslift.examples import barber_pole
from crosslift.field.constraints import sharp_edges
from crosslift.field.sharp_chains import (
    MAX_ROUGHNESS,
    MIN_CHAIN_QUADS,
    choose_sharp_edges,
    crowded_chains,
    faceted_share,
    feature_chains,
    sharp_chains,
)
from crosslift.mesh import from_arrays, load_mesh
from crosslift.quad.size import target_edge_length


def _box(extents=(2.0, 1.0, 1.5), subdiv=4):
    b = trimesh.creation.box(extents=extents)
    for _ in range(subdiv):
        b = b.subdivide()
    return from_arrays(b.vertices, b.faces)


def _noisy_sphere(sigma=0.02, subdivisions=3, seed=0):
    s = trimesh.creation.icosphere(subdivisions=subdivisions)
    rng = np.random.default_rng(seed)
    return from_arrays(s.vertices + s.vertex_normals * rng.normal(0, sigma, (len(s.vertices), 1)), s.faces)


def _default(m):
    return choose_sharp_edges(m.V, m.F, None, target_edge_length(m.V, m.F))


def _folded_strip(slopes):
    """A strip folded along the x axis: z = slope_i |y| in column i, one crease edge per column."""
    nx, ys = len(slopes), np.array([-2.0, -1.0, 0.0, 1.0, 2.0])
    X, Y = np.meshgrid(np.arange(nx, dtype=float), ys, indexing="ij")
    Z = np.asarray(slopes, dtype=float)[:, None] * np.abs(Y)
    V = np.stack([X, Y, Z], -1).reshape(-1, 3)
    idx = np.arange(V.shape[0]).reshape(nx, len(ys))
    a, b, c, d = idx[:-1, :-1].ravel(), idx[1:, :-1].ravel(), idx[1:, 1:].ravel(), idx[:-1, 1:].ravel()
    return from_arrays(V, np.concatenate([np.stack([a, b, c], 1), np.stack([a, c, d], 1)]))


def test_box_rims_are_twelve_chains_all_kept_by_default():
    m = _box()
    choice = _default(m)
    # 12 cube edges, each split in 16 by four subdivisions, joined at the 8 corners' ends
    assert len(choice.chains) == 12 and np.all(np.bincount(choice.chains.chain) == 16)
    assert choice.mode == "auto" and choice.kept.all()
    topo = edge_topology(m.F, len(m.V))
    assert set(choice.edges) == set(sharp_edges(m.V, m.F, 35.0, topo))
    assert np.allclose(choice.chains.median_angle, 90.0)
    assert choice.line() == "12 sharp chains (192 edges) constrained by default; --sharp-edges 0 turns it off"


def test_capped_cylinder_rims_are_two_closed_chains():
    V, F, _, _ = barber_pole()
    m = from_arrays(V, F)
    choice = _default(m)
    assert len(choice.chains) == 2 and choice.chains.closed.all() and choice.kept.all()
    # both rims: z = +-2, radius 1
    P = m.V[edge_topology(m.F, len(m.V)).edges[choice.edges].ravel()]
    assert np.allclose(np.abs(P[:, 2]), 2.0) and np.allclose(np.hypot(P[:, 0], P[:, 1]), 1.0)


def test_noisy_sphere_gets_no_default_constraints():
    m = _noisy_sphere()
    choice = _default(m)
    # the noise makes many edges sharper than 35 degrees (the paper's rule would pin them all) ...
    assert len(sharp_edges(m.V, m.F, 35.0)) > 50
    assert len(choice.chains.edges) > 50
    # ... but none lies in a long steady chain
    assert len(choice.edges) == 0 and not choice.kept.any()
    assert choice.line().startswith("no sharp feature chains")


def test_steady_crease_is_kept_and_a_flickering_one_is_not():
    steady = _folded_strip(np.full(24, 1.5))
    c = sharp_chains(steady.V, steady.F)
    assert len(c) == 1 and np.bincount(c.chain)[0] == 23 and c.roughness[0] < 1e-9
    assert feature_chains(c, 1.0, edge_topology(steady.F, len(steady.V))).all()
    # the fold flickers between two angles from one column to the next
    noisy = _folded_strip(np.tile([1.2, 1.5, 1.9], 8))
    c = sharp_chains(noisy.V, noisy.F)
    k = int(np.argmax(np.bincount(c.chain)))
    # the crease is as long a chain (the jumps add single sharp edges beside it), but rough
    assert np.bincount(c.chain)[k] == 23 and c.roughness[k] > MAX_ROUGHNESS
    assert not feature_chains(c, 1.0, edge_topology(noisy.F, len(noisy.V))).any()


def test_chains_short_against_the_quad_size_are_dropped():
    m = _box()
    topo = edge_topology(m.F, len(m.V))
    c = sharp_chains(m.V, m.F, topo=topo)
    longest = float(c.length.max())
    assert feature_chains(c, longest / MIN_CHAIN_QUADS * 0.99, topo).any()
    assert not feature_chains(c, longest / MIN_CHAIN_QUADS * 1.01, topo).any()


def test_short_steady_chain_between_features_is_kept():
    # a slab: the four short rims (0.1 long) are under 4 quads at h = 0.1 but join kept rims at both ends
    m = _box(extents=(2.0, 1.0, 0.1))
    topo = edge_topology(m.F, len(m.V))
    c = sharp_chains(m.V, m.F, topo=topo)
    short = c.length < MIN_CHAIN_QUADS * 0.1
    assert short.sum() == 4
    assert feature_chains(c, 0.1, topo).all()


def test_sharp_edges_zero_is_off_and_an_angle_is_the_papers_rule():
    m = _noisy_sphere()
    topo = edge_topology(m.F, len(m.V))
    off = choose_sharp_edges(m.V, m.F, 0.0, 1.0, topo)
    assert off.mode == "off" and len(off.edges) == 0
    on = choose_sharp_edges(m.V, m.F, 35.0, None, topo)
    assert on.mode == "angle" and np.array_equal(on.edges, sharp_edges(m.V, m.F, 35.0, topo))
    assert on.summary() == {"mode": "angle", "angle": 35.0, "edges": len(on.edges)}


def test_fandisk_rims_are_constrained_and_organic_meshes_get_none(shared_meshes):
    fandisk = load_mesh(os.path.join(shared_meshes, "fandisk.obj"))
    choice = _default(fandisk)
    # nearly all of its 716 edges above 35 degrees lie on the rims
    assert choice.kept.sum() >= 30 and len(choice.edges) >= 0.95 * len(choice.chains.edges)
    assert len(choice.guides) == 0
    for name in ("bunny.off", "cow.obj", "suzanne.obj"):
        m = load_mesh(os.path.join(shared_meshes, name))
        c = _default(m)
        assert len(c.chains.edges) > 100 and len(c.edges) == 0, name
        # the low-poly suzanne is faceted: its creases guide the field; the scans' do not
        assert (len(c.guides) == len(c.chains.edges)) == (name == "suzanne.obj"), name


def _prism(sections=8):
    p = trimesh.creation.cylinder(radius=1.0, height=2.0, sections=sections)
    return from_arrays(p.vertices, p.faces)


def test_a_low_poly_prism_is_faceted_and_its_creases_guide_the_field():
    m = _prism()
    choice = _default(m)
    topo = edge_topology(m.F, len(m.V))
    every = sharp_edges(m.V, m.F, 35.0, topo)
    # 8 side edges (45 degrees) and 16 rim edges (90): all of its bending, each edge many quads long
    assert len(every) == 24 and choice.faceted == pytest.approx(1.0)
    # no chain is long and steady enough (the rims have 8 edges), so none is held on quad edges ...
    assert len(choice.edges) == 0
    # ... but every crease guides the field
    assert set(choice.guides) == set(every) and set(choice.all_edges) == set(every)
    assert choice.line().startswith("faceted mesh (100% of its bending")
    assert choice.summary()["faceted_guides"] == 24


def test_smooth_and_cad_meshes_are_not_faceted():
    m = _noisy_sphere()
    choice = _default(m)
    assert choice.faceted < 0.5 and len(choice.guides) == 0
    # the box's rims are held chains, and its facets are finer than the quads
    box = _default(_box())
    assert len(box.guides) == 0 and box.kept.all()
    # a flat sheet has no bending at all
    V, F = grid_square()
    assert faceted_share(V, F, 0.1) == 0.0


def test_faceted_creases_constrain_the_field_but_are_not_quad_edges():
    from crosslift.pipeline import FieldOptions, geometric_field

    m = _prism()
    fr = geometric_field(m, "geometry", FieldOptions())
    assert fr.diagnostics["sharp_edges"] == 24
    assert fr.feature_edges is not None and len(fr.feature_edges) == 0
    # the faces along a side edge have a cross direction along it (the side's triangles)
    topo = edge_topology(m.F, len(m.V))
    side = [e for e in sharp_edges(m.V, m.F, 35.0, topo) if abs(np.diff(m.V[topo.edges[e], 2])[0]) > 1.0]
    assert len(side) == 8
    for e in side:
        d = m.V[topo.edges[e, 1]] - m.V[topo.edges[e, 0]]
        d /= np.linalg.norm(d)
        for f in topo.edge_faces[e]:
            c = abs(float(np.dot(fr.face_dirs[f], d)))
            # one of the cross's two axes lies along the edge
            assert min(abs(c), abs(1 - c)) < 1e-6
    # with --sharp-edges 0 nothing is constrained
    off = geometric_field(m, "geometry", FieldOptions(sharp_edges=0.0))
    assert off.diagnostics["sharp_edges"] == 0


def test_guides_that_would_pin_a_whole_turn_around_a_vertex_are_let_go():
    from crosslift.field.constraints import edge_constraints
    from crosslift.field.power_field import PowerFieldSolver
    from crosslift.field.sharp_chains import release_forced_singularities
    from crosslift.field.singularities import vertex_indices
    from crosslift.pipeline import run

    # a low-poly capsule: the faces along its 8 meridians, pinned to them, turn the cross by a
    # whole turn around each pole (index +1: a quad vertex of valence 0)
    t = trimesh.creation.capsule(height=2, radius=0.6, count=[8, 8])
    m = from_arrays(t.vertices, t.faces)
    choice = _default(m)
    assert choice.faceted >= 0.5 and len(choice.guides) > 0
    solver = PowerFieldSolver(m.V, m.F, 4)
    hf, hv, _ = edge_constraints(m.V, m.F, choice.guides, 4, topo=solver.topo)
    idx = vertex_indices(m.V, m.F, solver.solve(hard_faces=hf, hard_values=hv).field, 4,
                         geometry=solver.index_geometry)
    assert idx.max() > 0.3  # the poles
    n = len(choice.guides)
    release_forced_singularities(choice, m.V, m.F, solver)
    assert choice.released == n - len(choice.guides) and choice.released > 0
    if len(choice.guides):
        hf, hv, _ = edge_constraints(m.V, m.F, choice.guides, 4, topo=solver.topo)
        idx = vertex_indices(m.V, m.F, solver.solve(hard_faces=hf, hard_values=hv).field, 4,
                             geometry=solver.index_geometry)
        assert idx.max() <= 0.25 + 1e-9 and idx.min() >= -0.5 - 1e-9
    # the run meshes it (with the pinned poles the map gave no quads)
    r = run(m, report=False)
    assert r.metrics["quads"] > 500 and r.metrics["pure_quad"] and r.metrics["manifold"] and not r.metrics["holes"]
    sf = r.field.diagnostics["sharp_features"]
    assert sf["faceted_released"] == choice.released
    if not len(choice.guides):
        assert sf["line"].startswith("faceted mesh (66% of its bending") and "are let go" in sf["line"]


def test_a_valence_six_vertex_is_no_reason_to_let_guides_go(shared_meshes):
    # suzanne's guides give two index -1/2 vertices (valence 6 quad vertices): all 514 are kept
    from crosslift.field.power_field import PowerFieldSolver
    from crosslift.field.sharp_chains import release_forced_singularities

    m = load_mesh(os.path.join(shared_meshes, "suzanne.obj"))
    choice = release_forced_singularities(_default(m), m.V, m.F, PowerFieldSolver(m.V, m.F, 4))
    assert len(choice.guides) == 514 and choice.released == 0


def test_image_priors_get_no_faceted_guides(shared_meshes):
    m = load_mesh(os.path.join(shared_meshes, "suzanne.obj"))
    h = target_edge_length(m.V, m.F)
    assert len(choose_sharp_edges(m.V, m.F, None, h).guides) == 514
    off = choose_sharp_edges(m.V, m.F, None, h, faceted=False)
    assert len(off.guides) == 0 and len(off.edges) == 0 and off.faceted == pytest.approx(0.70, abs=0.01)


def _chamfered_prism(cut, length=4.0, nz=12):
    """A 4 x 4 square prism along z whose corner (4, 4) is chamfered by ``cut`` along x and y (the
    two chamfer rims ``cut * sqrt 2`` apart), caps fanned from their centres."""
    poly = np.array([(0, 0), (4, 0), (4, 4 - cut), (4 - cut, 4), (0, 4)], dtype=float)
    n = len(poly)
    zs = np.linspace(0.0, length, nz + 1)
    V = np.concatenate([np.column_stack([np.tile(poly, (nz + 1, 1)), np.repeat(zs, n)]),
                        [[*poly.mean(0), 0.0], [*poly.mean(0), length]]])
    ring = np.arange(nz + 1)[:, None] * n + np.arange(n)[None, :]
    a, b = ring[:-1], np.roll(ring[:-1], -1, axis=1)
    c, d = np.roll(ring[1:], -1, axis=1), ring[1:]
    side = np.concatenate([np.stack([a, b, c], -1).reshape(-1, 3), np.stack([a, c, d], -1).reshape(-1, 3)])
    lo, hi = len(V) - 2, len(V) - 1
    caps = np.concatenate([np.column_stack([np.full(n, lo), np.roll(ring[0], -1), ring[0]]),
                           np.column_stack([np.full(n, hi), ring[-1], np.roll(ring[-1], -1)])])
    return from_arrays(V, np.concatenate([side, caps]))


@pytest.mark.parametrize("cut, released", [(0.15, 1), (1.5, 0)])
def test_the_rims_of_a_chamfer_narrower_than_a_quad_are_not_both_held(cut, released):
    # the two rims of a chamfer 0.2 quads wide cannot lie on two integer iso-lines of one map: the
    # strip between them would round to no width (its triangles collapse, the map folds at its
    # ends and the quads there are lost); one of them is let go, the other rims all stay
    m = _chamfered_prism(cut)
    h = 1.0
    topo = edge_topology(m.F, len(m.V))
    chains = sharp_chains(m.V, m.F, topo=topo)
    kept = np.ones(len(chains), dtype=bool)
    out = crowded_chains(m.V, chains, kept, h, topo)
    assert int(out.sum()) == released
    if released:
        (c,) = np.flatnonzero(out)
        xy = m.V[topo.edges[chains.chain_edges(c)].ravel(), :2]
        # the released chain is one of the two chamfer rims, which run along z
        assert np.allclose(xy, xy[0]) and tuple(np.round(xy[0], 6)) in {(4.0, 4 - cut), (4 - cut, 4.0)}
    choice = choose_sharp_edges(m.V, m.F, None, h, topo)
    # the automatic choice (long steady chains at h) holds the same rims less the released one
    assert not np.isin(chains.chain_edges(c) if released else [], choice.edges).any()
