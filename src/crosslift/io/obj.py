"""Vectorized OBJ parsing for large files (millions of faces in a few seconds).

The bytes are split into lines with numpy; the ``v``, ``vt`` and ``f`` lines are gathered per
run of consecutive lines of the same kind, their tags blanked, and their numbers parsed by
``np.fromstring`` in one C pass each. Face corners in any one of the forms ``a``, ``a/t``,
``a//n``, ``a/t/n`` (the same form in the whole file), negative indices (counted back from
the last vertex defined before the face, as the OBJ specification says) and polygons of any
size are handled. Anything else (indented records, mixed corner forms, malformed numbers)
returns None, and the caller's line-by-line reader reports it with a line number.
"""

from __future__ import annotations

import io
import re
from collections.abc import Iterable, Sequence

import numpy as np

from crosslift.core.topology import PolygonFaces, polygon_corners
from crosslift.errors import MeshError
from crosslift.io.atomic import atomic_write
from crosslift.io.paths import StrPath
from crosslift.io.ply import polygons_to_triangles
from crosslift.io.text import WHITESPACE, leading_values, read_text_mesh_bytes, tokens_per_line

__all__ = ["ObjArrays", "read_obj", "read_obj_arrays", "polygons_of_fans", "write_obj"]

class ObjArrays:
    """Result of :func:`read_obj_arrays`.

    Attributes
    ----------
    V : (n, 3) float64
    F : (m, 3) int64, 0-based, polygons fanned
    uv : (m, 3, 2) float64 or None (only when every corner has a texture coordinate)
    poly_of_tri : (m,) int64 face line of every triangle
    n_poly, n_skipped, n_polygons : int
        Face lines; those with fewer than 3 corners; those with more than 3.
    mtllib : str or None
    vertex_colors : (n, 3) float64 or None
        ``v x y z r g b`` colours (only when every vertex has one).
    poly_material, poly_group : (n_poly,) int64 or None
        Index into ``materials`` (``usemtl``) / ``groups`` (``g``, else ``o``) of every face line,
        -1 before the first such record; None when the file has none.
    materials, groups : list of str
    """

    def __init__(self, V: np.ndarray, F: np.ndarray, uv: np.ndarray | None, poly_of_tri: np.ndarray, n_poly: int,
                 n_skipped: int, n_polygons: int, mtllib: str | None, vertex_colors: np.ndarray | None = None,
                 poly_material: np.ndarray | None = None, materials: Iterable[str] = (),
                 poly_group: np.ndarray | None = None, groups: Iterable[str] = ()) -> None:
        self.V, self.F, self.uv, self.poly_of_tri = V, F, uv, poly_of_tri
        self.n_poly, self.n_skipped, self.n_polygons, self.mtllib = n_poly, n_skipped, n_polygons, mtllib
        self.vertex_colors = vertex_colors
        self.poly_material, self.materials = poly_material, list(materials)
        self.poly_group, self.groups = poly_group, list(groups)


def _records(data: bytes | bytearray, starts, ends, lines, tag_len):
    """The lines ``lines`` (sorted) joined, tags blanked; returns (uint8 buffer, line starts in it)."""
    if len(lines) == 0:
        return np.zeros(0, np.uint8), np.zeros(0, np.int64)
    brk = np.flatnonzero(np.diff(lines) != 1)
    first = lines[np.r_[0, brk + 1]]
    last = lines[np.r_[brk, len(lines) - 1]]
    joined = b"\n".join([data[s:e] for s, e in zip(starts[first].tolist(), ends[last].tolist())])
    buf = np.frombuffer(joined, np.uint8).copy()
    nl = np.flatnonzero(buf == 10)
    ls = np.r_[0, nl + 1]
    for k in range(tag_len):
        buf[ls + k] = 32
    return buf, ls


def _texcoords(data, starts, ends, tl):
    """(t, 2) float64 texture coordinates of the ``vt`` lines (a missing v is 0), or None."""
    buf, ls = _records(data, starts, ends, tl, 2)
    cnt = tokens_per_line(buf, ls)
    if np.any(cnt < 1):
        return None
    vals = np.fromstring(buf.tobytes(), dtype=np.float64, sep=" ")
    st = np.cumsum(cnt) - cnt
    return np.stack([vals[st], np.where(cnt >= 2, vals[np.minimum(st + 1, len(vals) - 1)], 0.0)], axis=1)


def _face_numbers(data, starts, ends, fl):
    """The numbers of the ``f`` lines, one corner form for the whole file: (numbers (k * per,),
    corners per line, slashes per corner, 1 where the form is ``a//n``), or None."""
    buf, ls = _records(data, starts, ends, fl, 1)
    corners = tokens_per_line(buf, ls)
    slash = np.flatnonzero(buf == ord("/"))
    nslash = np.bincount(np.searchsorted(ls, slash, side="right") - 1, minlength=len(ls))
    per = int(nslash[0] // max(corners[0], 1)) if len(ls) else 0
    if per > 2 or np.any(nslash != per * corners):
        return None
    double = 0
    if per == 2:
        dd = slash[1:][buf[slash[1:] - 1] == ord("/")]
        ndouble = np.bincount(np.searchsorted(ls, dd, side="right") - 1, minlength=len(ls))
        if np.all(ndouble == corners):
            double = 1
        elif np.any(ndouble):
            return None
    buf[slash] = 32
    return np.fromstring(buf.tobytes(), dtype=np.int64, sep=" "), corners, per, double


def _zero_based(idx, defined, fl, line_of_corner):
    """0-based indices of OBJ corner indices ``idx`` (1-based, or negative: counted back from the
    records of ``defined``, the line numbers of the ``v`` or ``vt`` records, before the face)."""
    if not np.any(idx < 0):
        return idx - 1
    before = np.searchsorted(defined, fl)[line_of_corner]
    return np.where(idx > 0, idx - 1, before + idx)


def _record_labels(data, starts, ends, rec, fl):
    """For records ``rec`` (line numbers of ``usemtl`` or ``g`` lines, sorted): the index (into
    the returned names) of the record in force at every face line ``fl``, -1 before the first;
    ``(None, [])`` when there are none."""
    if len(rec) == 0:
        return None, []
    names = [(data[starts[i]:ends[i]].decode("utf-8", "replace").split(None, 1)[1:] or [""])[0].strip()
             for i in rec.tolist()]
    uniq = list(dict.fromkeys(names))
    ids = np.array([uniq.index(n) for n in names], dtype=np.int64)
    k = np.searchsorted(rec, fl) - 1
    return np.where(k >= 0, ids[np.maximum(k, 0)], -1), uniq


def read_obj_arrays(data: bytes | bytearray) -> ObjArrays | None:
    """Parse OBJ bytes; None where the line-by-line reader must take over (see the module)."""
    a = np.frombuffer(data, np.uint8)
    if len(a) == 0:
        return None
    nl = np.flatnonzero(a == 10)
    starts = np.r_[0, nl + 1]
    ends = np.r_[nl, len(a)]
    pad = np.r_[a, np.zeros(3, np.uint8)]
    c0, c1, c2 = pad[starts], pad[starts + 1], pad[starts + 2]
    if np.any((c0 == 32) | (c0 == 9)):
        return None  # indented records (or blank lines with spaces): the general reader
    ws1, ws2 = WHITESPACE[c1], WHITESPACE[c2]
    is_v = (c0 == ord("v")) & ws1
    is_vt = (c0 == ord("v")) & (c1 == ord("t")) & ws2
    is_f = (c0 == ord("f")) & ws1
    vl, tl, fl = np.flatnonzero(is_v), np.flatnonzero(is_vt), np.flatnonzero(is_f)
    if len(vl) == 0 or len(fl) == 0:
        return None
    is_use = (c0 == ord("u")) & (c1 == ord("s")) & (c2 == ord("e"))
    use = np.array([i for i in np.flatnonzero(is_use).tolist() if data[starts[i]:starts[i] + 7] == b"usemtl "],
                   dtype=np.int64)
    grp = np.flatnonzero((c0 == ord("g")) & ws1)
    if len(grp) == 0:
        grp = np.flatnonzero((c0 == ord("o")) & ws1)
    mtllib = None
    for i in np.flatnonzero(c0 == ord("m")).tolist():
        line = data[starts[i]:ends[i]].decode("utf-8", "replace")
        if line.startswith("mtllib ") and line.split(None, 1)[1:]:
            mtllib = line.split(None, 1)[1].strip()
    try:
        # vertices: 3 coordinates (extra values, e.g. colours, are ignored)
        buf, ls = _records(data, starts, ends, vl, 1)
        cnt = tokens_per_line(buf, ls)
        if np.any(cnt < 3):
            return None
        vals = np.fromstring(buf.tobytes(), dtype=np.float64, sep=" ")
        V = leading_values(vals, cnt, 3)
        # ``v x y z r g b``: per-vertex colours (kept only when every vertex has them)
        colors = vals.reshape(-1, 6)[:, 3:] if np.all(cnt == 6) else None
        VT = _texcoords(data, starts, ends, tl) if len(tl) else None
        faces = _face_numbers(data, starts, ends, fl)
    except ValueError:
        return None  # a malformed number: the general reader names the line
    if faces is None or (len(tl) and VT is None):
        return None
    nums, corners, per, double = faces
    per_corner = {0: 1, 1: 2, 2: 3}[per] - double
    if len(nums) != per_corner * int(corners.sum()):
        return None
    nums = nums.reshape(-1, per_corner)
    if np.any(nums == 0):
        return None  # index 0 does not exist in OBJ: the general reader reports it
    line_of_corner = np.repeat(np.arange(len(fl)), corners)
    vi = _zero_based(nums[:, 0], vl, fl, line_of_corner)
    F, poly, n_polygons, n_skipped = polygons_to_triangles(vi, corners)
    uv = None
    if per >= 1 and not double and VT is not None:
        ti = _zero_based(nums[:, 1], tl, fl, line_of_corner)
        T = polygons_to_triangles(ti, corners)[0]
        if len(T) and T.min() >= 0 and T.max() < len(VT):
            uv = VT[T]
    mat, materials = _record_labels(data, starts, ends, use, fl)
    group, groups = _record_labels(data, starts, ends, grp, fl)
    return ObjArrays(np.ascontiguousarray(V), F, uv, poly, len(fl), n_skipped, n_polygons, mtllib,
                     None if colors is None else np.ascontiguousarray(colors), mat, materials, group, groups)


def read_obj(path: StrPath) -> ObjArrays:
    """Read an OBJ file: the one OBJ reader of the package (meshes to remesh and quad meshes).

    The vectorized parser takes the common files; anything else goes to the line-by-line
    parser, which names a bad line.

    Raises
    ------
    MeshError
        Unreadable file, malformed records, faces using vertices the file does not define.
    """
    data = read_text_mesh_bytes(path)
    if b"\\\n" in data or b"\\\r\n" in data:
        # a line ending in a backslash continues on the next (the OBJ format allows it)
        data = bytearray(re.sub(rb"\\\r?\n", b" ", bytes(data)))
    fast = read_obj_arrays(data)
    if fast is None:
        return parse_obj_lines(data.decode("utf-8", errors="replace"), path)
    if len(fast.F) and int(fast.F.max()) >= len(fast.V):
        raise MeshError(f"{path}: faces use vertex {int(fast.F.max()) + 1} (index out of range) but the file "
                        f"defines only {len(fast.V)} vertices; the file is corrupt or truncated, re-export it")
    return fast


def parse_obj_lines(text: str, path: StrPath) -> ObjArrays:
    """The line-by-line OBJ parser (any record layout), with the line number of a bad record."""
    V, VT, tris, tri_uv, poly_of_tri = [], [], [], [], []
    colors: list = []
    labels: dict[str, list[int]] = {"usemtl": [], "g": [], "o": []}
    names: dict[str, dict[str, int]] = {"usemtl": {}, "g": {}, "o": {}}
    current = {"usemtl": -1, "g": -1, "o": -1}
    mtllib = None
    n_poly = n_skipped = n_polygons = 0
    max_index = 0
    with io.StringIO(text) as fh:
        for lineno, line in enumerate(fh, 1):
            parts = line.split()
            if not parts:
                continue
            tag = parts[0]
            try:
                if tag == "v":
                    V.append([float(t) for t in parts[1:4]])
                    if len(V[-1]) != 3:
                        raise ValueError("a vertex needs 3 coordinates")
                    colors.append([float(t) for t in parts[4:7]] if len(parts) == 7 else None)
                elif tag == "vt":
                    VT.append([float(t) for t in parts[1:3]] + [0.0] * (2 - len(parts[1:3])))
                elif tag == "f":
                    idx, tix, top = _face_record(parts[1:], len(V), len(VT))
                    for key in labels:
                        labels[key].append(current[key])
                    max_index = max(max_index, top)
                    if len(idx) < 3:
                        n_skipped += 1
                        n_poly += 1
                        continue
                    n_polygons += len(idx) > 3
                    for k in range(1, len(idx) - 1):
                        tris.append((idx[0], idx[k], idx[k + 1]))
                        tri_uv.append((tix[0], tix[k], tix[k + 1]))
                        poly_of_tri.append(n_poly)
                    n_poly += 1
                elif tag == "mtllib" and len(parts) > 1:
                    mtllib = line.split(None, 1)[1].strip()
                elif tag in current:
                    name = line.split(None, 1)[1].strip() if len(parts) > 1 else ""
                    current[tag] = names[tag].setdefault(name, len(names[tag]))
                elif not tag.startswith("#") and (not tag.isascii() or not tag.isprintable()):
                    # a garbled record (stray bytes before 'v' or 'f') would silently lose a
                    # vertex and shift every face after it
                    raise ValueError(f"unknown record {tag[:20]!r}")
            except ValueError as exc:
                raise MeshError(
                    f"{path}, line {lineno}: malformed '{tag}' line ({exc}); fix or re-export the file"
                ) from exc
    if max_index > len(V):
        # also keeps an index like 1e23 (written out) from overflowing the int64 array below
        raise MeshError(f"{path}: faces use vertex {max_index} (index out of range) but the file defines only "
                        f"{len(V)} vertices; the file is corrupt or truncated, re-export it")
    Va = np.array(V, dtype=np.float64).reshape(-1, 3)
    Fa = np.array(tris, dtype=np.int64).reshape(-1, 3)
    uv = None
    if len(VT) and len(tri_uv) and all(t is not None for c in tri_uv for t in c):
        Ta = np.array(tri_uv, dtype=np.int64).reshape(-1, 3)
        if Ta.min() >= 0 and Ta.max() < len(VT):
            uv = np.array(VT, dtype=np.float64)[Ta]
    vc = np.array(colors, dtype=np.float64) if colors and all(c is not None for c in colors) else None
    gkey = "g" if names["g"] else "o"

    def label(key):
        return (np.array(labels[key], dtype=np.int64), list(names[key])) if names[key] else (None, [])

    return ObjArrays(Va, Fa, uv, np.array(poly_of_tri, dtype=np.int64), n_poly, n_skipped, n_polygons, mtllib,
                     vc, *label("usemtl"), *label(gkey))


def _face_record(corners, nv: int, nt: int):
    """0-based vertex and texture indices of one ``f`` record (negative indices count back from
    the ``nv`` vertices and ``nt`` texture coordinates read so far, as the OBJ specification says;
    None where a corner has no texture index), and the largest vertex index written."""
    idx: list[int] = []
    tix: list[int | None] = []
    top = 0
    for p in corners:
        sp_ = p.split("/")
        i = int(sp_[0])
        top = max(top, abs(i))
        idx.append(i - 1 if i > 0 else nv + i if i < 0 else -1)
        if len(sp_) > 1 and sp_[1]:
            t = int(sp_[1])
            tix.append(t - 1 if t > 0 else nt + t if t < 0 else -1)
        else:
            tix.append(None)
    return idx, tix, top




def polygons_of_fans(F: np.ndarray, poly_of_tri: np.ndarray) -> list:
    """The polygons whose fans are the triangles ``F`` (m, 3) (consecutive per polygon, as
    :func:`polygons_to_triangles` makes them): the first triangle's corners, then the last
    corner of each further one. Returns a list of (k_i,) int64 arrays."""
    F = np.asarray(F, dtype=np.int64)
    poly = np.asarray(poly_of_tri, dtype=np.int64)
    if len(F) == 0:
        return []
    first = np.r_[True, poly[1:] != poly[:-1]]
    # a first triangle gives its 3 corners, the others their last one
    keep = np.zeros(F.shape, dtype=bool)
    keep[:, 2] = True
    keep[first, :2] = True
    flat = F[keep]
    sizes = np.bincount(np.cumsum(first) - 1) + 2
    return np.split(flat, np.cumsum(sizes)[:-1])


def _runs(labels):
    """Start indices of the runs of equal values in ``labels`` (m,), and each run's value."""
    labels = np.asarray(labels)
    start = np.flatnonzero(np.r_[True, labels[1:] != labels[:-1]]) if len(labels) else np.zeros(0, np.int64)
    return start, labels[start]


def write_obj(path: StrPath, V: np.ndarray, faces: PolygonFaces, corner_uv: np.ndarray | None = None,
              vertex_colors: np.ndarray | None = None, face_material: np.ndarray | None = None,
              materials: Sequence[str] = (),
              mtllib: str | None = None, face_group: np.ndarray | None = None, groups: Sequence[str] = ()) -> None:
    """Write a polygon OBJ atomically (1-based ``v``, ``vt`` and ``f`` records).

    Parameters
    ----------
    V : (n, 3) float64
    faces : (m, k) int64 (or a list of (k_i,) arrays when there are no corner UVs)
    corner_uv : (m, k, 2) float64, optional
        Texture coordinates per face corner: a vertex on a UV seam has one per side. Equal
        coordinates share one ``vt`` record.
    vertex_colors : (n, 3) float64 in [0, 1], optional
        Written as ``v x y z r g b``.
    face_material, face_group : (m,) int64, optional
        Index into ``materials`` / ``groups`` (-1: none) of every face; a ``usemtl`` / ``g``
        record is written where it changes, the face order is kept.
    mtllib : str, optional
        Material file name for the ``mtllib`` record (relative to the OBJ).
    """
    V = np.asarray(V, dtype=np.float64)
    c = polygon_corners(faces, len(V))
    vi = (c.vertex + 1).astype(str)
    if corner_uv is not None:
        uvs = np.asarray(corner_uv, dtype=np.float64).reshape(-1, 2)
        if len(uvs) != len(c.vertex):
            raise ValueError(f"corner_uv must have one (u, v) per face corner ({len(c.vertex)}), got {len(uvs)}")
        VT, ti = np.unique(np.round(uvs, 12), axis=0, return_inverse=True)
        vi = np.char.add(np.char.add(vi, "/"), (ti.ravel() + 1).astype(str))
    labels = np.zeros((c.n_faces, 2), dtype=np.int64) - 1
    if face_material is not None:
        labels[:, 0] = face_material
    if face_group is not None:
        labels[:, 1] = face_group
    with atomic_write(path) as fh:
        fh.write(f"# {len(V)} vertices, {c.n_faces} faces (CrossLift)\n")
        if mtllib:
            fh.write(f"mtllib {mtllib}\n")
        if vertex_colors is not None:
            np.savetxt(fh, np.hstack([V, np.asarray(vertex_colors, dtype=np.float64)[:, :3]]),
                       fmt="v %.9g %.9g %.9g %.6g %.6g %.6g")
        else:
            np.savetxt(fh, V, fmt="v %.9g %.9g %.9g")
        if corner_uv is not None:
            np.savetxt(fh, VT, fmt="vt %.9g %.9g")
        lines = np.char.add("f ", [" ".join(vi[s:s + n]) for s, n in zip(c.start.tolist(), c.sizes.tolist())])
        key = labels[:, 0] * (len(groups) + 1) + labels[:, 1] if len(labels) else labels[:, 0]
        starts, _ = _runs(key)
        ends = np.r_[starts[1:], c.n_faces]
        prev = (-1, -1)
        for s, e in zip(starts.tolist(), ends.tolist()):
            mat, grp = int(labels[s, 0]), int(labels[s, 1])
            # a record stays in force until the next one: faces without a group (material)
            # after faces with one get OBJ's "default"
            if grp != prev[1]:
                fh.write(f"g {groups[grp] if grp >= 0 else 'default'}\n")
            if mat != prev[0]:
                fh.write(f"usemtl {materials[mat] if mat >= 0 else 'default'}\n")
            prev = (mat, grp)
            fh.write("\n".join(lines[s:e].tolist()) + "\n")
