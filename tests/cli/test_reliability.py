"""Reliability and security (issue 18): no secret on disk, no stale or mixed results, no silent
corruption, every failure one line. One test (or a few) per item of the issue."""

import errno
import fcntl
import json
import os
import signal
import struct
import zlib

import numpy as np
import pytest
from cli_helpers import error_line, write_obj
from quad.helpers import icosphere

from crosslift.cli import main, os_error_message
from crosslift.core.geometry import field_directions
from crosslift.errors import ImageError, MeshError, TimeLimitError
from crosslift.field.power_field import smoothest_field
from crosslift.io.atomic import atomic_write
from crosslift.io.fieldfiles import FieldData, save_field
from crosslift.io.images import read_image
from crosslift.io.outdir import LOCK, MANIFEST
from crosslift.mesh.load import load_mesh
from crosslift.progress import Deadline
from crosslift.quad.extract import extract_quads
from crosslift.quad.seamless import parameterize
from crosslift.redact import is_secret, redact_options

FAST = ["--resolution", "32", "--picture-resolution", "32", "--quiet"]






def all_text(folder):
    out = []
    for d, _, names in os.walk(folder):
        for n in names:
            out.append(open(os.path.join(d, n), "rb").read().decode("latin-1"))
    return "\n".join(out)


# 1. secrets -------------------------------------------------------------------------------


def test_secret_names():
    assert all(is_secret(n) for n in ("api_key", "api-key", "hf_token", "client_secret", "password", "apikey"))
    assert not any(is_secret(n) for n in ("keep_small", "samples", "monkey", "prompt", "steps"))
    red = redact_options({"api_key": "sk-1", "prior_option": ["api_key=sk-1", "guidance_scale=3"], "n": 1})
    assert "sk-1" not in json.dumps(red) and "guidance_scale=3" in red["prior_option"]


@pytest.mark.parametrize("extra, code", [([], 0), (["--time-limit", "1e-6"], 5)])
def test_api_key_from_the_command_line_is_never_written(tmp_path, sphere, capsys, extra, code):
    out = tmp_path / "o"
    rc = main(["run", str(sphere), "-o", str(out), "--prior", "smooth", "--quads", "100",
               "--prior-option", "api_key=sk-TOPSECRET42", "--prior-option", "hf-token=hf_SECRET", *FAST, *extra])
    assert rc == code, capsys.readouterr().err
    text = all_text(out)
    assert "TOPSECRET42" not in text and "hf_SECRET" not in text
    assert 'api_key = "<from command line, not saved>"' in (out / "config.toml").read_text()
    assert "TOPSECRET42" not in capsys.readouterr().err


# 2. the output folder -------------------------------------------------------------------------


def test_failed_rerun_leaves_no_earlier_result(tmp_path, sphere, capsys):
    out = tmp_path / "o"
    assert main(["run", str(sphere), "-o", str(out), "--prior", "smooth", "--quads", "100", *FAST]) == 0
    assert (out / "quads.obj").exists() and (out / "metrics.json").exists()
    assert main(["run", str(sphere), "-o", str(out), "--prior", "smooth", "--quads", "100", "--time-limit",
                 "1e-6", *FAST]) == 5
    assert not (out / "quads.obj").exists() and not (out / "metrics.json").exists()
    assert not (out / "quads.png").exists()
    manifest = json.loads((out / MANIFEST).read_text())
    assert manifest["status"] == "failed"
    listed = set(manifest["files"])
    assert listed == {str(p.relative_to(out)) for p in out.rglob("*") if p.is_file()} - {MANIFEST, LOCK}
    assert "field.npz" in listed and "config.toml" in listed


def test_folder_with_foreign_files_is_refused_unless_overwrite(tmp_path, sphere, capsys):
    out = tmp_path / "o"
    out.mkdir()
    (out / "notes.txt").write_text("mine")
    assert main(["run", str(sphere), "-o", str(out), "--prior", "smooth", "--no-quads", *FAST]) == 2
    line = error_line(capsys)
    assert str(out) in line and "notes.txt" in line and "--overwrite" in line
    assert not (out / LOCK).exists() and not (out / MANIFEST).exists()  # a refused run leaves nothing
    # --overwrite writes beside the user's file and keeps it
    assert main(["run", str(sphere), "-o", str(out), "--prior", "smooth", "--no-quads", "--overwrite", *FAST]) == 0
    assert (out / "notes.txt").read_text() == "mine" and (out / "field.npz").exists()


def test_input_inside_the_folder_is_refused(tmp_path, capsys):
    out = tmp_path / "o"
    out.mkdir()
    V, F = icosphere(2)
    mesh = write_obj(out / "in.obj", V, F)
    assert main(["field", str(mesh), "-o", str(out), "--prior", "smooth", *FAST]) == 2
    assert "holds the input" in error_line(capsys)
    assert os.listdir(out) == ["in.obj"]


def test_concurrent_run_is_refused_naming_the_folder(tmp_path, sphere, capsys):
    out = tmp_path / "o"
    out.mkdir()
    with open(out / LOCK, "a+") as fh:
        fcntl.flock(fh.fileno(), fcntl.LOCK_EX)
        assert main(["run", str(sphere), "-o", str(out), "--prior", "smooth", "--no-quads", *FAST]) == 2
    line = error_line(capsys)
    assert str(out) in line and "in use by another crosslift run" in line
    assert not (out / "field.npz").exists()


def test_interrupted_rerun_keeps_no_stale_report(tmp_path, sphere, capsys, monkeypatch):
    out = tmp_path / "o"
    assert main(["run", str(sphere), "-o", str(out), "--prior", "smooth", "--no-quads", *FAST]) == 0
    assert (out / "report.html").exists()

    def interrupted(*a, **kw):
        raise KeyboardInterrupt

    monkeypatch.setattr("crosslift.pipeline.job.compute_field", interrupted)
    assert main(["run", str(sphere), "-o", str(out), "--prior", "smooth", "--no-quads", *FAST]) == 130
    assert not (out / "report.html").exists() and not (out / "field.npz").exists()
    assert json.loads((out / MANIFEST).read_text())["status"] == "interrupted"


# 3. OBJ input ---------------------------------------------------------------------------------


def test_bom_obj_reads_like_the_plain_file(tmp_path):
    V, F = icosphere(1)
    a = load_mesh(write_obj(tmp_path / "a.obj", V, F))
    b = load_mesh(write_obj(tmp_path / "b.obj", V, F, bom=True))
    assert np.array_equal(a.V, b.V) and np.array_equal(a.F, b.F) and b.repairs == a.repairs


@pytest.mark.parametrize("face", ["f 1 2 9", "f 1 2 100000000000000000000000", "f 1 2 1e23"])
def test_faces_using_missing_vertices_are_reported(tmp_path, capsys, face):
    p = tmp_path / "m.obj"
    p.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nf 1 2 3\n" + face + "\n")
    assert main(["info", str(p)]) == 2
    line = error_line(capsys)
    assert ("defines only 4 vertices" in line) or ("malformed 'f'" in line)


def test_garbled_record_is_not_skipped(tmp_path):
    p = tmp_path / "m.obj"
    p.write_bytes(b"\x00\x01v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nf 1 2 3\nf 1 3 4\n")
    # reported (the garbled line, or the vertex the faces miss), never read with shifted faces
    with pytest.raises(MeshError, match="line 1|defines only 3 vertices"):
        load_mesh(p)


# 4. a field of another mesh -------------------------------------------------------------------


def test_quad_refuses_a_field_of_another_mesh(tmp_path, capsys):
    V, F = icosphere(2)
    mesh = load_mesh(write_obj(tmp_path / "a.obj", V, F))
    other = write_obj(tmp_path / "b.obj", V * 1.5, F)  # same connectivity, another shape
    r = smoothest_field(mesh.V, mesh.F)
    fpath = tmp_path / "field.npz"
    save_field(fpath, FieldData(mesh.V, mesh.F, field_directions(mesh.V, mesh.F, r.field), r.field,
                                np.zeros(0, np.int64), np.zeros(0)))
    assert main(["quad", str(other), "--field", str(fpath), "-o", str(tmp_path / "q.obj"), "--quiet"]) == 2
    assert "made for another mesh" in error_line(capsys)
    assert not (tmp_path / "q.obj").exists()
    # -o over the input mesh
    assert main(["quad", str(tmp_path / "a.obj"), "--field", str(fpath), "-o", str(tmp_path / "a.obj")]) == 2
    assert "is the input" in error_line(capsys)


# 5. the time limit covers the extraction ------------------------------------------------------


def test_deadline_stops_the_extraction(tmp_path):
    V, F = icosphere(2)
    mesh = load_mesh(write_obj(tmp_path / "m.obj", V, F))
    param = parameterize(mesh.V, mesh.F, smoothest_field(mesh.V, mesh.F).field, target_quads=150)
    assert len(extract_quads(param).Q) > 0
    step = "(quad centres|corner walks)"
    with pytest.raises(TimeLimitError, match=f"quad meshing passed its time limit .* during '{step}'"):
        extract_quads(param, deadline=Deadline(1e-9, task="quad meshing"))


def test_time_limit_exit_5_keeps_the_field(tmp_path, sphere, capsys):
    out = tmp_path / "o"
    assert main(["run", str(sphere), "-o", str(out), "--prior", "smooth", "--quads", "100",
                 "--time-limit", "1e-6", *FAST]) == 5
    assert "time limit" in error_line(capsys) and (out / "field.npz").exists()


# 6. OS and resource errors ------------------------------------------------------------------


def test_output_under_a_file(tmp_path, sphere, capsys):
    (tmp_path / "file").write_text("x")
    assert main(["run", str(sphere), "-o", str(tmp_path / "file" / "sub"), "--prior", "smooth", *FAST]) == 2
    line = error_line(capsys)
    assert "not a folder" in line or "Not a directory" in line


def test_os_errors_are_one_line_with_a_fix(monkeypatch, sphere, tmp_path, capsys):
    assert "read-only" in os_error_message(OSError(errno.EROFS, "Read-only file system", "/x"))
    assert "permission" in os_error_message(PermissionError(errno.EACCES, "Permission denied", "/x"))
    import crosslift.cli.run_cmd as run_cmd

    def denied(args, progress, prior=None):
        raise PermissionError(errno.EACCES, "Permission denied", str(tmp_path / "ro" / "config.toml"))

    monkeypatch.setattr(run_cmd, "run_job", denied)
    assert main(["run", str(sphere), "-o", str(tmp_path / "ro"), "--prior", "smooth"]) == 2
    line = error_line(capsys)
    assert "Permission denied" in line and "config.toml" in line


@pytest.mark.parametrize("flags", [["--scale", "1e6"], ["--quads", "100000000"], ["--scale", "1e-9"],
                                   ["--scale", "inf"], ["--quads", "1"]])
def test_quad_sizes_refused_before_the_field(tmp_path, sphere, capsys, flags):
    out = tmp_path / "o"
    assert main(["run", str(sphere), "-o", str(out), "--prior", "smooth", *flags, *FAST]) == 2
    error_line(capsys)
    assert not (out / "field.npz").exists()


def _png_header_only(path, w, h):
    def chunk(tag, data):
        return struct.pack(">I", len(data)) + tag + data + struct.pack(">I", zlib.crc32(tag + data))

    path.write_bytes(b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 8, 2, 0, 0, 0))
                     + chunk(b"IEND", b""))


def test_decompression_bomb_is_refused(tmp_path):
    p = tmp_path / "bomb.png"
    _png_header_only(p, 20000, 20000)
    with pytest.raises(ImageError, match="20000x20000|too large"):
        read_image(p, "texture image")


# 7. YAML ----------------------------------------------------------------------------------


def test_malformed_yaml_config_is_one_line(tmp_path, sphere, capsys):
    pytest.importorskip("yaml")
    cfg = tmp_path / "c.yaml"
    cfg.write_text("prior: smooth\n  lambda-s: [1, 2\n")
    assert main(["run", str(sphere), "-o", str(tmp_path / "o"), "--config", str(cfg)]) == 2
    assert "cannot parse config file" in error_line(capsys)


# 8. SIGTERM -----------------------------------------------------------------------------------


def test_sigterm_removes_temporary_files_and_exits_143(tmp_path, sphere, capsys, monkeypatch):
    out = tmp_path / "o"

    def killed(*a, **kw):
        with atomic_write(out / "field.npz", "wb") as fh:
            fh.write(b"half")
            os.kill(os.getpid(), signal.SIGTERM)
            fh.write(b"never")

    monkeypatch.setattr("crosslift.pipeline.job.compute_field", killed)
    assert main(["run", str(sphere), "-o", str(out), "--prior", "smooth", *FAST]) == 143
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "terminated" in err
    assert not [p for p in out.rglob("*") if p.name.endswith(".tmp")] and not (out / "field.npz").exists()
    assert signal.getsignal(signal.SIGTERM) is signal.SIG_DFL or callable(signal.getsignal(signal.SIGTERM))


# 9. memory and view counts ----------------------------------------------------------------


def test_render_that_cannot_fit_is_refused(tmp_path, sphere, capsys, monkeypatch):
    import crosslift.limits as limits

    monkeypatch.setattr(limits, "available_memory", lambda: 2 << 30)
    assert main(["render", str(sphere), "-o", str(tmp_path / "v"), "--views", "front", "--resolution", "8192"]) == 2
    assert "memory" in error_line(capsys)
    assert main(["render", str(sphere), "-o", str(tmp_path / "v"), "--extra-views", "100000"]) == 2
    assert "--extra-views must be an integer" in error_line(capsys)


# 10. one validation for flags and config files -----------------------------------------------


@pytest.mark.parametrize("flag, value", [("--lambda-s", "nan"), ("--lambda-c", "-1"), ("--sharp-edges", "-10"),
                                         ("--sharp-edges", "400"), ("--silhouette-px", "-3")])
def test_numbers_are_validated(tmp_path, sphere, capsys, flag, value):
    assert main(["field", str(sphere), "-o", str(tmp_path / "o"), "--prior", "smooth", flag, value]) == 2
    assert flag in error_line(capsys)
    cfg = tmp_path / "c.toml"
    cfg.write_text(f'prior = "smooth"\n{flag[2:]} = {value}\n')
    assert main(["field", str(sphere), "-o", str(tmp_path / "o"), "--config", str(cfg)]) == 2
    assert f"'{flag[2:]}' in config file" in error_line(capsys)
    assert not (tmp_path / "o" / "field.npz").exists()


@pytest.mark.parametrize("line, word", [('no-quads = "no"', "switch"), ("scale = true", "number"),
                                        ('resolution = "big"', "integer")])
def test_config_values_of_the_wrong_type(tmp_path, sphere, capsys, line, word):
    cfg = tmp_path / "c.toml"
    cfg.write_text(f'prior = "smooth"\n{line}\n')
    assert main(["run", str(sphere), "-o", str(tmp_path / "o"), "--config", str(cfg)]) == 2
    assert word in error_line(capsys)


def test_one_lowest_resolution(tmp_path, sphere, capsys):
    for cmd in (["render", str(sphere), "-o", str(tmp_path / "v")], ["field", str(sphere), "-o", str(tmp_path / "f"),
                                                                      "--prior", "smooth"]):
        assert main([*cmd, "--resolution", "8"]) == 2
        assert "--resolution must be an integer >= 16" in error_line(capsys)


# 11. empty extraction ---------------------------------------------------------------------


def test_a_lone_triangle_the_map_gives_no_quads_is_split_into_quads(tmp_path, capsys):
    # the map holds its three boundary sides on grid lines, which no square grid can: its
    # triangles are split into quads instead (a mesh of components all smaller than a quad
    # still ends with "no quads", test_reliability_sweep)
    p = tmp_path / "tri.obj"
    p.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")
    assert main(["run", str(p), "-o", str(tmp_path / "o"), "--prior", "smooth", *FAST[:-1]]) == 0
    assert "split into" in capsys.readouterr().err
    with open(tmp_path / "o" / "metrics.json") as fh:
        met = json.load(fh)
    assert met["pure_quad"] and met["manifold"] and not met["holes"] and met["sj_min"] > 0


# 12. the smaller ones -------------------------------------------------------------------------


def test_far_out_vertex_is_named(tmp_path, capsys):
    V, F = icosphere(1)
    V = V.copy()
    V[5] = (1e30, 0, 0)
    assert main(["info", str(write_obj(tmp_path / "m.obj", V, F))]) == 2
    line = error_line(capsys)
    assert "vertex 6" in line and "farther out" in line


@pytest.mark.parametrize("s", [1e17, 1e-22])
def test_coordinates_out_of_range_are_refused(tmp_path, capsys, s):
    V, F = icosphere(1)
    assert main(["info", str(write_obj(tmp_path / "m.obj", V * s, F))]) == 2
    assert "accurately" in error_line(capsys)


def test_map_kd_that_is_not_an_image_is_a_warning(tmp_path, capsys):
    V, F = icosphere(1)
    p = write_obj(tmp_path / "m.obj", V, F)
    p.write_text("mtllib m.mtl\n" + p.read_text())
    (tmp_path / "m.mtl").write_text("newmtl a\nmap_Kd tex.png\n")
    (tmp_path / "tex.png").write_text("not an image")
    with pytest.warns(UserWarning, match="tex.png"):
        m = load_mesh(p)
    assert m.texture is None and len(m.F) == len(F)
    assert main(["info", str(p)]) == 0
    err = capsys.readouterr().err
    assert "[crosslift] warning:" in err and "tex.png" in err and "load.py" not in err


def test_no_raw_runtime_warning(tmp_path, sphere, capsys, monkeypatch):
    import crosslift.cli.info_cmd as info_cmd

    real = info_cmd.run

    def noisy(args):
        np.array([1.0]) / np.array([0.0])
        return real(args)

    monkeypatch.setattr(info_cmd, "run", noisy)
    assert main(["info", str(sphere)]) == 0
    assert "RuntimeWarning" not in capsys.readouterr().err


def test_triangle_strip_ply_is_read_as_its_triangles(tmp_path, capsys):
    # a strip of 4 vertices is 2 triangles (the io.ply reader; its own tests cover restarts)
    p = tmp_path / "strip.ply"
    p.write_text("ply\nformat ascii 1.0\nelement vertex 4\nproperty float x\nproperty float y\nproperty float z\n"
                 "element tristrips 1\nproperty list int int vertex_indices\nend_header\n"
                 "0 0 0\n1 0 0\n0 1 0\n1 1 0\n4 0 1 2 3\n")
    assert main(["info", str(p), "--json"]) == 0
    out = capsys.readouterr().out
    assert '"n_faces": 2' in out


def test_small_components_are_reported_and_kept_when_asked():
    import io as _io

    import trimesh

    from crosslift.mesh.load import from_arrays
    from crosslift.pipeline import quad_stages
    from crosslift.progress import Progress

    a, b = trimesh.creation.icosphere(3), trimesh.creation.icosphere(2)
    V = np.vstack([a.vertices, b.vertices * 0.05 + [3, 0, 0]])
    F = np.vstack([a.faces, b.faces + len(a.vertices)])
    mesh = from_arrays(V, F)

    class Field:
        power = smoothest_field(mesh.V, mesh.F).field

    log = _io.StringIO()
    _, q, _ = quad_stages(mesh, Field, Progress(stream=log), quads=300)
    small = np.asarray(q.vertex_face) >= len(a.faces)
    assert not small.any()
    assert "1 small component(s) (320-320 faces" in log.getvalue() and "--keep-small-components" in log.getvalue()
    _, q2, met = quad_stages(mesh, Field, Progress(quiet=True), quads=300, keep_small_components=True)
    on_small = np.asarray(q2.vertex_face) >= len(a.faces)
    assert on_small.sum() >= 8 and len(q2.Q) > len(q.Q) and q2.diagnostics["small_components"]["kept"]
    # the kept quads lie on the small sphere
    assert np.allclose(np.linalg.norm(q2.Vq[on_small] - [3, 0, 0], axis=1), 0.05, atol=0.01)


def test_field_solve_that_cannot_fit_is_refused(tmp_path, sphere, capsys, monkeypatch):
    import crosslift.limits as limits

    monkeypatch.setattr(limits, "available_memory", lambda: 1 << 20)
    assert main(["field", str(sphere), "-o", str(tmp_path / "o"), "--prior", "smooth", *FAST]) == 2
    line = error_line(capsys)
    assert "field solve on 320 faces" in line and "memory" in line
