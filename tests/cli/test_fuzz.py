"""Fuzz test (issue 18): a few hundred malformed OBJ, PLY, OFF and STL files and images from a
fixed seed, through the real command line in-process (and random material libraries, which
carry only images from their own folder, and runs killed at random moments of their writes,
whose folders the next run takes over). Every case ends with exit 0 and a valid
result or exactly one ``crosslift: error:`` line with a user error code, never a traceback or an
internal error, and leaves no temporary file."""

import io
import os
import random
import signal
import stat

import numpy as np
import pytest
from PIL import Image

from crosslift.cli import main
from crosslift.io.atomic import atomic_write
from crosslift.io.outdir import LOCK, MANIFEST, OutputFolder

SEED = 18
N_MESH = 260
N_IMAGE = 60

# an octahedron: a closed valid mesh before mutation
TRI = [(1, 0, 0), (-1, 0, 0), (0, 1, 0), (0, -1, 0), (0, 0, 1), (0, 0, -1)]
FACES = [(0, 2, 4), (2, 1, 4), (1, 3, 4), (3, 0, 4), (2, 0, 5), (1, 2, 5), (3, 1, 5), (0, 3, 5)]

NASTY_NUMBERS = ["nan", "inf", "-inf", "1e308", "1e30", "-0", "1e-320", "0x1", "", "1,5", "1e23",
                 "99999999999999999999999", "-1", "0", "4294967296", "3.", ".", "+", "--1", "\u00e9"]


def obj_text(rng):
    lines = [f"v {x} {y} {z}" for x, y, z in TRI] + [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in FACES]
    return lines


def off_text(rng):
    return ["OFF", f"{len(TRI)} {len(FACES)} 0"] + [f"{x} {y} {z}" for x, y, z in TRI] + [
        f"3 {a} {b} {c}" for a, b, c in FACES]


def ply_text(rng):
    return ["ply", "format ascii 1.0", f"element vertex {len(TRI)}", "property float x", "property float y",
            "property float z", f"element face {len(FACES)}", "property list uchar int vertex_indices",
            "end_header"] + [f"{x} {y} {z}" for x, y, z in TRI] + [f"3 {a} {b} {c}" for a, b, c in FACES]


def stl_text(rng):
    V = np.array(TRI, float)
    out = ["solid fuzz"]
    for f in FACES:
        out += ["facet normal 0 0 0", "outer loop"] + [f"vertex {V[i][0]} {V[i][1]} {V[i][2]}" for i in f] + [
            "endloop", "endfacet"]
    return out + ["endsolid fuzz"]


def mutate_lines(rng, lines):
    lines = list(lines)
    for _ in range(rng.randint(1, 4)):
        op = rng.randrange(9)
        k = rng.randrange(len(lines)) if lines else 0
        if not lines:
            lines.append("")
        elif op == 0:
            del lines[k]
        elif op == 1:  # a number replaced by a nasty one
            parts = lines[k].split()
            if parts:
                parts[rng.randrange(len(parts))] = rng.choice(NASTY_NUMBERS)
            lines[k] = " ".join(parts)
        elif op == 2:
            lines.insert(k, lines[k])
        elif op == 3:
            lines = lines[:k]
        elif op == 4:
            lines[k] = lines[k][: rng.randrange(len(lines[k]) + 1)]
        elif op == 5:
            lines.insert(k, "".join(chr(rng.randrange(1, 0x2FF)) for _ in range(rng.randrange(1, 12))))
        elif op == 6:
            lines[k] = lines[k] + " " + rng.choice(NASTY_NUMBERS)
        elif op == 7:
            lines[k] = lines[k].replace(" ", "\t")
        else:
            rng.shuffle(lines)
    return lines


def mesh_case(rng, i):
    kind = rng.choice(["obj", "obj", "off", "ply", "stl"])
    base = {"obj": obj_text, "off": off_text, "ply": ply_text, "stl": stl_text}[kind](rng)
    data = ("\n".join(mutate_lines(rng, base)) + "\n").encode("utf-8", "surrogatepass")
    r = rng.random()
    if r < 0.1:
        data = b"\xef\xbb\xbf" + data
    elif r < 0.2:
        data = data[: rng.randrange(len(data) + 1)]
    elif r < 0.27:
        data = bytes(rng.randrange(256) for _ in range(rng.randrange(1, 400)))
    return f"m{i:03d}.{kind}", data


def image_case(rng, i):
    w, h = rng.choice([(1, 1), (0, 0), (16, 16), (3, 70), (64, 64)])
    buf = io.BytesIO()
    if w:
        arr = np.frombuffer(bytes(rng.randrange(256) for _ in range(w * h * 3)), np.uint8).reshape(h, w, 3)
        Image.fromarray(arr).save(buf, format=rng.choice(["PNG", "JPEG", "BMP"]))
    data = buf.getvalue()
    r = rng.random()
    if r < 0.4 and data:
        data = data[: rng.randrange(len(data))]
    elif r < 0.6 and data:
        b = bytearray(data)
        for _ in range(rng.randrange(1, 20)):
            b[rng.randrange(len(b))] = rng.randrange(256)
        data = bytes(b)
    elif r < 0.7:
        data = b"\x89PNG\r\n\x1a\n" + bytes(rng.randrange(256) for _ in range(rng.randrange(40)))
    return f"t{i:03d}.png", data


def textured_obj(folder):
    p = folder / "tex.obj"
    lines = [f"v {x} {y} {z}" for x, y, z in TRI] + ["vt 0 0", "vt 1 0", "vt 0 1"]
    lines += [f"f {a + 1}/1 {b + 1}/2 {c + 1}/3" for a, b, c in FACES]
    p.write_text("\n".join(lines) + "\n")
    return p


def check(rc, captured, folder):
    text = captured.out + captured.err
    assert "Traceback" not in text and "internal error" not in text, text
    errors = [ln for ln in captured.err.splitlines() if ln.startswith("crosslift: error:")]
    if rc == 0:
        assert not errors, text
    else:
        assert rc in (2, 3, 4, 5) and len(errors) == 1, (rc, text)
    left = [n for n in os.listdir(folder) if n.endswith(".tmp")]
    assert not left, left


@pytest.mark.slow
def test_fuzzed_meshes_and_images_end_in_a_result_or_one_error_line(tmp_path, capsys):
    rng = random.Random(SEED)
    outcomes = {"ok": 0, "error": 0}
    mesh_dir = tmp_path / "meshes"
    mesh_dir.mkdir()
    for i in range(N_MESH):
        name, data = mesh_case(rng, i)
        path = mesh_dir / name
        path.write_bytes(data)
        rc = main(["info", str(path)])
        check(rc, capsys.readouterr(), mesh_dir)
        outcomes["ok" if rc == 0 else "error"] += 1
    tex_mesh = textured_obj(tmp_path)
    img_dir = tmp_path / "images"
    img_dir.mkdir()
    for i in range(N_IMAGE):
        name, data = image_case(rng, i)
        path = img_dir / name
        path.write_bytes(data)
        out = tmp_path / f"views{i:03d}"
        rc = main(["render", str(tex_mesh), "-o", str(out), "--views", "front", "--resolution", "16",
                   "--texture", str(path)])
        check(rc, capsys.readouterr(), img_dir)
        if out.exists():
            assert not [n for n in os.listdir(out) if n.endswith(".tmp")]
        outcomes["ok" if rc == 0 else "error"] += 1
    # the generator makes both kinds of case (a fuzzer that only produced errors would test little)
    assert outcomes["ok"] > 20 and outcomes["error"] > 100, outcomes


@pytest.mark.parametrize("argv_tail", [["--resolution", "x"], ["--views", "nine"], ["--up", "w"],
                                       ["--extra-views", "-1"]])
def test_fuzzed_options_are_one_line(tmp_path, capsys, argv_tail):
    mesh = tmp_path / "m.obj"
    mesh.write_text("\n".join(obj_text(None)) + "\n")
    try:
        rc = main(["render", str(mesh), "-o", str(tmp_path / "v"), *argv_tail])
    except SystemExit as exc:  # argparse refuses an unconvertible flag itself (exit 2, usage line)
        rc = exc.code
    captured = capsys.readouterr()
    assert rc == 2 and "Traceback" not in captured.err
    assert captured.err.strip().splitlines()[-1].startswith(("crosslift: error:", "crosslift render: error:"))


# material libraries: random image statements naming files everywhere -----------------------------

N_MTL = 80
STATEMENTS = ["map_Kd", "map_Ks", "map_Ka", "map_Bump", "bump", "disp", "decal", "refl", "norm", "map_d"]


def material_tree(root):
    """``asset/`` (the mesh's folder) with images and other files of every kind, and files
    outside it; returns (the names an MTL in ``asset/`` may give, the images that may be carried)."""
    from crosslift.io.images import save_png

    asset, home = root / "asset", root / "home"
    (asset / "tex").mkdir(parents=True)
    (asset / ".cache").mkdir()
    home.mkdir(mode=0o700)
    for i, p in enumerate([asset / "a.png", asset / "tex" / "b.png", asset / ".h.png", asset / ".cache" / "c.png",
                           home / "secret.png"]):
        save_png(p, np.full((4, 4, 3), 40 * i, np.uint8))
    os.chmod(asset / "tex" / "b.png", 0o600)
    os.chmod(home / "secret.png", 0o600)
    (asset / "notes.txt").write_text("notes")
    (asset / "cut.png").write_bytes(b"\x89PNG\r\n\x1a\n\x00\x00")
    (home / ".gitconfig").write_text("[user]")
    os.symlink(home / "secret.png", asset / "out_link.png")
    os.symlink(asset / "a.png", asset / "in_link.png")
    names = ["a.png", "tex/b.png", "./tex/../a.png", "in_link.png", ".h.png", ".cache/c.png", "notes.txt",
             "cut.png", "missing.png", "out_link.png", "../home/secret.png", str(home / "secret.png"),
             "../home/.gitconfig", "~/.gitconfig", "/etc/passwd", "../" * 12 + "etc/passwd", "tex", "x" * 300,
             "a\x00.png", "\u00e9.png"]
    allowed = {"a.png", "tex/b.png", "./tex/../a.png", "in_link.png"}
    return names, allowed


def test_fuzzed_material_libraries_carry_only_images_from_their_folder(tmp_path):
    from crosslift.io.material import copy_material_library

    rng = random.Random(SEED)
    names, allowed = material_tree(tmp_path)
    asset = tmp_path / "asset"
    sources = {os.path.realpath(asset / n): (asset / n).read_bytes() for n in allowed}
    seen = {"copied": 0, "skipped": 0}
    for i in range(N_MTL):
        picked = [rng.choice(names) for _ in range(rng.randrange(1, 6))]
        lines = ["newmtl m", "Kd 1 1 1"] + [f"{rng.choice(STATEMENTS)} {n}" for n in picked]
        mtl = asset / f"m{i}.mtl"
        mtl.write_text("\n".join(rng.sample(lines, len(lines))) + "\n")
        out = tmp_path / f"out{i}"
        written, skipped = copy_material_library(mtl, out / "q.mtl")
        seen["copied"] += len(written) - 1
        seen["skipped"] += len(skipped)
        assert sorted(n for n, _ in skipped) == sorted(n for n in picked if n not in allowed)
        for name in os.listdir(out):
            assert not name.startswith("."), name
            if name == "q.mtl":
                continue
            data = (out / name).read_bytes()
            src = [p for p, b in sources.items() if b == data and os.path.basename(p) == name]
            assert src, name  # a copy of an allowed image, byte for byte
            mode = stat.S_IMODE(os.stat(out / name).st_mode)
            assert mode & ~stat.S_IMODE(os.stat(src[0]).st_mode) == 0, (name, oct(mode))
        text = (out / "q.mtl").read_text()
        assert "secret" not in text and "passwd" not in text and "notes" not in text and "gitconfig" not in text
    assert seen["copied"] > 20 and seen["skipped"] > 100, seen


# runs killed at random moments of their writes: the next run takes the folder over ------------

N_KILLS = 30
NAMES = ["config.toml", "field.npz", "field.rosy", "quads.obj", "quads.png", "metrics.json", "report.html",
         "views/front_depth.png", "views/left_normal.png", "guidance/front.png", "quads_texture.png"]


def _killed_run(out, plan, kill_at):
    """In a forked child: hold ``out`` (with --overwrite), do ``plan`` (names, each written whole
    or left half-written) and be killed (SIGKILL) before step ``kill_at``."""
    unfinished = []
    with OutputFolder(out, overwrite=True, command="run"):
        for i, (name, whole) in enumerate(plan):
            if i == kill_at:
                break
            cm = atomic_write(out / name)
            fh = cm.__enter__()
            fh.write("x" * (i + 1))
            if whole:
                cm.__exit__(None, None, None)
            else:
                fh.flush()
                unfinished.append(cm)  # a write the kill cuts short: its temporary file stays
        os.kill(os.getpid(), signal.SIGKILL)


def test_fuzzed_kills_leave_folders_the_next_run_takes_over(tmp_path):
    rng = random.Random(SEED)
    for case in range(N_KILLS):
        out = tmp_path / f"o{case}"
        out.mkdir()
        (out / "notes.txt").write_text("mine")  # the user's, kept by --overwrite
        plan = [(rng.choice(NAMES), rng.random() < 0.7) for _ in range(rng.randrange(1, 8))]
        kill_at = rng.randrange(len(plan) + 1)
        for _ in range(rng.randrange(2)):  # killed once or twice in a row
            pid = os.fork()
            if pid == 0:
                try:
                    _killed_run(out, plan, kill_at)
                finally:
                    os._exit(1)
            _, status = os.waitpid(pid, 0)
            assert os.WIFSIGNALED(status), (case, plan, kill_at)
        with OutputFolder(out, overwrite=True, command="run"):
            left = sorted(os.path.relpath(os.path.join(d, n), out) for d, _, names in os.walk(out) for n in names)
            # only the user's file, the caches a run reuses, and the run's own two
            assert all(f in ("notes.txt", LOCK, MANIFEST) or f.startswith("guidance/") and not f.endswith(".tmp")
                       for f in left), (case, plan, kill_at, left)
        assert (out / "notes.txt").read_text() == "mine" and not (out / LOCK).exists()


# special, oversized and oddly named inputs (second sweep) ------------------------------------------

HAZARDS = ["fifo", "dev-zero", "sparse-zeros", "nul", "not-utf8-name", "ply-count"]
N_HAZARD = 24


def hazard_case(rng, folder, i):
    """A mesh (or what a mesh names) made hostile in one way; returns the mesh path to give."""
    kind, ext = rng.choice(HAZARDS), rng.choice(["obj", "off", "ply", "stl", "gltf"])
    name = f"h{i:02d}.{ext}" if kind != "not-utf8-name" else os.fsdecode(b"h%02d\xff\xfe." % i) + ext
    path = folder / name
    body = ("\n".join(obj_text(None)) if ext == "obj" else "\n".join(off_text(None)) if ext == "off" else
            "\n".join(ply_text(None)) if ext == "ply" else "\n".join(stl_text(None)) if ext == "stl" else "{}")
    if kind == "fifo":
        os.mkfifo(path)
    elif kind == "dev-zero":
        os.symlink("/dev/zero", path)
    elif kind == "sparse-zeros":
        with open(path, "wb") as fh:
            fh.truncate(rng.choice([1 << 20, 1 << 28]))
    elif kind == "nul":
        data = bytearray((body + "\n").encode())
        data[rng.randrange(len(data))] = 0
        path.write_bytes(bytes(data))
    elif kind == "ply-count":
        path = path.with_suffix(".ply")
        count = f"element vertex {10 ** rng.randrange(9, 19)}"
        path.write_text("\n".join(ply_text(None)).replace("element vertex 6", count))
    else:
        path.write_text(body + "\n")
    return kind, path


def test_fuzzed_special_files_end_at_once_in_one_line(tmp_path, capsys):
    import signal
    import time

    def stop(signum, frame):
        raise TimeoutError("blocked on a special file")

    old = signal.signal(signal.SIGALRM, stop)
    rng = random.Random(SEED + 1)
    folder = tmp_path / "hazards"
    folder.mkdir()
    kinds = set()
    try:
        for i in range(N_HAZARD):
            kind, path = hazard_case(rng, folder, i)
            kinds.add(kind)
            signal.alarm(20)
            t0 = time.monotonic()
            rc = main(["info", str(path)])
            signal.alarm(0)
            check(rc, capsys.readouterr(), folder)
            assert time.monotonic() - t0 < 15, path
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, old)
    assert kinds == set(HAZARDS), kinds


@pytest.mark.parametrize("argv_tail", [["--scale", "1e-300"], ["--scale", "5e-324"], ["--scale", "1e-310"],
                                       ["--scale", "1e300"], ["--quads", "1e308"]])
def test_fuzzed_sizes_are_one_line(tmp_path, capsys, argv_tail):
    mesh = tmp_path / "m.obj"
    mesh.write_text("\n".join(obj_text(None)) + "\n")
    try:
        rc = main(["run", str(mesh), "-o", str(tmp_path / "o"), "--prior", "smooth", "--resolution", "16",
                   *argv_tail])
    except SystemExit as exc:  # argparse refuses an unconvertible flag itself (exit 2, usage line)
        rc = exc.code
    captured = capsys.readouterr()
    assert rc == 2 and "Traceback" not in captured.err and "internal error" not in captured.err, captured.err
