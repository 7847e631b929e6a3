"""``crosslift run`` / ``quad`` / ``eval`` with the input's attributes and the output formats:
a textured two-material box keeps its UVs, materials and texture; quads written as OBJ, PLY,
OFF and glTF/GLB by extension."""

import json

import numpy as np
import pytest
import textured
from scipy.spatial import cKDTree

from crosslift.cli import main
from crosslift.io.polymesh import read_polygon_mesh
from crosslift.mesh.load import load_mesh

FAST = ["--picture-resolution", "32", "--quads", "300"]


@pytest.fixture(scope="module")
def box_run(tmp_path_factory):
    d = tmp_path_factory.mktemp("box")
    src = textured.write_box_obj(str(d), n=8)
    out = d / "out"
    code = main(["run", src, "-o", str(out), "--feature-lines", "materials,seams", "--quiet", *FAST])
    return dict(dir=d, src=src, out=out, code=code)


def test_run_keeps_uvs_materials_and_texture(box_run, capsys):
    out = box_run["out"]
    assert box_run["code"] == 0
    text = (out / "quads.obj").read_text()
    assert text.count("usemtl ") >= 2 and "mtllib quads.mtl" in text and "\nvt " in text
    assert (out / "checker.png").read_bytes() == (box_run["dir"] / "checker.png").read_bytes()
    assert (out / "quads_textured.png").stat().st_size > 0 and "quads_textured.png" in (out / "report.html").read_text()
    assert "map_Kd checker.png" in (out / "quads.mtl").read_text()
    # read back as any mesh: the quads' texture at their corners is the input's there
    q = load_mesh(str(out / "quads.obj"), repair=False)
    assert q.materials == ["bottom", "top"] and q.texture is not None
    side = textured.side_of(q.V[q.F].mean(1))
    want = np.concatenate([textured.atlas_uv(q.V[q.F[i]], side[i]) for i in range(len(q.F))])
    got = q.uv.reshape(-1, 2)
    np.testing.assert_allclose(got, want, atol=1e-8)
    assert np.array_equal(textured.sample(q.texture, got), textured.sample(textured.checker(), want))
    # the material border: top quads above it, bottom ones below
    z = q.V[q.F][..., 2]
    top = q.face_material == q.materials.index("top")
    assert np.all(z[top] >= textured.BORDER_Z - 1e-9) and np.all(z[~top] <= textured.BORDER_Z + 1e-9)


@pytest.mark.parametrize("ext", ["ply", "off", "glb", "gltf"])
def test_quad_writes_the_format_of_the_extension_and_eval_reads_it(box_run, ext, capsys):
    out = box_run["out"]
    target = box_run["dir"] / f"q.{ext}"
    rc = main(["quad", box_run["src"], "--field", str(out / "field.npz"), "-o", str(target), "--quads", "300",
               "--feature-lines", "materials,seams", "--no-pictures", "--quiet"])
    text = capsys.readouterr().out
    assert rc == 0, text
    Vq, faces = read_polygon_mesh(str(target))
    ref_V, ref_Q = read_polygon_mesh(str(out / "quads.obj"))
    if ext in ("glb", "gltf"):
        assert "glTF has no quads" in text and np.asarray(faces).shape == (2 * len(ref_Q), 3)
        # the vertices are split along the UV seams (glTF holds one UV per vertex): same places
        assert len(Vq) > len(ref_V)
        assert cKDTree(ref_V).query(Vq)[0].max() < 1e-6 and cKDTree(Vq).query(ref_V)[0].max() < 1e-6
    else:
        assert "note" not in text and np.asarray(faces).shape == np.asarray(ref_Q).shape
        np.testing.assert_allclose(Vq, ref_V, atol=1e-6)  # the same quads as the run's
    assert main(["eval", str(target), "--json"]) == 0
    m = json.loads(capsys.readouterr().out)
    assert m["faces"] == (2 * len(ref_Q) if ext in ("glb", "gltf") else len(ref_Q))


def test_unknown_output_format_is_one_line_before_any_work(box_run, capsys):
    target = box_run["dir"] / "q.stl"
    rc = main(["quad", box_run["src"], "--field", str(box_run["out"] / "field.npz"), "-o", str(target)])
    err = capsys.readouterr().err
    assert rc == 2 and err.count("\n") == 1 and "crosslift: error: cannot write the quad mesh as '.stl'" in err
    assert not target.exists()
    rc = main(["run", box_run["src"], "-o", str(box_run["dir"] / "o2"), "--feature-lines", "seems"])
    err = capsys.readouterr().err
    assert rc == 2 and "unknown feature line kind 'seems'" in err and err.count("\n") == 1
    assert not (box_run["dir"] / "o2").exists()


def test_run_glb_says_it_holds_triangles(box_run, capsys):
    out = box_run["dir"] / "glb"
    rc = main(["run", box_run["src"], "-o", str(out), "--quad-format", "glb", *FAST])
    text = capsys.readouterr().out
    assert rc == 0 and (out / "quads.glb").exists() and not (out / "quads.obj").exists()
    line = [t for t in text.splitlines() if "glTF has no quads" in t]
    assert len(line) == 1 and "quads.glb" in line[0]
    assert "glTF has no quads" in (out / "report.html").read_text()
