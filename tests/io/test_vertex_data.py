"""Per-vertex density files and vertex colours (issue 15, painted density)."""

import numpy as np
import pytest
import trimesh

from crosslift.errors import InputError
from crosslift.io.vertex_data import read_vertex_colors, read_vertex_scalars


def test_scalars_from_npy_and_text(tmp_path):
    np.save(tmp_path / "a.npy", np.arange(4.0).reshape(2, 2))
    assert np.array_equal(read_vertex_scalars(tmp_path / "a.npy"), [0, 1, 2, 3])
    (tmp_path / "a.txt").write_text("1.5\n2, 3  # comment\n\n4e0\n")
    assert np.array_equal(read_vertex_scalars(tmp_path / "a.txt"), [1.5, 2, 3, 4])
    (tmp_path / "bad.txt").write_text("1 two 3\n")
    with pytest.raises(InputError, match="cannot read the density file"):
        read_vertex_scalars(tmp_path / "bad.txt")
    with pytest.raises(InputError, match="not found"):
        read_vertex_scalars(tmp_path / "missing.npy")


def test_obj_and_ply_vertex_colours(tmp_path):
    obj = tmp_path / "c.obj"
    obj.write_text("v 0 0 0 1 0 0\nv 1 0 0 0 0 1\nv 0 1 0 0.5 0.5 0.5\nf 1 2 3\n")
    assert np.allclose(read_vertex_colors(obj), [[1, 0, 0], [0, 0, 1], [0.5, 0.5, 0.5]])
    plain = tmp_path / "p.obj"
    plain.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")
    with pytest.raises(InputError, match="no vertex colours"):
        read_vertex_colors(plain)
    m = trimesh.Trimesh([[0, 0, 0], [1, 0, 0], [0, 1, 0]], [[0, 1, 2]], process=False,
                        vertex_colors=[[255, 0, 0, 255], [0, 0, 255, 255], [255, 255, 255, 255]])
    ply = tmp_path / "c.ply"
    m.export(ply)
    assert np.allclose(read_vertex_colors(ply), [[1, 0, 0], [0, 0, 1], [1, 1, 1]])
