"""The vectorized OBJ reader gives what the line-by-line reader gives, for every corner form,
negative indices, polygons and line endings; what it cannot read goes to the general reader."""

import numpy as np
import pytest

from crosslift.io import obj as obj_module
from crosslift.io.obj import read_obj_arrays
from crosslift.mesh import load as load_module


def general(path):
    """The line-by-line reader alone."""
    orig = obj_module.read_obj_arrays
    obj_module.read_obj_arrays = lambda data: None
    try:
        return load_module._read_obj(str(path))
    finally:
        obj_module.read_obj_arrays = orig


def cube_obj(form, negative=False, colours=False, crlf=False, vt3=False):
    V = [[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [0, 0, 1], [1, 0, 1], [1, 1, 1], [0, 1, 1]]
    Q = [[0, 3, 2, 1], [4, 5, 6, 7], [0, 1, 5, 4], [1, 2, 6, 5], [2, 3, 7, 6], [3, 0, 4, 7]]
    lines = ["# cube", "o cube"]
    lines += [f"v {x} {y} {z}" + (" 0.5 0.5 0.5" if colours else "") for x, y, z in V]
    lines += [f"vt {i / 8} {1 - i / 8}" + (" 0" if vt3 else "") for i in range(8)]
    lines += ["vn 0 0 1"]
    lines.append("g faces")
    for k, q in enumerate(Q):
        if k == 3:  # split one quad into two triangles: triangles and quads mixed
            polys = [q[:3], [q[0], q[2], q[3]]]
        else:
            polys = [q]
        for p in polys:
            idx = [(i - 8 if negative else i + 1) for i in p]
            corner = {"v": "{0}", "v/t": "{0}/{0}", "v//n": "{0}//1", "v/t/n": "{0}/{0}/1"}[form]
            lines.append("f " + " ".join(corner.format(i) for i in idx))
    return ("\r\n" if crlf else "\n").join(lines) + "\n"


@pytest.mark.parametrize("form", ["v", "v/t", "v//n", "v/t/n"])
@pytest.mark.parametrize("negative", [False, True])
def test_fast_reader_matches_line_reader(tmp_path, form, negative):
    p = tmp_path / "c.obj"
    p.write_text(cube_obj(form, negative=negative, colours=negative, crlf=negative, vt3=not negative))
    assert read_obj_arrays(p.read_bytes()) is not None  # the fast path took it
    fast, ref = load_module._read_obj(str(p)), general(p)
    for a, b in zip(fast[:-1], ref[:-1]):
        if isinstance(b, np.ndarray) or b is None:
            assert (a is None and b is None) or np.array_equal(a, b)
        else:
            assert a == b
    # the attributes (colours, materials, groups, material file) agree too
    assert fast[-1].keys() == ref[-1].keys()
    for key, b in ref[-1].items():
        a = fast[-1][key]
        assert (a is None and b is None) or (np.array_equal(a, b) if isinstance(b, np.ndarray) else a == b), key
    assert (fast[-1]["vertex_colors"] is not None) == negative
    assert fast[-1]["groups"] == ["faces"] and np.all(fast[-1]["face_group"] == 0)
    V, F, uv = fast[:3]
    assert F.shape == (12, 3) and fast[5] == 7 and fast[7] == 5  # 7 face lines, 5 quads
    assert (uv is not None) == (form in ("v/t", "v/t/n"))
    if uv is not None:
        # the uv of a corner is the one of its vertex (vt i belongs to v i here)
        np.testing.assert_allclose(uv[..., 0], F / 8)


def test_fallbacks_to_line_reader(tmp_path):
    # mixed corner forms and indented records: the general reader takes them, same result
    text = cube_obj("v/t").replace("f 1/1 4/4 3/3 2/2", "f 1 4/4 3/3 2//1")
    assert read_obj_arrays(text.encode()) is None
    text2 = cube_obj("v").replace("\nv ", "\n  v ")
    assert read_obj_arrays(text2.encode()) is None
    p = tmp_path / "i.obj"
    p.write_text(text2)
    assert load_module._read_obj(str(p))[1].shape == (12, 3)


def test_malformed_number_gets_a_line_number(tmp_path):
    from crosslift.errors import MeshError

    p = tmp_path / "bad.obj"
    p.write_text(cube_obj("v").replace("v 1 1 0", "v 1 one 0"))
    with pytest.raises(MeshError, match=r"line \d+: malformed 'v' line"):
        load_module.load_mesh(p)


def test_a_face_continued_on_the_next_line_is_one_face(tmp_path):
    # trimesh's wallhole.obj: "f 14 17 18 19 11 15 12 \" then "16 10 13 9" (the OBJ line continuation)
    from crosslift.io.obj import read_obj

    p = tmp_path / "cont.obj"
    p.write_text("v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nf 1 2 \\\n3 4\n")
    got = read_obj(str(p))
    assert got.n_polygons == 1 and len(got.F) == 2
    np.testing.assert_array_equal(np.unique(got.F), [0, 1, 2, 3])
