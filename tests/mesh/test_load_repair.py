"""Mesh input, validation and repair (crosslift.mesh)."""

import os

import numpy as np
import pytest
import trimesh
from PIL import Image

from crosslift.core.geometry import face_areas
from crosslift.errors import MeshError
from crosslift.mesh.load import from_arrays, load_mesh
from crosslift.mesh.repair import face_adjacency
from crosslift.mesh.report import mesh_report


def canonical(tris, decimals=9):
    """Faces as sorted tuples of rounded corner positions: compares meshes up to order."""
    return sorted(tuple(sorted(map(tuple, np.round(t, decimals) + 0.0))) for t in tris)


def consistent(F, n):
    _, _, same_dir, counts, _ = face_adjacency(F, n)
    return not np.any(same_dir) and np.all(counts <= 2)


def volume(V, F):
    return np.einsum("ij,ij->i", V[F[:, 0]], np.cross(V[F[:, 1]], V[F[:, 2]])).sum() / 6


def moebius(n=24):
    t = np.linspace(0, 2 * np.pi, n, endpoint=False)
    ring = np.stack([np.cos(t), np.sin(t), np.zeros(n)], 1)
    half = t / 2
    off = np.stack([np.cos(half) * np.cos(t), np.cos(half) * np.sin(t), np.sin(half)], 1) * 0.3
    V = np.concatenate([ring - off, ring + off])  # row 0 then row 1
    F = []
    for i in range(n):
        j = (i + 1) % n
        a, b = i, n + i
        # at the seam the strip comes back with its two rows swapped
        c, d = (j, n + j) if j else (n + j, j)
        F += [[a, c, d], [a, d, b]]
    return V, np.array(F)


# ------------------------------------------------------------------------- no repair


def test_clean_mesh_keeps_order_exactly():
    tm = trimesh.creation.icosphere(2)
    m = from_arrays(tm.vertices, tm.faces)
    assert m.repairs == []
    assert np.array_equal(m.V, tm.vertices) and np.array_equal(m.F, tm.faces)
    assert np.array_equal(m.face_map, np.arange(len(tm.faces)))


def test_shared_obj_with_uv_keeps_file_order(shared_meshes):
    path = os.path.join(shared_meshes, "spot", "spot_triangulated.obj")
    m = load_mesh(path)
    V = np.array([ln.split()[1:4] for ln in open(path) if ln.startswith("v ")], float)
    assert m.repairs == [] and np.array_equal(m.V, V)
    assert m.uv is not None and m.uv.shape == (len(m.F), 3, 2)


# ---------------------------------------------------------------------------- repairs


@pytest.mark.parametrize("scale", [1e-6, 1.0, 1e6])
def test_duplicate_vertices_merged_relative_to_scale(scale):
    tm = trimesh.creation.icosphere(2)
    V = tm.vertices * scale + scale * 3
    soup_V = V[tm.faces].reshape(-1, 3)
    rng = np.random.default_rng(0)
    soup_V = soup_V + rng.normal(scale=1e-12 * scale, size=soup_V.shape)  # float noise
    soup_F = np.arange(len(soup_V)).reshape(-1, 3)
    m = from_arrays(soup_V, soup_F)
    assert len(m.V) == len(tm.vertices) and len(m.F) == len(tm.faces)
    assert any("merged" in r for r in m.repairs)
    assert consistent(m.F, len(m.V)) and mesh_report(m).closed
    assert np.array_equal(m.face_map, np.arange(len(tm.faces)))


def test_close_but_distinct_vertices_are_not_merged():
    V = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1e-4, 1e-4, 1]], float)
    m = from_arrays(V, [[0, 1, 2], [0, 3, 1]])
    assert len(m.V) == 4 and m.repairs == []


def test_zero_area_and_duplicate_faces_dropped_with_face_map():
    tm = trimesh.creation.icosphere(1)
    V = np.concatenate([tm.vertices, [[5, 0, 0], [6, 0, 0], [7, 0, 0]]])
    n = len(tm.vertices)
    F = np.concatenate([
        [[n, n + 1, n + 2]],             # collinear: zero area
        tm.faces[:10],
        [[0, 0, 1]],                     # repeated vertex
        tm.faces[3:4, [1, 2, 0]],        # duplicate of face 3 (rotated)
        tm.faces[10:],
    ])
    m = from_arrays(V, F)
    assert len(m.F) == len(tm.faces)
    assert any("degenerate" in r and "2" in r for r in m.repairs)
    assert any("duplicate faces" in r for r in m.repairs)
    assert any("unreferenced" in r for r in m.repairs)
    # every output face is the input face face_map points to
    assert canonical(m.V[m.F]) == canonical(V[F[m.face_map]])
    assert np.all(np.isin(m.face_map, np.r_[1:11, 13:len(F)]))
    assert np.all(face_areas(m.V, m.F) > 0)


def test_inconsistent_orientation_fixed():
    tm = trimesh.creation.icosphere(2)
    rng = np.random.default_rng(1)
    F = tm.faces.copy()
    flip = rng.random(len(F)) < 0.3
    F[flip] = F[flip][:, ::-1]
    m = from_arrays(tm.vertices, F)
    assert consistent(m.F, len(m.V)) and volume(m.V, m.F) > 0
    assert np.array_equal(m.F, tm.faces)  # flipped back exactly
    assert any(f"flipped {flip.sum()} faces" in r for r in m.repairs)


def test_inside_out_closed_mesh_reversed():
    tm = trimesh.creation.icosphere(1)
    m = from_arrays(tm.vertices, tm.faces[:, ::-1])
    assert volume(m.V, m.F) > 0 and np.array_equal(m.F, tm.faces)
    assert any("inside-out" in r for r in m.repairs)


def test_open_surface_keeps_majority_orientation():
    tm = trimesh.creation.icosphere(2)
    keep = tm.triangles_center[:, 2] > 0.2  # a cap: open
    F = tm.faces[keep]
    F2 = F.copy()
    F2[:5] = F2[:5, ::-1]
    m = from_arrays(tm.vertices, F2)
    assert consistent(m.F, len(m.V))
    assert canonical(m.V[m.F]) == canonical(tm.vertices[F])
    assert any("flipped 5 faces" in r for r in m.repairs)


def test_bowtie_vertex_is_split():
    V = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [-1, 0, 0], [0, -1, 0.0]])
    F = np.array([[0, 1, 2], [0, 3, 4]])
    m = from_arrays(V, F)
    assert len(m.V) == 6 and any("split 1 non-manifold vertices" in r for r in m.repairs)
    assert len(np.intersect1d(m.F[0], m.F[1])) == 0
    assert np.array_equal(m.V[m.F], V[F])  # geometry unchanged
    assert np.array_equal(m.vertex_map[m.F], F)
    assert mesh_report(m).n_components == 2


def test_two_cubes_touching_at_a_corner():
    a = trimesh.creation.box()
    b = trimesh.creation.box()
    b.vertices += a.vertices.max(0) - b.vertices.min(0)  # share one corner
    V = np.concatenate([a.vertices, b.vertices])
    F = np.concatenate([a.faces, b.faces + len(a.vertices)])
    m = from_arrays(V, F)
    assert any("merged 1" in r for r in m.repairs) and any("split 1" in r for r in m.repairs)
    rep = mesh_report(m)
    assert rep.n_components == 2 and rep.genus == 0 and rep.euler_characteristic == 4


# ------------------------------------------------------------------------------ refusals


def test_non_manifold_edge_refused():
    V = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1.0]])
    F = np.array([[0, 1, 2], [1, 0, 3], [0, 1, 4]])
    with pytest.raises(MeshError, match="non-manifold edge"):
        from_arrays(V, F)


def test_moebius_strip_refused():
    V, F = moebius()
    with pytest.raises(MeshError, match="not orientable"):
        from_arrays(V, F)


@pytest.mark.parametrize("V,F,msg", [
    (np.zeros((0, 3)), np.zeros((0, 3), int), "mesh is empty"),
    ([[0, 0, 0], [1, 0, 0], [np.nan, 1, 0]], [[0, 1, 2]], "NaN or infinite"),
    ([[0, 0, 0], [1, 0, 0], [np.inf, 1, 0]], [[0, 1, 2]], "NaN or infinite"),
    ([[0, 0, 0], [1, 0, 0], [0, 1, 0]], [[0, 1, 3]], "index out of range"),
    ([[0, 0, 0], [1, 0, 0], [0, 1, 0]], [[0, 1, -1]], "index out of range"),
    ([[1, 1, 1], [1, 1, 1], [1, 1, 1]], [[0, 1, 2]], "no extent"),
    ([[0, 0, 0], [1, 0, 0], [2, 0, 0]], [[0, 1, 2]], "no valid faces"),
])
def test_bad_arrays_refused(V, F, msg):
    with pytest.raises(MeshError, match=msg):
        from_arrays(np.asarray(V, float), np.asarray(F))


def test_bad_shapes():
    with pytest.raises(MeshError, match=r"shape \(n, 3\)"):
        from_arrays(np.zeros((3, 2)), [[0, 1, 2]])
    with pytest.raises(MeshError, match=r"shape \(m, 3\)"):
        from_arrays(np.zeros((4, 3)), [[0, 1, 2, 3]])


# -------------------------------------------------------------------------------- report


@pytest.mark.parametrize("make,genus,loops,chi", [
    (lambda: trimesh.creation.icosphere(2), 0, 0, 2),
    (lambda: trimesh.creation.torus(1.0, 0.3, major_sections=24, minor_sections=8), 1, 0, 0),
    (lambda: trimesh.creation.annulus(0.5, 1.0, 1.0, sections=16), 1, 0, 0),
])
def test_report_topology(make, genus, loops, chi):
    tm = make()
    r = mesh_report(from_arrays(tm.vertices, tm.faces))
    assert (r.genus, r.n_boundary_loops, r.euler_characteristic) == (genus, loops, chi)
    assert r.closed and r.n_components == 1


def test_report_open_and_multi_component():
    tm = trimesh.creation.icosphere(2)
    band = np.abs(tm.triangles_center[:, 2]) < 0.5  # a band: two boundary loops
    a = from_arrays(tm.vertices, tm.faces[band])
    r = mesh_report(a)
    assert (r.n_boundary_loops, r.genus, r.euler_characteristic, r.closed) == (2, 0, 0, False)
    V = np.concatenate([tm.vertices, tm.vertices + 5])
    F = np.concatenate([tm.faces, tm.faces + len(tm.vertices)])
    r2 = mesh_report(from_arrays(V, F))
    assert r2.n_components == 2 and r2.euler_characteristic == 4 and r2.genus == 0
    assert np.allclose(r2.bbox_max, V.max(0)) and r2.diagonal == pytest.approx(np.linalg.norm(np.ptp(V, 0)))


def test_report_genus_of_shared_mesh(shared_meshes):
    r = mesh_report(load_mesh(os.path.join(shared_meshes, "fertility.off")))
    assert r.genus == 4 and r.closed and r.n_faces == 9000


# ---------------------------------------------------------------------------- file formats


def _textured_sphere():
    tm = trimesh.creation.icosphere(1)
    rng = np.random.default_rng(2)
    uv = rng.random((len(tm.vertices), 2))
    tex = (rng.random((8, 16, 3)) * 255).astype(np.uint8)
    tm.visual = trimesh.visual.TextureVisuals(uv=uv, image=Image.fromarray(tex))
    return tm, uv, tex


@pytest.mark.parametrize("ext", ["glb", "gltf", "ply", "obj"])
def test_textured_formats_keep_uv_and_texture(tmp_path, ext):
    tm, uv, tex = _textured_sphere()
    path = tmp_path / f"m.{ext}"
    tm.export(path)
    m = load_mesh(path)
    assert len(m.F) == len(tm.faces)
    assert canonical(m.V[m.F], 5) == canonical(tm.vertices[tm.faces], 5)  # files store float32
    assert m.uv is not None and m.uv.shape == (len(m.F), 3, 2)
    # every corner keeps the UV of its input vertex
    nearest = np.argmin(np.linalg.norm(m.V[m.F].reshape(-1, 1, 3) - tm.vertices[None], axis=2), axis=1)
    assert np.allclose(m.uv.reshape(-1, 2), uv[nearest], atol=1e-6)
    if ext == "ply":  # PLY stores no image (and no placeholder may be invented)
        assert m.texture is None
    else:
        assert m.texture is not None and np.array_equal(m.texture, tex)


@pytest.mark.parametrize("ext", ["stl", "off", "ply"])
def test_untextured_formats(tmp_path, ext):
    tm = trimesh.creation.icosphere(1)
    path = tmp_path / f"m.{ext}"
    tm.export(path)
    m = load_mesh(path)
    assert len(m.V) == len(tm.vertices) and len(m.F) == len(tm.faces)
    assert canonical(m.V[m.F], 5) == canonical(tm.vertices[tm.faces], 5)  # files store float32
    if ext == "stl":  # STL stores a triangle soup: the duplicates are merged
        assert any("merged" in r for r in m.repairs)
    else:
        assert m.repairs == [] and np.allclose(m.V, tm.vertices, atol=1e-6) and np.array_equal(m.F, tm.faces)


def test_obj_polygons_negative_indices_and_missing_uv(tmp_path):
    p = tmp_path / "poly.obj"
    p.write_text(
        "# a quad, a pentagon and a triangle\n"
        "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\n"
        "vt 0 0\nvt 1 0\nvt 1 1\nvt 0 1\n"
        "f 1/1 2/2 3/3 4/4\n"
        "v 2 0 0\nv 2 1 0\nv 1.5 1.5 0\n"
        "  f -6 -3 -2 -1 -5\n"        # relative: vertices 2 5 6 7 3 (leading blanks allowed)
        "v 0 -1 0\n"
        "f 1 -1 2\n"                  # no texture coordinates here: no UVs at all
    )
    m = load_mesh(p)
    assert len(m.F) == 2 + 3 + 1
    assert list(m.face_map) == [0, 0, 1, 1, 1, 2]
    assert any("triangulated 2 polygons" in r for r in m.repairs)
    assert m.uv is None
    assert np.array_equal(m.F[2], [1, 4, 5]) and np.array_equal(m.F[5], [0, 7, 1])
    assert face_areas(m.V, m.F).sum() == pytest.approx(1 + 1.25 + 0.5)


def test_obj_with_uv_and_mtl_texture(tmp_path):
    tex = (np.random.default_rng(3).random((4, 4, 3)) * 255).astype(np.uint8)
    Image.fromarray(tex).save(tmp_path / "t.png")
    (tmp_path / "m.mtl").write_text("newmtl a\nmap_Kd t.png\n")
    (tmp_path / "m.obj").write_text(
        "mtllib m.mtl\nv 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nvt 1 0\nvt 0 1\nusemtl a\nf 1/1 2/2 3/-1\n"
    )
    m = load_mesh(tmp_path / "m.obj")
    assert np.array_equal(m.uv[0], [[0, 0], [1, 0], [0, 1]])
    assert np.array_equal(m.texture, tex)
    other = (np.zeros((2, 2, 3))).astype(np.uint8)
    Image.fromarray(other).save(tmp_path / "o.png")
    assert np.array_equal(load_mesh(tmp_path / "m.obj", texture=tmp_path / "o.png").texture, other)


def test_shared_polygon_mesh(shared_meshes):
    m = load_mesh(os.path.join(shared_meshes, "spot", "spot_control_mesh.obj"))
    # 160 quads + 16 pentagons + 4 triangles
    assert len(m.F) == 160 * 2 + 16 * 3 + 4 and m.face_map.max() == 179
    assert mesh_report(m).genus == 0


@pytest.mark.parametrize("name,content,msg", [
    ("missing.obj", None, "not found"),
    ("m.xyz", "1 2 3\n", "unsupported mesh format '.xyz'"),
    ("empty.obj", "", "is empty"),
    ("empty.off", "", "is empty"),
    ("nofaces.obj", "v 0 0 0\nv 1 0 0\n", "no triangles could be read"),
    ("badv.obj", "v 0 0 zero\nf 1 2 3\n", "line 1: malformed 'v' line"),
    ("badf.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 x\n", "line 4: malformed 'f' line"),
    ("zero.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 0 1 2\n", "index out of range"),
    ("corrupt.ply", b"ply\x00\x01garbage" * 50, "cannot read mesh"),
    ("corrupt.glb", bytes(range(256)) * 8, "cannot read mesh"),
    ("corrupt.stl", bytes(range(256)) * 3, "no triangles could be read|cannot read mesh"),
])
def test_bad_files_refused(tmp_path, name, content, msg):
    p = tmp_path / name
    if isinstance(content, bytes):
        p.write_bytes(content)
    elif content is not None:
        p.write_text(content)
    with pytest.raises(MeshError, match=msg):
        load_mesh(p)


def test_folder_refused(tmp_path):
    d = tmp_path / "d.obj"
    d.mkdir()
    with pytest.raises(MeshError, match="folder"):
        load_mesh(d)


def test_teapot_bad_input_handled(shared_meshes):
    # several components, non-manifold parts: either repaired or refused with a MeshError
    try:
        m = load_mesh(os.path.join(shared_meshes, "teapot.obj"))
    except MeshError as exc:
        assert "non-manifold" in str(exc) or "orientable" in str(exc)
    else:
        assert consistent(m.F, len(m.V))


def test_folded_fin_faces_dropped_and_double_sided_triangle_kept_once():
    # two quads that overlap in the triangle (0, 2, 3) with opposite orientation
    V = np.array([[0, 0, 0], [1, -1, 0], [1, 0, 0], [0.5, 0.5, 0], [-0.5, 1, 0.0]])
    quads = [[0, 1, 2, 3], [0, 3, 2, 4]]
    F = np.array([[q[0], q[k], q[k + 1]] for q in quads for k in (1, 2)])
    m = from_arrays(V, F)
    assert any("2 coincident faces of opposite orientation" in r for r in m.repairs)
    assert len(m.F) == 2 and consistent(m.F, len(m.V))
    one = from_arrays(V[:3], [[0, 1, 2], [0, 2, 1]])
    assert len(one.F) == 1 and any("dropped 1 duplicate faces" in r for r in one.repairs)


def test_shared_suzanne_is_repaired(shared_meshes):
    m = load_mesh(os.path.join(shared_meshes, "suzanne.obj"))
    assert consistent(m.F, len(m.V)) and any("fins" in r for r in m.repairs)
    assert mesh_report(m).n_components == 3  # head and two eyes


@pytest.mark.parametrize("n", [10, 3_000_000])
def test_row_keys_identify_equal_rows(n):
    from crosslift.mesh.repair import _row_keys

    T = np.array([[1, 2, 3], [3, 2, 1], [1, 2, 3], [n - 1, 0, 5]])
    k = _row_keys(T, n)
    assert k[0] == k[2] and len(np.unique(k)) == 3


@pytest.mark.parametrize("name", ["spot/spot_triangulated.obj", "cow.obj"])
def test_fast_obj_reader_agrees_with_general_reader(shared_meshes, name, monkeypatch):
    import crosslift.io.obj as obj
    import crosslift.mesh.load as cm

    path = os.path.join(shared_meshes, name)
    assert obj.read_obj_arrays(open(path, "rb").read()) is not None  # the fast path is taken
    fast = cm._read_obj(path)
    monkeypatch.setattr(obj, "read_obj_arrays", lambda data: None)
    slow = cm._read_obj(path)
    for a, b in zip(fast[:3], slow[:3]):
        assert (a is None and b is None) or np.array_equal(a, b)
    assert np.array_equal(fast[4], slow[4]) and fast[5:] == slow[5:]


@pytest.mark.parametrize("body", [
    "v 0 0 0\nv 1 0 0\nv 0 1 0\nf -3 -2 -1\n",           # relative indices
    "v 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nf 1/1 2 3\n",     # mixed corners: no UVs
    "v 0 0 0 1 0 0\nv 1 0 0 1 0 0\nv 0 1 0 1 0 0\nf 1 2 3\n",  # vertex colours
    "v 0 0 0\nv 1 0 0\nv 0 1 0\n\tf 1 2 3\n",             # indented record
])
def test_obj_variants_fall_back_to_the_general_reader(tmp_path, body):
    p = tmp_path / "m.obj"
    p.write_text(body)
    m = load_mesh(p)
    assert len(m.F) == 1 and np.array_equal(m.V[m.F[0]], [[0, 0, 0], [1, 0, 0], [0, 1, 0]])
    assert m.uv is None
