"""The working mesh of the quad stages: topology kept, field carried, quads back on the input;
small inputs unchanged; the memory guard refuses in one line."""

import numpy as np
import pytest
import trimesh

from crosslift.core.geometry import directions_to_power, field_directions
from crosslift.errors import SolveError
from crosslift.mesh.load import from_arrays
from crosslift.pipeline import FieldOptions, geometric_field, mesh_quads
from crosslift.quad import memory
from crosslift.quad.relax import ClosestPoints
from crosslift.quad.working_mesh import (
    carry_field_to_finer,
    project_to_surface,
    simplify_mesh,
    topology_signature,
    transfer_field,
)


def torus(major=64, minor=32):
    t = trimesh.creation.torus(major_radius=1.0, minor_radius=0.35, major_sections=major, minor_sections=minor)
    return from_arrays(t.vertices, t.faces)


def plane(n=60):
    x, y = np.meshgrid(np.linspace(0, 1, n + 1), np.linspace(0, 1, n + 1))
    V = np.c_[x.ravel(), y.ravel(), np.zeros(x.size)]
    i = np.arange(n)[:, None] * (n + 1) + np.arange(n)[None, :]
    i = i.ravel()
    F = np.r_[np.c_[i, i + 1, i + n + 2], np.c_[i, i + n + 2, i + n + 1]]
    return from_arrays(V, F)


def test_topology_signature_analytic():
    s = trimesh.creation.icosphere(2)
    assert topology_signature(s.vertices, s.faces) == (2, 1, 0)
    t = torus(16, 8)
    assert topology_signature(t.V, t.F) == (0, 1, 0)
    p = plane(4)
    assert topology_signature(p.V, p.F) == (1, 1, 1)
    two = np.r_[s.faces, s.faces + len(s.vertices)]
    assert topology_signature(np.r_[s.vertices, s.vertices + 3], two) == (4, 2, 0)


@pytest.mark.parametrize("make", [torus, plane])
def test_simplify_keeps_topology_and_size(make):
    m = make()
    target = len(m.F) // 6
    wm = simplify_mesh(m.V, m.F, target)
    assert topology_signature(wm.V, wm.F) == topology_signature(m.V, m.F)
    assert 0.8 * target <= len(wm.F) <= 1.2 * target
    # on the input surface (the quadric placement stays within a small fraction of the size)
    d2, _ = ClosestPoints(m.V, m.F).squared_distance(wm.V)
    assert np.sqrt(d2.max()) < 0.02 * m.diagonal
    if make is plane:  # the boundary stays the square's boundary
        b = wm.V[np.abs(wm.V[:, :2] - 0.5).max(1) > 0.5 - 1e-9]
        assert len(b) >= 4 and np.allclose(wm.V[:, 2], 0)


def test_transfer_field_keeps_world_direction():
    # a field along a fixed world direction (0.5 rad) on a plane
    m = plane(40)
    d = np.tile([np.cos(0.5), np.sin(0.5), 0.0], (len(m.F), 1))
    p = directions_to_power(m.V, m.F, d)
    wm = simplify_mesh(m.V, m.F, len(m.F) // 5)
    pw = transfer_field(m.V, m.F, p, wm.V, wm.F)
    np.testing.assert_allclose(np.abs(pw), 1.0)
    dw = field_directions(wm.V, wm.F, pw)
    ang = np.degrees(np.arctan2(dw[:, 1], dw[:, 0]) - 0.5) % 90
    assert np.all(np.minimum(ang, 90 - ang) < 1e-6)


def test_transfer_field_on_a_curved_surface():
    # the field along the torus' big circles, carried to a coarser torus, stays along them
    m = torus(96, 32)
    c = m.V[m.F].mean(1)
    along = np.c_[-c[:, 1], c[:, 0], np.zeros(len(c))]
    along /= np.linalg.norm(along, axis=1, keepdims=True)
    p = directions_to_power(m.V, m.F, along)
    wm = simplify_mesh(m.V, m.F, len(m.F) // 6)
    pw = transfer_field(m.V, m.F, p, wm.V, wm.F)
    cw = wm.V[wm.F].mean(1)
    ref = np.c_[-cw[:, 1], cw[:, 0], np.zeros(len(cw))]
    err = np.degrees(np.angle(pw * np.conj(directions_to_power(wm.V, wm.F, ref)))) / 4
    assert np.percentile(np.abs(err), 95) < 3.0


def test_carry_field_to_finer_keeps_the_direction_and_the_side_of_a_thin_slab():
    # a slab 0.02 thick: the field along x on top, along the diagonal below, from a coarse copy
    coarse = trimesh.creation.box(extents=[1.0, 1.0, 0.02]).subdivide().subdivide().subdivide()
    fine = coarse.subdivide().subdivide()
    Vc, Fc = np.asarray(coarse.vertices), np.asarray(coarse.faces)
    V, F = np.asarray(fine.vertices), np.asarray(fine.faces)

    def field(V, F):
        from crosslift.core.geometry import face_normals

        top = face_normals(V, F)[:, 2] > 0.5
        d = np.where(top[:, None], [1.0, 0.0, 0.0], [np.cos(0.3), np.sin(0.3), 0.0])
        return directions_to_power(V, F, d), face_normals(V, F)[:, 2]

    pc, _ = field(Vc, Fc)
    want, nz = field(V, F)
    got = carry_field_to_finer(Vc, Fc, pc, V, F)
    flat = np.abs(nz) > 0.5  # top and bottom (the slab's rim has its own planes)
    np.testing.assert_allclose(np.abs(got), 1.0)
    err = np.degrees(np.abs(np.angle(got[flat] * np.conj(want[flat])))) / 4
    assert np.max(err) < 1e-6


def test_project_to_surface():
    s = trimesh.creation.icosphere(3)
    cp = ClosestPoints(s.vertices, s.faces)
    P = np.random.default_rng(0).normal(size=(50, 3)) * 0.3 + 0.0
    P = P / np.linalg.norm(P, axis=1, keepdims=True) * 1.05
    C, fi = project_to_surface(P, cp)
    d2, _ = cp.squared_distance(C)
    assert d2.max() < 1e-20 and fi.min() >= 0 and fi.max() < len(s.faces)


@pytest.fixture(scope="module")
def torus_field():
    m = torus(96, 48)
    return m, geometric_field(m, "curvature", FieldOptions())


def test_working_mesh_quads_lie_on_the_input(torus_field):
    m, fr = torus_field
    param, q = mesh_quads(m.V, m.F, fr.power, working_mesh="on", triangles_per_quad=4, quads=300)
    wmd = param.diagnostics["working_mesh"]
    assert wmd["faces"] < len(m.F) and wmd["input_faces"] == len(m.F)
    assert q.is_pure_quad and q.is_manifold and not q.has_holes
    d2, _ = ClosestPoints(m.V, m.F).squared_distance(q.Vq)
    assert np.sqrt(d2.max()) < 1e-9 * m.diagonal
    assert q.vertex_face.max() < len(m.F)
    assert 200 < len(q.Q) < 450


def test_auto_leaves_small_inputs_unchanged(torus_field):
    m, fr = torus_field
    a = mesh_quads(m.V, m.F, fr.power, working_mesh="auto", quads=1500)[1]
    b = mesh_quads(m.V, m.F, fr.power, working_mesh="off", quads=1500)[1]
    assert np.array_equal(a.Q, b.Q) and np.array_equal(a.Vq, b.Vq)


def test_memory_guard_refuses_in_one_line(torus_field, monkeypatch):
    m, fr = torus_field
    fits, need, have = memory.check_memory(10**6, available=2**30)
    assert not fits and need == memory.BYTES_PER_FACE * 10**6 and have == 2**30
    assert memory.check_memory(100, available=2**30)[0]
    monkeypatch.setattr(memory, "available_memory", lambda: 10 * 2**20)
    with pytest.raises(SolveError) as e:
        mesh_quads(m.V, m.F, fr.power, working_mesh="off", quads=300)
    msg = str(e.value)
    assert "\n" not in msg and "decimate the mesh to about" in msg and f"{len(m.F)} triangles" in msg
    # with auto, a solve that does not fit goes to the working mesh, and that one must fit too
    monkeypatch.setattr(memory, "available_memory", lambda: int(memory.BYTES_PER_FACE * 3000 / memory.HEADROOM))
    param, q = mesh_quads(m.V, m.F, fr.power, working_mesh="auto", triangles_per_quad=4, quads=300)
    assert param.diagnostics["working_mesh"]["faces"] <= 3000 and q.is_manifold


def test_bad_options():
    from crosslift.errors import InputError

    m = plane(4)
    p = np.ones(len(m.F), complex)
    with pytest.raises(InputError, match="working mesh mode"):
        mesh_quads(m.V, m.F, p, working_mesh="maybe")
    with pytest.raises(InputError, match="triangles-per-quad"):
        mesh_quads(m.V, m.F, p, triangles_per_quad=0)


def test_symbolic_reuse_gives_the_same_factor():
    import scipy.sparse as sp

    from crosslift.core.linsolve import HermitianSolver, available_backends

    if "cholmod" not in available_backends():
        pytest.skip("CHOLMOD (cvxopt) not installed")
    rng = np.random.default_rng(1)
    n = 300
    L = sp.diags([-1, 2.5, -1], [-1, 0, 1], shape=(n, n)).tocsr()
    b = rng.normal(size=n)
    first = HermitianSolver(L, backend="cholmod")
    L2 = L + sp.diags(rng.random(n))  # same pattern, other values (a stiffened system)
    second = HermitianSolver(L2, backend="cholmod", reuse=first)
    fresh = HermitianSolver(L2, backend="cholmod")
    assert second.reused_symbolic and not fresh.reused_symbolic
    assert np.array_equal(second.solve(b), fresh.solve(b))
    with pytest.raises(RuntimeError, match="handed over"):
        first.solve(b)
    # another pattern: analysed afresh
    third = HermitianSolver(sp.identity(n, format="csr") * 2.0, backend="cholmod", reuse=second)
    assert not third.reused_symbolic and np.allclose(third.solve(b), b / 2)


@pytest.mark.parametrize("backend", ["cholmod", "superlu"])
def test_inverse_form_matches_dense_solves(backend):
    import scipy.sparse as sp

    from crosslift.core.linsolve import HermitianSolver, available_backends

    if backend not in available_backends():
        pytest.skip(f"{backend} not installed")
    A = sp.random(400, 400, density=0.01, random_state=1)
    A = (A @ A.T + sp.identity(400) * 0.5).tocsr()
    B = sp.random(400, 70, density=0.03, random_state=2).tocsc()
    s = HermitianSolver(A, backend=backend)
    ref = B.T @ np.linalg.solve(A.toarray(), B.toarray())
    np.testing.assert_allclose(s.inverse_form(B), ref, atol=1e-10 * np.abs(ref).max())


def test_cli_working_mesh_options(tmp_path, capsys):
    from crosslift.cli import main

    mesh = tmp_path / "t.obj"
    t = trimesh.creation.icosphere(1)
    t.export(mesh)
    code = main(["run", str(mesh), "-o", str(tmp_path / "out"), "--prior", "smooth", "--triangles-per-quad", "0"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and err[-1].startswith("crosslift: error: --triangles-per-quad must be positive")
    with pytest.raises(SystemExit):
        main(["run", str(mesh), "-o", str(tmp_path / "out"), "--working-mesh", "sometimes"])


def test_a_simplifier_that_gives_up_hands_over_to_the_next(monkeypatch):
    """libigl's qslim returns empty arrays when it gives up (seen on a 1M-triangle decimated
    scan): the next simplifier is used and the reason recorded, no IndexError."""
    import igl

    m = torus()
    monkeypatch.setattr(igl, "qslim", lambda V, F, n: (np.zeros((0, 0)), np.zeros((0, 0), np.int32)))
    wm = simplify_mesh(m.V, m.F, len(m.F) // 6, methods=("fast-then-qslim", "fast-simplification"))
    assert wm.method == "fast-simplification"
    assert any("fast-then-qslim: returned no triangles" in t for t in wm.tried)
    assert topology_signature(wm.V, wm.F) == topology_signature(m.V, m.F)
