"""The Blender extension in headless Blender (the ``bpy`` wheel, in its own virtual environment).

The checks run in one subprocess with that environment's Python (tests/blender/bpy_checks.py),
so this suite stays importable without bpy; the tests here assert on what it measured. The bpy
environment is ``.venv-bpy`` at the repository root (``.ci/blender.sh`` creates it) or
``$CROSSLIFT_BPY_PYTHON``. Without it the tests skip locally, and fail in CI (``CI=true``).
"""

import glob
import json
import os
import subprocess
import sys

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
HERE = os.path.dirname(os.path.abspath(__file__))


def bpy_python():
    exe = os.environ.get("CROSSLIFT_BPY_PYTHON") or os.path.join(ROOT, ".venv-bpy", "bin", "python")
    return exe if os.path.isfile(exe) else None


def need(what, reason):
    if what:
        return what
    if os.environ.get("CI", "").lower() == "true":
        pytest.fail(f"{reason} (CI must run the Blender tests: .ci/blender.sh sets them up)")
    pytest.skip(reason)


def newest(paths):
    return max((os.path.getmtime(p) for p in paths), default=0.0)


def extension_zip():
    """dist/crosslift-*.zip, rebuilt when the add-on or the package changed since."""
    zips = sorted(glob.glob(os.path.join(ROOT, "dist", "crosslift-*.zip")))
    sources = [p for d in ("blender", "src/crosslift") for p in
               glob.glob(os.path.join(ROOT, d, "**", "*.*"), recursive=True) if "__pycache__" not in p]
    if not zips or newest(zips) < newest(sources):
        r = subprocess.run([sys.executable, os.path.join(ROOT, "blender", "build.py")], capture_output=True,
                           text=True, timeout=900)
        assert r.returncode == 0, f"blender/build.py failed: {r.stderr[-2000:]}"
        zips = sorted(glob.glob(os.path.join(ROOT, "dist", "crosslift-*.zip")))
    return zips[0]


@pytest.fixture(scope="module")
def checks(tmp_path_factory):
    py = need(bpy_python(), "no bpy environment (.venv-bpy); run .ci/blender.sh")
    need(glob.glob(os.path.join(os.path.dirname(py), "..", "lib", "python3*", "site-packages", "bpy")),
         "the bpy wheel is not installed in .venv-bpy")
    zip_path = extension_zip()
    tmp = tmp_path_factory.mktemp("bpy")
    out = tmp / "results.json"
    env = dict(os.environ, BLENDER_USER_RESOURCES=str(tmp / "user"), PYTHONNOUSERSITE="1")
    env.pop("PYTHONPATH", None)
    r = subprocess.run([py, os.path.join(HERE, "bpy_checks.py"), zip_path, str(out)], env=env,
                       capture_output=True, text=True, timeout=600)
    assert out.exists(), f"bpy_checks.py wrote no results (exit {r.returncode}): {r.stderr[-3000:]}"
    res = json.loads(out.read_text())
    res["_zip"] = zip_path
    res["_stdout"] = r.stdout
    return res


def ok(res, name):
    r = res[name]
    assert "exception" not in r, r.get("traceback", r["exception"])
    return r


def test_zip_validates_with_blender_ext(checks):
    tool = glob.glob(os.path.join(os.path.dirname(bpy_python()), "..", "lib", "python3*", "site-packages", "bpy",
                                  "*", "scripts", "addons_core", "bl_pkg", "cli", "blender_ext.py"))
    r = subprocess.run([sys.executable, tool[0], "validate", checks["_zip"]], capture_output=True, text=True)
    assert r.returncode == 0, r.stdout + r.stderr
    import zipfile

    names = zipfile.ZipFile(checks["_zip"]).namelist()
    assert "blender_manifest.toml" in names and "crosslift/pipeline/job.py" in names and "THIRD_PARTY.md" in names
    # Blender's own numpy (< 2) is used: none may be bundled; no GPL wheel (cvxopt) either
    assert not [n for n in names if n.startswith(("wheels/numpy-", "wheels/cvxopt-"))]
    manifest = zipfile.ZipFile(checks["_zip"]).read("blender_manifest.toml").decode()
    for line in ('license = ["SPDX:GPL-3.0-or-later", "SPDX:MIT"]', "copyright = [", 'blender_version_min = "4.2.0"',
                 'blender_version_max = "5.1.0"'):
        assert line in manifest, line
    assert any(n.startswith("wheels/scipy-") for n in names)


def test_install_enables_operator_and_panel(checks):
    r = ok(checks, "install")
    assert r["enabled"] and r["has_operator"] and r["panel"]
    assert r["key_subtypes"] == ["PASSWORD", "PASSWORD"]
    assert r["scene_key_props"] == []
    # numpy is Blender's (1.x), crosslift the copy inside the extension
    numpy_version, pkg, no_cvxopt, backend = r["imports"].split()
    assert numpy_version.startswith("1."), r["imports"]
    assert pkg == os.path.join(r["ext_dir"], "crosslift")
    # the fast permissive solver, with no GPL one in the bundle
    assert no_cvxopt == "True" and backend == "cholespy"


def test_keys_stay_out_of_the_blend(checks):
    r = ok(checks, "keys")
    assert r["saved_bytes"] > 1000 and not r["key_in_blend"]


def test_suzanne_quads_at_the_same_world_place(checks):
    r = ok(checks, "suzanne")
    assert r["error"] is None and r["exists"]
    assert r["sides"] == [4]
    assert abs(r["faces"] - 1500) <= 0.2 * 1500
    # world-space bounding boxes agree, quad vertices lie on the transformed input, and the quads
    # cover all of it
    assert r["bbox_err"] < 0.02
    assert r["max_dist_to_input"] < 1e-4
    assert r["max_dist_from_input"] < 0.03
    assert r["same_matrix"] and r["original_untouched"] and r["in_collections"]
    assert r["materials"] == ["Skin", "Eyes"] and r["material_indices"] == [0, 1]
    assert r["undo_flag"]
    # the source stays selected and active for the next click; the result is smooth and has a UV map
    assert r["source_active"] and r["smooth"] and r["uv_layers"] == ["UVMap"]


def test_defaults_are_the_command_lines(checks):
    r = ok(checks, "defaults")
    assert (r["prior"], r["sharp_mode"], r["symmetry"], r["adaptive"], r["time_limit"], r["replace_mesh"]) == \
        ("GEOMETRY", "AUTO", "NONE", 0.0, 600.0, False)
    assert r["priors"][0] == "GEOMETRY"
    # the panel hands every setting to the operator, and shows the new ones
    assert r["settings_missing"] == []
    for name in ("prior", "quads", "sharp_mode", "symmetry", "adaptive", "density_attribute", "time_limit",
                 "replace_mesh"):
        assert name in r["panel_drawn"], r["panel_drawn"]
    # Blender's default UV sphere at 1000 quads
    assert r["sphere_error"] is None and abs(r["sphere_quads"] - 1000) <= 200, r


def test_result_placed_and_shaded_as_the_source(checks):
    r = ok(checks, "placement")
    assert r["error"] is None and r["exists"], r
    assert r["parent"] == "Empty" and r["scale"] == [-1.0, 1.0, 1.0] and r["same_matrix"]
    assert r["radius_err"] < 0.02 and r["outward"] > 0.99
    assert r["source_mode"] == "OBJECT" and r["active"] == "Icosphere"
    assert r["uv_layers"] == ["Paint"] and r["smooth"]
    assert r["area_ratio"] > 2.0  # the Density attribute painted smaller quads on the red side
    lo, hi = r["color_range"]
    assert lo < 0.1 and hi > 0.9  # the colour attribute carried across the sphere
    rep = r["replaced"]
    assert r["replace_error"] is None and rep["sides"] == [4] and abs(rep["faces"] - 300) <= 90
    assert rep["objects"] == ["Empty", "Icosphere", "Icosphere_quads"]
    assert rep["mesh"] == rep["mesh_before"]


def test_mirrored_half_with_subsurf_is_manifold(checks):
    r = ok(checks, "mirror")
    assert r["error"] is None, r
    assert r["sides"] == [4] and r["nonmanifold"] == 0 and r["mirror_err"] < 1e-4, r


def test_strokes_turn_the_field(checks):
    r = ok(checks, "strokes")
    for ang in ("0", "30"):
        assert f"error_{ang}" not in r, r[f"error_{ang}"]
        assert r[f"sides_{ang}"] == [4]
        assert r[f"edges_{ang}"] > 40
        # quad edges on the stroked cap follow the strokes' direction, not the other one 30 deg away
        assert r[f"dev_{ang}"] < 8.0, r
        assert r[f"dev_other_{ang}"] > 20.0, r


def test_texture_prior_follows_the_image_texture(checks):
    r = ok(checks, "texture")
    assert r["error"] is None, r["error"]
    assert r["sides"] == [4] and r["edges"] > 40 and r["materials"] == ["Striped"]
    assert r["dev"] < 8.0 and r["dev_other"] > 20.0, r


def test_marked_edges_become_feature_edges(checks):
    r = ok(checks, "marked_edges")
    assert r["same"] and r["count"] == 5 and not r["off"] and r["error"] is None


def test_errors_are_one_line_reports(checks):
    r = ok(checks, "errors")
    for key, words in (("no_selection", "select a mesh object"), ("no_faces", "has no faces"),
                       ("flux_unconfigured", "torch and diffusers")):
        msg = r[key]
        assert msg is not None and words in msg, (key, msg)
        assert len(msg.strip().splitlines()) == 1 and "Traceback" not in msg
    assert r["objects_after"] == ["Wire"]


def test_cancel_ends_the_worker(checks):
    r = ok(checks, "cancel")
    assert r["started_stage"] != "starting"
    assert r["returned"] == ["CANCELLED"] and r["reports"] == ["CrossLift: cancelled"]
    assert r["exit_code"] is not None and r["exit_code"] != 0
    assert r["stop_s"] < 3.0 and r["dir_removed"] and r["no_new_object"]
