"""Reliability (issue 32, items 1 and 2): a run never deletes or replaces a file that no
crosslift run wrote, never writes into a folder holding its inputs, and carries beside its
outputs only image files from the mesh's own folder, never more readable than their source."""

import json
import os
import stat

import numpy as np
import pytest
from quad.helpers import icosphere
from textured import solid_png

from crosslift.batch.inputs import collect_jobs
from crosslift.batch.worker import run_one
from crosslift.cli import build_parser, main
from crosslift.cli.batch_cmd import base_run_args
from crosslift.core.geometry import field_directions
from crosslift.errors import InputError
from crosslift.field.power_field import smoothest_field
from crosslift.io.atomic import atomic_write
from crosslift.io.fieldfiles import FieldData, save_field
from crosslift.io.outdir import LOCK, MANIFEST, OutputFolder
from crosslift.mesh.load import load_mesh

FAST = ["--prior", "smooth", "--resolution", "32", "--picture-resolution", "32", "--quiet"]
QUADS = ["--quads", "100"]


def write_uv_obj(path, mtllib=None):
    """An icosphere with per-vertex texture coordinates (and an ``mtllib`` record)."""
    V, F = icosphere(2)
    uv = np.stack([np.arctan2(V[:, 1], V[:, 0]) / (2 * np.pi) + 0.5, V[:, 2] / 2 + 0.5], 1)
    lines = [f"mtllib {mtllib}"] if mtllib else []
    lines += [f"v {x!r} {y!r} {z!r}" for x, y, z in V.tolist()] + [f"vt {u!r} {v!r}" for u, v in uv.tolist()]
    lines += [f"f {a}/{a} {b}/{b} {c}/{c}" for a, b, c in (F + 1).tolist()]
    path.write_text("\n".join(lines) + "\n")
    return path


def png(path, value=128, mode=None):
    return solid_png(path, value, mode, size=8)


def snapshot(folder):
    """Every file under ``folder``, by relative path: its bytes and permissions."""
    out = {}
    for d, dirs, names in os.walk(folder):
        for n in names + [x + "/" for x in dirs]:
            p = os.path.join(d, n)
            rel = os.path.relpath(p, folder) + ("/" if n.endswith("/") else "")
            if n.endswith("/"):
                out[rel] = None
            else:
                with open(p, "rb") as fh:
                    out[rel] = (fh.read(), stat.S_IMODE(os.stat(p).st_mode))
    return out


def error_line(capsys):
    err = capsys.readouterr().err
    lines = [ln for ln in err.splitlines() if ln.startswith("crosslift: error:")]
    assert len(lines) == 1 and "Traceback" not in err, err
    return lines[0]


@pytest.fixture
def user_folder(tmp_path):
    """``in/``: the user's mesh with its material and texture, another mesh, notes, a subfolder."""
    d = tmp_path / "in"
    (d / "sub").mkdir(parents=True)
    mesh = write_uv_obj(d / "spot.obj", "spot.mtl")
    (d / "spot.mtl").write_text("newmtl a\nKd 1 1 1\nmap_Kd spot_texture.png\n")
    png(d / "spot_texture.png")
    write_uv_obj(d / "other.obj")
    (d / "notes.txt").write_text("my notes")
    (d / "sub" / "keep.txt").write_text("keep")
    return mesh


# 1. --overwrite removes only what crosslift wrote ---------------------------------------------


@pytest.mark.parametrize("extra", [[], ["--overwrite"]])
def test_the_inputs_folder_as_output_is_refused_and_every_file_stays(user_folder, capsys, extra):
    d = user_folder.parent
    before = snapshot(d)
    assert main(["run", str(user_folder), "-o", str(d), *FAST, *QUADS, *extra]) == 2
    line = error_line(capsys)
    assert "holds the input" in line and str(user_folder) in line
    assert snapshot(d) == before  # not even a lock file or a manifest


@pytest.mark.parametrize("where", ["parent", "link"])
def test_an_ancestor_of_the_input_or_a_link_to_its_folder_is_refused(user_folder, capsys, where):
    top = user_folder.parent.parent
    out = top
    if where == "link":
        out = top / "link"
        os.symlink(user_folder.parent, out)
    before = snapshot(user_folder.parent)
    assert main(["run", str(user_folder), "-o", str(out), *FAST, "--no-quads", "--overwrite"]) == 2
    assert "holds the input" in error_line(capsys)
    assert snapshot(user_folder.parent) == before and not (top / LOCK).exists()


@pytest.mark.parametrize("flag, name", [("--texture", "t.png"), ("--config", "c.toml"), ("--reference", "r.obj")])
def test_an_output_folder_holding_another_input_is_refused(tmp_path, capsys, flag, name):
    mesh = write_uv_obj(tmp_path / "m.obj")
    out = tmp_path / "o"
    out.mkdir()
    png(out / "t.png")
    (out / "c.toml").write_text('prior = "smooth"\n')
    write_uv_obj(out / "r.obj")
    before = snapshot(out)
    assert main(["run", str(mesh), "-o", str(out), *FAST, "--no-quads", "--overwrite", flag, str(out / name)]) == 2
    assert "holds the input" in error_line(capsys) and snapshot(out) == before


def test_overwrite_keeps_foreign_files_and_replaces_only_crosslifts(tmp_path, capsys):
    mesh = write_uv_obj(tmp_path / "m.obj")
    out = tmp_path / "o"
    (out / "sub").mkdir(parents=True)
    (out / "empty").mkdir()
    (out / "notes.txt").write_text("mine")
    (out / "sub" / "keep.txt").write_text("keep")
    png(out / "photo.png")
    mine = snapshot(out)
    for _ in range(2):
        assert main(["run", str(mesh), "-o", str(out), *FAST, *QUADS, "--overwrite"]) == 0, capsys.readouterr().err
        now = snapshot(out)
        assert all(now[k] == v for k, v in mine.items()), "a user's file changed"
        listed = set(json.loads((out / MANIFEST).read_text())["files"])
        assert "quads.obj" in listed and not listed & {"notes.txt", "sub/keep.txt", "photo.png"}
    # still foreign: a run without --overwrite refuses the folder
    assert main(["run", str(mesh), "-o", str(out), *FAST, "--no-quads"]) == 2
    assert "notes.txt" in error_line(capsys)


@pytest.mark.parametrize("name", ["report.html", "quads.png", "views/front_guidance.png", MANIFEST, "views"])
def test_overwrite_refuses_a_foreign_file_with_an_output_name(tmp_path, capsys, name):
    mesh = write_uv_obj(tmp_path / "m.obj")
    out = tmp_path / "o"
    (out / name).parent.mkdir(parents=True, exist_ok=True)
    if name == "views":  # a link to the user's own folder is never written through
        (tmp_path / "mine").mkdir()
        os.symlink(tmp_path / "mine", out / name)
    else:
        (out / name).write_text("the user's")
    before = snapshot(out)
    assert main(["run", str(mesh), "-o", str(out), *FAST, *QUADS, "--overwrite"]) == 2
    line = error_line(capsys)
    assert os.path.basename(name) in line and "crosslift did not write" in line
    assert snapshot(out) == before and not (out / LOCK).exists()


def test_a_foreign_file_is_guarded_while_the_folder_is_held(tmp_path):
    out = tmp_path / "o"
    out.mkdir()
    (out / "albedo.png").write_text("the user's")
    with OutputFolder(out, overwrite=True):
        with pytest.raises(InputError, match="albedo.png was not written by crosslift"), \
                atomic_write(out / "albedo.png") as fh:
            fh.write("ours")
        with atomic_write(out / "quads.obj") as fh:
            fh.write("ours")
    assert (out / "albedo.png").read_text() == "the user's"
    with atomic_write(out / "albedo.png") as fh:  # guarded only while a run holds the folder
        fh.write("replaced")


def test_batch_row_with_overwrite_keeps_the_users_file(tmp_path):
    write_uv_obj(tmp_path / "m.obj")
    out = tmp_path / "out"
    (out / "first").mkdir(parents=True)
    (out / "first" / "notes.txt").write_text("mine")
    (tmp_path / "private").mkdir(mode=0o700)
    png(tmp_path / "private" / "t.png", mode=0o600)  # the texture column: read, its copy stays private
    (tmp_path / "list.csv").write_text("path,name,overwrite,quads,texture\nm.obj,first,true,100,private/t.png\n")
    commands: dict = {}
    build_parser(commands)
    base = base_run_args(commands["batch"].parse_args([str(tmp_path / "list.csv"), "-o", str(out), *FAST]))
    [job] = collect_jobs([str(tmp_path / "list.csv")], str(out), base)
    assert job.args.overwrite is True
    row = run_one(job)
    assert row["status"] == "ok", row
    assert (out / "first" / "notes.txt").read_text() == "mine" and (out / "first" / "quads.obj").exists()
    assert stat.S_IMODE(os.stat(out / "first" / "quads_texture.png").st_mode) & 0o077 == 0


def field_file(tmp_path, mesh_path):
    m = load_mesh(mesh_path)
    r = smoothest_field(m.V, m.F)
    path = tmp_path / "field.npz"
    save_field(path, FieldData(m.V, m.F, field_directions(m.V, m.F, r.field), r.field, np.zeros(0, np.int64),
                               np.zeros(0)))
    return path


def test_quad_never_replaces_a_users_side_file(tmp_path, capsys):
    mesh = write_uv_obj(tmp_path / "m.obj")
    fpath = field_file(tmp_path, mesh)
    d = tmp_path / "d"
    d.mkdir()
    png(d / "q.png", 9)
    before = snapshot(d)
    argv = ["quad", str(mesh), "--field", str(fpath), "-o", str(d / "q.obj"), "--quads", "100", "--quiet"]
    assert main(argv) == 2
    line = error_line(capsys)
    assert str(d / "q.png") in line and "crosslift did not write" in line
    assert snapshot(d) == before
    # the user moves it away: the pictures are written and recorded, so a re-run replaces them
    os.rename(d / "q.png", tmp_path / "q.png")
    assert main(argv) == 0, capsys.readouterr().err
    assert main(argv) == 0, capsys.readouterr().err
    listed = set(json.loads((d / MANIFEST).read_text())["files"])
    assert {"q.obj", "q.png", "q_sj.png"} <= listed


# 2. only images inside the mesh's folder are carried ---------------------------------------------


@pytest.fixture
def hostile(tmp_path):
    """A textured mesh whose material names files everywhere, and a private home beside it."""
    home = tmp_path / "home"
    home.mkdir(mode=0o700)
    png(home / "secret.png", 3, mode=0o600)
    (home / ".gitconfig").write_text("[user]\n\temail = me@example.com\n")
    d = tmp_path / "assets" / "spot"
    d.mkdir(parents=True)
    png(d / "spot_texture.png", mode=0o640)
    (d / "notes.txt").write_text("my notes")
    (d / "spot.mtl").write_text(
        "newmtl a\nKd 1 1 1\nmap_Kd spot_texture.png\n"
        f"bump {home / 'secret.png'}\nrefl ../../home/.gitconfig\nmap_Ks ../../../../../../../../etc/passwd\n"
        "map_Ka notes.txt\n")
    return write_uv_obj(d / "spot.obj", "spot.mtl")


def test_run_carries_only_images_inside_the_folder(hostile, tmp_path, capsys):
    out = tmp_path / "out"
    old = os.umask(0o022)
    try:
        assert main(["run", str(hostile), "-o", str(out), *FAST, *QUADS]) == 0
    finally:
        os.umask(old)
    err = capsys.readouterr().err
    names = set(os.listdir(out))
    assert "spot_texture.png" in names and not names & {"secret.png", ".gitconfig", "passwd", "notes.txt"}
    assert not [n for n in names if n.startswith(".") and n != LOCK]
    assert stat.S_IMODE(os.stat(out / "spot_texture.png").st_mode) == 0o640  # never wider than the source
    mtl = (out / "quads.mtl").read_text()
    assert "map_Kd spot_texture.png" in mtl and "secret" not in mtl and "passwd" not in mtl and "notes" not in mtl
    skipped = [ln for ln in err.splitlines() if "skipped" in ln]
    assert len(skipped) == 1 and "skipped 4 files" in skipped[0] and "passwd" in skipped[0], err


def test_mtllib_outside_the_folder_is_never_read(tmp_path, capsys):
    mesh = write_uv_obj(tmp_path / "m.obj", "/etc/passwd")
    out = tmp_path / "out"
    assert main(["run", str(mesh), "-o", str(out), *FAST, *QUADS]) == 0
    err = capsys.readouterr().err
    assert "/etc/passwd" in err and "is not read" in err
    assert "root:" not in "".join(p.read_text("latin-1") for p in out.iterdir() if p.is_file())
    assert not (out / "passwd").exists() and "mtllib quads.mtl" not in (out / "quads.obj").read_text()


def test_a_named_texture_is_read_but_its_copy_is_not_more_readable(tmp_path, capsys):
    mesh = write_uv_obj(tmp_path / "m.obj")
    private = tmp_path / "private"
    private.mkdir(mode=0o700)
    tex = png(private / "t.png", mode=0o600)
    out = tmp_path / "out"
    assert main(["run", str(mesh), "-o", str(out), *FAST, *QUADS, "--texture", str(tex)]) == 0
    assert (out / "quads_texture.png").exists()
    for name in ("quads_texture.png", "quads_textured.png", "report.html"):
        assert stat.S_IMODE(os.stat(out / name).st_mode) & 0o077 == 0, name
    glb = tmp_path / "glb"  # the texture embedded in the quads
    assert main(["run", str(mesh), "-o", str(glb), *FAST, *QUADS, "--texture", str(tex), "--quad-format", "glb"]) == 0
    assert stat.S_IMODE(os.stat(glb / "quads.glb").st_mode) & 0o077 == 0
