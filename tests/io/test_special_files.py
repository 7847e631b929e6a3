"""Special files and unbounded reads: a named pipe, a device or a huge file named as a mesh, a
material library, a glTF buffer, a texture or a config file is refused in one line at once,
never read (a pipe would wait for ever for a writer, /dev/zero never ends)."""

from __future__ import annotations

import os
import signal
import time

import numpy as np
import pytest

from crosslift.cli import main
from crosslift.config import load_config
from crosslift.errors import InputError, MeshError
from crosslift.io.images import read_image
from crosslift.io.material import MAX_BYTES, material_library
from crosslift.io.paths import open_regular, read_regular, require_regular_file
from crosslift.io.ply import PlyError, read_ply
from crosslift.mesh.load import load_mesh

TRI = "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nf 1 2 3\nf 1 3 4\nf 1 4 2\nf 2 4 3\n"


@pytest.fixture(autouse=True)
def bounded():
    """Every test here ends in seconds: a read that blocks fails the test instead of hanging it."""
    def stop(signum, frame):
        raise TimeoutError("blocked on a special file")

    old = signal.signal(signal.SIGALRM, stop)
    signal.alarm(20)
    yield
    signal.alarm(0)
    signal.signal(signal.SIGALRM, old)


def fifo(path):
    os.mkfifo(path)
    return path


def error_line(capsys):
    err = capsys.readouterr().err
    lines = [ln for ln in err.splitlines() if ln.startswith("crosslift: error:")]
    assert len(lines) == 1 and "Traceback" not in err and "internal error" not in err, err
    return lines[0]


@pytest.mark.parametrize("name", ["m.obj", "m.off", "m.ply", "m.stl", "m.glb"])
def test_a_named_pipe_as_the_mesh_is_refused(tmp_path, capsys, name):
    p = fifo(tmp_path / name)
    assert main(["info", str(p)]) == 2
    assert "named pipe (FIFO), not a regular file" in error_line(capsys)


def test_open_regular_refuses_pipes_and_devices(tmp_path):
    with pytest.raises(InputError, match="named pipe"):
        open_regular(fifo(tmp_path / "p"), "file")
    with pytest.raises(InputError, match="a device"):
        read_regular("/dev/zero", "file")
    with pytest.raises(MeshError, match="a device"):
        require_regular_file("/dev/null", "mesh file", MeshError)
    require_regular_file(tmp_path / "missing", "file")  # the reader says it is missing


@pytest.mark.filterwarnings("ignore::UserWarning")
def test_a_named_pipe_as_material_library_or_texture_is_skipped(tmp_path, capsys):
    fifo(tmp_path / "m.mtl")
    (tmp_path / "m.obj").write_text("mtllib m.mtl\n" + TRI)
    assert material_library(tmp_path / "m.obj", "m.mtl") == (None, "not a file")
    assert len(load_mesh(tmp_path / "m.obj").F) == 4  # read without its materials, with a warning
    (tmp_path / "n.obj").write_text("mtllib n.mtl\n" + TRI)
    (tmp_path / "n.mtl").write_text("newmtl a\nmap_Kd t.png\n")
    fifo(tmp_path / "t.png")
    assert load_mesh(tmp_path / "n.obj").texture is None
    with pytest.raises(Exception, match="named pipe|not found"):
        read_image(tmp_path / "t.png", "texture image")


@pytest.mark.filterwarnings("ignore::UserWarning")
def test_dev_zero_as_material_library_is_never_read(tmp_path):
    os.symlink("/dev/zero", tmp_path / "z.mtl")
    (tmp_path / "m.obj").write_text("mtllib /dev/zero\n" + TRI)
    (tmp_path / "n.obj").write_text("mtllib z.mtl\n" + TRI)
    t0 = time.monotonic()
    assert load_mesh(tmp_path / "m.obj").material_file is None
    assert load_mesh(tmp_path / "n.obj").material_file is None
    assert time.monotonic() - t0 < 5


def test_a_material_library_over_the_cap_is_skipped(tmp_path):
    with open(tmp_path / "big.mtl", "wb") as fh:
        fh.truncate(MAX_BYTES + 1)  # sparse: no disk used
    path, why = material_library(tmp_path / "m.obj", "big.mtl")
    assert path is None and "larger than" in why


def _gltf(folder, buffer_name):
    import trimesh

    files = trimesh.creation.icosphere(1).export(file_type="gltf")
    names = [k for k in files if k.endswith(".bin")]
    text = files["model.gltf"].decode()
    for k in names:
        text = text.replace(f'"{k}"', f'"{buffer_name}"' if k == names[0] else f'"{k}"')
        (folder / k).write_bytes(files[k])
    (folder / "model.gltf").write_text(text)
    return folder / "model.gltf"


@pytest.mark.parametrize("kind", ["fifo", "dev-zero-link", "outside"])
def test_gltf_buffers_are_regular_files_inside_its_folder(tmp_path, capsys, kind):
    if kind == "fifo":
        path = _gltf(tmp_path, "pipe.bin")
        fifo(tmp_path / "pipe.bin")
    elif kind == "dev-zero-link":
        path = _gltf(tmp_path, "zero.bin")
        os.symlink("/dev/zero", tmp_path / "zero.bin")
    else:
        path = _gltf(tmp_path, "../elsewhere.bin")
        (tmp_path.parent / "elsewhere.bin").write_bytes(b"\0" * 64)
    assert main(["info", str(path)]) == 2
    line = error_line(capsys)
    assert "only a regular file inside the mesh's folder" in line


def test_a_named_pipe_as_config_or_texture_is_one_line(tmp_path, capsys):
    (tmp_path / "m.obj").write_text(TRI)
    with pytest.raises(InputError, match="named pipe"):
        load_config(fifo(tmp_path / "c.toml"))
    fifo(tmp_path / "tex.png")
    rc = main(["render", str(tmp_path / "m.obj"), "-o", str(tmp_path / "o"), "--texture", str(tmp_path / "tex.png"),
               "--resolution", "32"])
    assert rc == 2 and "named pipe" in error_line(capsys)


@pytest.mark.parametrize("ext", ["obj", "off", "ply", "stl", "gltf", "glb"])
def test_a_sparse_file_of_zeros_stops_at_its_first_chunk(tmp_path, capsys, ext):
    p = tmp_path / f"zeros.{ext}"
    with open(p, "wb") as fh:
        fh.truncate(1 << 30)  # sparse: 1 GiB of zeros, no disk used
    t0 = time.monotonic()
    assert main(["info", str(p)]) == 2
    line = error_line(capsys)
    # a small machine refuses the size itself
    assert any(w in line for w in ("NUL bytes", "memory", "not a PLY", "not a binary STL", "JSON", "glTF")), line
    assert time.monotonic() - t0 < 10


def test_zeros_after_the_records_stop_at_their_line(tmp_path):
    p = tmp_path / "m.obj"
    p.write_bytes(TRI.encode() + b"# x\0y\n" + b"\0" * 8192)
    with pytest.raises(MeshError, match="line 9: NUL bytes"):
        load_mesh(p)
    p.write_bytes(TRI.encode() + b"# x\0y\n")  # a stray NUL byte in a comment spoils nothing
    assert len(load_mesh(p).F) == 4


def test_ply_row_counts_beyond_the_file_are_refused_before_allocating(tmp_path):
    head = (b"ply\nformat binary_little_endian 1.0\nelement vertex 1000000000000\nproperty float x\n"
            b"property float y\nproperty float z\nelement face 1\nproperty list uchar int vertex_indices\n"
            b"end_header\n")
    p = tmp_path / "m.ply"
    p.write_bytes(head + np.zeros(36, np.float32).tobytes())
    with pytest.raises(PlyError, match="declares 1,000,000,000,000 rows"):
        read_ply(p)
    a = tmp_path / "a.ply"
    a.write_bytes(head.replace(b"binary_little_endian", b"ascii") + b"0 0 0\n" * 3)
    with pytest.raises(PlyError, match="declares"):
        read_ply(a)


def test_a_mesh_whose_parsing_cannot_fit_is_refused_naming_the_file(tmp_path, monkeypatch, capsys):
    from crosslift import limits

    p = tmp_path / "m.obj"
    p.write_text(TRI * 50)
    monkeypatch.setattr(limits, "available_memory", lambda: 4096)
    assert main(["info", str(p)]) == 2
    line = error_line(capsys)
    assert "mesh file" in line and "memory" in line and "--resolution" not in line


def test_eval_reads_gltf_buffers_only_as_regular_files(tmp_path, capsys):
    path = _gltf(tmp_path, "pipe.bin")
    fifo(tmp_path / "pipe.bin")
    (tmp_path / "m.obj").write_text(TRI)
    rc = main(["eval", str(path), "--input", str(tmp_path / "m.obj")])
    assert rc == 2 and "only a regular file inside the mesh's folder" in error_line(capsys)
