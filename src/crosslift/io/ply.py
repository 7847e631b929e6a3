"""Vectorized PLY reader: every variant the format allows (Turk 1994; Bourke's PLY notes).

ASCII and binary (little- and big-endian) bodies, any scalar and list-length types, faces as
polygons of any size (fan-triangulated) and triangle strips (a ``tristrips`` element whose
lists hold vertex indices with ``-1`` restarts), elements the reader does not use (edges,
materials, ...) skipped, texture coordinates per vertex (``u v``, ``s t``, ``texture_u
texture_v``) or per face corner (a ``texcoord`` list of 2k floats).

Scalar elements are read with one ``np.frombuffer`` of a structured dtype. A list element is
read in one pass when all its lists have the same length (the common triangle mesh); otherwise
row offsets are found by a scan that handles each run of equal lengths with one numpy pass
(:func:`_list_offsets`), so a mesh of triangles with a few polygons costs a few passes.
"""

from __future__ import annotations

import os
import re
from dataclasses import dataclass, field

import numpy as np

from crosslift.core.topology import PolygonFaces
from crosslift.io.atomic import atomic_write
from crosslift.io.paths import StrPath, open_regular, read_regular
from crosslift.limits import mesh_file_bytes, require_memory

__all__ = ["PlyError", "PlyData", "read_ply", "strips_to_triangles", "write_ply"]

TYPES = {
    "char": "i1", "int8": "i1", "uchar": "u1", "uint8": "u1",
    "short": "i2", "int16": "i2", "ushort": "u2", "uint16": "u2",
    "int": "i4", "int32": "i4", "uint": "u4", "uint32": "u4",
    "float": "f4", "float32": "f4", "double": "f8", "float64": "f8",
}
FORMATS = {"ascii": None, "binary_little_endian": "<", "binary_big_endian": ">"}


class PlyError(ValueError):
    """A PLY file that cannot be read; the message is one line."""


@dataclass
class _Property:
    name: str
    dtype: str  # numpy type code without byte order
    count_dtype: str | None = None  # list length type, None for a scalar

    @property
    def is_list(self) -> bool:
        return self.count_dtype is not None


@dataclass
class _Element:
    name: str
    count: int
    properties: list = field(default_factory=list)


@dataclass
class PlyData:
    """What :func:`read_ply` found.

    Attributes
    ----------
    V : (n, 3) float64
    F : (m, 3) int64 triangles (polygons fanned, strips unrolled)
    face_of_tri : (m,) int64 input face (or strip) of every triangle
    n_input_faces : int
    n_polygons : int, input faces with more than 3 vertices
    n_skipped : int, input faces with fewer than 3 vertices
    uv : (m, 3, 2) float64 or None, per-corner texture coordinates
    texture_file : str or None, the ``comment TextureFile`` name
    vertex_colors : (n, 3) float64 in [0, 1] or None, ``red green blue`` of the vertices
    """

    V: np.ndarray
    F: np.ndarray
    face_of_tri: np.ndarray
    n_input_faces: int
    n_polygons: int = 0
    n_skipped: int = 0
    uv: np.ndarray | None = None
    texture_file: str | None = None
    vertex_colors: np.ndarray | None = None


def _parse_header(buf: bytes | bytearray):
    m = re.search(rb"end_header[ \t]*(\r\n|\n|\r)", buf[:1 << 20])
    if not buf.startswith(b"ply") or m is None:
        if buf.startswith(b"ply"):
            raise PlyError("the PLY header has no 'end_header' line (truncated or corrupt file)")
        raise PlyError("not a PLY file (it does not start with 'ply')")
    lines = buf[:m.start()].decode("latin-1").splitlines()
    fmt, elements, texture = None, [], None
    for lineno, line in enumerate(lines[1:], 2):
        parts = line.split()
        if not parts:
            continue
        key = parts[0]
        if key == "format":
            if len(parts) < 2 or parts[1] not in FORMATS:
                raise PlyError(f"header line {lineno}: unknown format '{line.strip()}'; use ascii, "
                               "binary_little_endian or binary_big_endian")
            fmt = parts[1]
        elif key == "element":
            if len(parts) != 3 or not parts[2].isdigit():
                raise PlyError(f"header line {lineno}: malformed element line '{line.strip()}'")
            elements.append(_Element(parts[1], int(parts[2])))
        elif key == "property":
            if not elements:
                raise PlyError(f"header line {lineno}: property before any element")
            try:
                if parts[1] == "list":
                    prop = _Property(parts[4], TYPES[parts[3]], TYPES[parts[2]])
                else:
                    prop = _Property(parts[2], TYPES[parts[1]])
            except (IndexError, KeyError):
                raise PlyError(f"header line {lineno}: malformed property line '{line.strip()}'") from None
            elements[-1].properties.append(prop)
        elif key == "comment" and len(parts) >= 3 and parts[1].lower() == "texturefile":
            texture = line.split(None, 2)[2].strip()
    if fmt is None:
        raise PlyError("the PLY header has no 'format' line")
    return fmt, elements, texture, m.end()


# ----------------------------------------------------------------------------- binary


def _scalar_dtype(props, order):
    return np.dtype([(p.name, order + p.dtype) for p in props])


def _list_offsets(buf, start, n, props, order):
    """Byte offset of each of the ``n`` rows of a list element starting at ``start``, and the
    offset after the last row. One numpy pass per run of rows whose lists have the same
    lengths: the run is read as fixed-size rows, and the first row whose lengths differ ends it.
    """
    offsets = np.empty(n + 1, dtype=np.int64)
    done, pos, block = 0, start, 1024
    total = len(buf)
    while done < n:
        # the lengths of the current row fix the row layout of the run
        counts, p = [], pos
        dts = []
        for prop in props:
            if prop.is_list:
                cdt = np.dtype(order + prop.count_dtype)
                if p + cdt.itemsize > total:
                    raise PlyError("the file ends inside a list element (truncated file)")
                c = int(np.frombuffer(buf, cdt, 1, p)[0])
                if c < 0:
                    raise PlyError(f"negative list length {c} (corrupt file)")
                counts.append(c)
                dts.append((prop.name + "_n", cdt))
                dts.append((prop.name, np.dtype(order + prop.dtype), (c,)) if c else (prop.name + "_e", "V0"))
                p += cdt.itemsize + c * np.dtype(prop.dtype).itemsize
            else:
                dts.append((prop.name, np.dtype(order + prop.dtype)))
                p += np.dtype(prop.dtype).itemsize
        row = np.dtype(dts)
        k = min(n - done, block, (total - pos) // max(row.itemsize, 1))
        if k <= 0:
            raise PlyError("the file ends inside a list element (truncated file)")
        rows = np.frombuffer(buf, row, k, pos)
        same = np.ones(k, dtype=bool)
        ci = 0
        for prop in props:
            if prop.is_list:
                same &= rows[prop.name + "_n"] == counts[ci]
                ci += 1
        run = k if same.all() else int(np.argmin(same))
        offsets[done:done + run] = pos + row.itemsize * np.arange(run)
        done += run
        pos += row.itemsize * run
        block = block * 2 if run == k else 1024
    offsets[n] = pos
    return offsets


def _read_binary_element(buf, pos, el, order, want):
    """Read element ``el`` at byte ``pos``; returns ({name: array or list data}, end pos).

    List properties come back as (flat values, lengths) pairs."""
    total = len(buf)
    if not any(p.is_list for p in el.properties):
        dt = _scalar_dtype(el.properties, order)
        end = pos + dt.itemsize * el.count
        if end > total:
            raise PlyError(f"the file ends inside element '{el.name}' ({el.count} rows declared; truncated file)")
        if not want:
            return {}, end
        arr = np.frombuffer(buf, dt, el.count, pos)
        return {p.name: arr[p.name] for p in el.properties}, end
    if el.count == 0:
        return {p.name: ((np.zeros(0), np.zeros(0, np.int64)) if p.is_list else np.zeros(0))
                for p in el.properties}, pos
    # fast path: every row has the lengths of the first
    offsets = None
    dts, p = [], pos
    for prop in el.properties:
        if prop.is_list:
            cdt = np.dtype(order + prop.count_dtype)
            if p + cdt.itemsize > total:
                raise PlyError(f"the file ends inside element '{el.name}' (truncated file)")
            c = int(np.frombuffer(buf, cdt, 1, p)[0])
            dts.append((prop.name + "_n", cdt))
            dts.append((prop.name, np.dtype(order + prop.dtype), (max(c, 0),)) if c > 0 else (prop.name + "_e", "V0"))
            p += cdt.itemsize + max(c, 0) * np.dtype(prop.dtype).itemsize
        else:
            dts.append((prop.name, np.dtype(order + prop.dtype)))
            p += np.dtype(prop.dtype).itemsize
    row = np.dtype(dts)
    if pos + row.itemsize * el.count <= total:
        rows = np.frombuffer(buf, row, el.count, pos)
        first = rows[:1]
        if all(np.all(rows[q.name + "_n"] == first[q.name + "_n"][0]) for q in el.properties if q.is_list):
            out = {}
            for q in el.properties:
                if q.is_list:
                    c = int(first[q.name + "_n"][0])
                    vals = rows[q.name].reshape(el.count, c) if c > 0 else np.zeros((el.count, 0))
                    out[q.name] = (vals.ravel(), np.full(el.count, c, dtype=np.int64))
                else:
                    out[q.name] = rows[q.name]
            return out, pos + row.itemsize * el.count
    offsets = _list_offsets(buf, pos, el.count, el.properties, order)
    end = int(offsets[-1])
    if not want:
        return {}, end
    out = {}
    b = np.frombuffer(buf, np.uint8, end - pos, pos)
    rel = offsets[:-1] - pos
    cur = rel.copy()
    for q in el.properties:
        if q.is_list:
            cdt = np.dtype(order + q.count_dtype)
            vdt = np.dtype(order + q.dtype)
            cnt = _gather(b, cur, cdt).astype(np.int64)
            start = cur + cdt.itemsize
            # flat byte indices of every list value
            tot = int(cnt.sum())
            rowstart = np.repeat(start, cnt)
            within = np.arange(tot) - np.repeat(np.cumsum(cnt) - cnt, cnt)
            vals = _gather(b, rowstart + within * vdt.itemsize, vdt)
            out[q.name] = (vals, cnt)
            cur = start + cnt * vdt.itemsize
        else:
            dt = np.dtype(order + q.dtype)
            out[q.name] = _gather(b, cur, dt)
            cur = cur + dt.itemsize
    return out, end


def _gather(b, offs, dt):
    """Values of type ``dt`` at byte offsets ``offs`` of the uint8 array ``b``."""
    idx = offs[:, None] + np.arange(dt.itemsize)
    return np.ascontiguousarray(b[idx]).view(dt).ravel()


# ----------------------------------------------------------------------------- ascii


def _read_file(path) -> bytearray:
    """The bytes of the PLY file ``path``: a regular file only, whose header is read and checked
    first (a file that is no PLY, or declares rows it cannot hold, is refused before its body
    is read), and whose reading fits in memory."""
    with open_regular(path, "mesh file", PlyError) as fh:
        head = fh.read(1 << 20)
    fmt, elements, _, start = _parse_header(head)
    _check_counts(fmt, elements, os.path.getsize(path) - start)
    require_memory(os.path.getsize(path), f"reading the mesh file {path}", "decimate or split the mesh file, "
                   "or use a machine with more memory")
    return read_regular(path, "mesh file", PlyError)


def _row_bytes(el, ascii_: bool) -> int:
    """The fewest bytes a row of ``el`` takes: a character and a separator per value (ASCII),
    or the scalars' and the list lengths' sizes (binary)."""
    if ascii_:
        return 2 * max(len(el.properties), 1)
    return sum(np.dtype(p.count_dtype if p.is_list else p.dtype).itemsize for p in el.properties)


def _check_counts(fmt: str, elements, body: int) -> None:
    """Refuse rows the file cannot hold before anything is allocated for them: a header may
    declare any count (a corrupt or hostile file)."""
    need = 0
    for el in elements:
        need += el.count * _row_bytes(el, fmt == "ascii")
        if need > body + 1:
            raise PlyError(f"element '{el.name}' declares {el.count:,} rows, more than the {body:,} bytes after "
                           "the header can hold (corrupt or truncated file)")


def _read_ascii(buf, start, elements, want):
    lines = buf[start:].split(b"\n")
    line_no = 0
    data = {}
    for el in elements:
        chunk = lines[line_no:line_no + el.count]
        if len(chunk) < el.count or (el.count and not chunk[-1].strip()):
            raise PlyError(f"the file ends inside element '{el.name}' ({el.count} rows declared, "
                           f"{sum(1 for c in chunk if c.strip())} found; truncated file)")
        line_no += el.count
        if el.name not in want or el.count == 0:
            if el.count == 0 and el.name in want:
                data[el.name] = {p.name: ((np.zeros(0), np.zeros(0, np.int64)) if p.is_list else np.zeros(0))
                                 for p in el.properties}
            continue
        try:
            tok = np.array(b" ".join(chunk).split(), dtype=np.float64)
        except ValueError:
            raise PlyError(f"element '{el.name}' has a value that is not a number (corrupt file)") from None
        has_list = any(p.is_list for p in el.properties)
        if not has_list:
            k = len(el.properties)
            if len(tok) != k * el.count:
                raise PlyError(f"element '{el.name}' should have {k} values per row, "
                               f"found {len(tok)} values in {el.count} rows (corrupt file)")
            tok = tok.reshape(el.count, k)
            data[el.name] = {p.name: tok[:, i] for i, p in enumerate(el.properties)}
            continue
        ntok = np.array([len(c.split()) for c in chunk], dtype=np.int64)
        rowstart = np.cumsum(ntok) - ntok
        cur = rowstart.copy()
        out = {}
        for p in el.properties:
            if p.is_list:
                if np.any(cur >= rowstart + ntok):
                    raise PlyError(f"element '{el.name}': a row ends before its list (corrupt file)")
                cnt = tok[cur].astype(np.int64)
                if np.any(cnt < 0):
                    raise PlyError(f"element '{el.name}': negative list length (corrupt file)")
                tot = int(cnt.sum())
                within = np.arange(tot) - np.repeat(np.cumsum(cnt) - cnt, cnt)
                idx = np.repeat(cur + 1, cnt) + within
                if np.any(cur + 1 + cnt > rowstart + ntok):
                    raise PlyError(f"element '{el.name}': a list is longer than its row (corrupt file)")
                out[p.name] = (tok[idx], cnt)
                cur = cur + 1 + cnt
            else:
                if np.any(cur >= rowstart + ntok):
                    raise PlyError(f"element '{el.name}': a row has too few values (corrupt file)")
                out[p.name] = tok[cur]
                cur = cur + 1
        data[el.name] = out
    return data


# ----------------------------------------------------------------------------- faces


def polygons_to_triangles(flat: np.ndarray, counts: np.ndarray) -> tuple[np.ndarray, np.ndarray, int, int]:
    """Fan-triangulate polygons given as flat indices and per-polygon lengths.

    Returns (F (t, 3) int64, polygon of every triangle (t,), n_polygons, n_skipped)."""
    flat = np.asarray(flat).astype(np.int64, copy=False)
    counts = np.asarray(counts, dtype=np.int64)
    start = np.cumsum(counts) - counts
    ntri = np.maximum(counts - 2, 0)
    poly = np.repeat(np.arange(len(counts)), ntri)
    k = np.arange(int(ntri.sum())) - np.repeat(np.cumsum(ntri) - ntri, ntri)
    s = start[poly]
    F = np.stack([flat[s], flat[s + k + 1], flat[s + k + 2]], axis=1) if len(poly) else np.zeros((0, 3), np.int64)
    return F, poly, int((counts > 3).sum()), int((counts < 3).sum())


def strips_to_triangles(flat: np.ndarray, counts: np.ndarray | None = None):
    """Unroll triangle strips (``-1`` restarts a strip) into triangles.

    Parameters
    ----------
    flat : (k,) int, the strip indices of all rows one after another
    counts : (r,) int, length of every row (each row also starts a new strip)

    Returns
    -------
    F : (t, 3) int64, every other triangle turned so that all keep the strip's orientation;
        degenerate triangles (a repeated vertex, which strips use to join) are left out
    strip : (t,) int64, row of every triangle
    """
    flat = np.asarray(flat).astype(np.int64, copy=False)
    counts = np.array([len(flat)], np.int64) if counts is None else np.asarray(counts, np.int64)
    row = np.repeat(np.arange(len(counts)), counts)
    n = len(flat)
    if n < 3:
        return np.zeros((0, 3), np.int64), np.zeros(0, np.int64)
    # the position of every index within its strip: distance to the last restart (or row start)
    brk = flat < 0
    newrow = np.zeros(n, dtype=bool)
    newrow[np.cumsum(counts)[:-1][np.cumsum(counts)[:-1] < n]] = True
    newrow[0] = True
    after = np.zeros(n, dtype=bool)
    after[1:] = brk[:-1]
    begin = np.where(after | newrow, np.arange(n), -1)
    begin = np.maximum.accumulate(begin)
    pos = np.arange(n) - begin
    i = np.arange(n - 2)
    a, b, c = flat[i], flat[i + 1], flat[i + 2]
    # a triangle lies in one strip: three indices, no restart, one row, counted from the strip start
    ok = (a >= 0) & (b >= 0) & (c >= 0) & (begin[i] == begin[i + 2]) & (row[i] == row[i + 2])
    odd = (pos[i] % 2) == 1
    F = np.stack([np.where(odd, b, a), np.where(odd, a, b), c], axis=1)[ok]
    keep = (F[:, 0] != F[:, 1]) & (F[:, 1] != F[:, 2]) & (F[:, 0] != F[:, 2])
    return F[keep], row[i][ok][keep]


def _uv_of_vertices(vx):
    for u, v in (("u", "v"), ("s", "t"), ("texture_u", "texture_v"), ("texture_s", "texture_t")):
        if u in vx and v in vx:
            return np.stack([vx[u], vx[v]], axis=1).astype(np.float64)
    return None


def read_ply(path_or_bytes: StrPath | bytes) -> PlyData:
    """Read a PLY file (or its bytes) into triangles.

    Raises
    ------
    PlyError
        Not a PLY file, a malformed header, a truncated or corrupt body, no vertices or faces
        with the usual names (``vertex`` with ``x y z``; ``face`` with ``vertex_indices`` or
        ``vertex_index``; ``tristrips``), indices out of range.
    """
    buf: bytes | bytearray
    if isinstance(path_or_bytes, (bytes, bytearray, memoryview)):
        buf = bytes(path_or_bytes)
    else:
        buf = _read_file(path_or_bytes)
    fmt, elements, texture, start = _parse_header(buf)
    _check_counts(fmt, elements, len(buf) - start)
    if not isinstance(path_or_bytes, (bytes, bytearray, memoryview)):
        lines = buf.count(b"\n", start) if fmt == "ascii" else 0
        require_memory(mesh_file_bytes(len(buf), lines), f"reading the mesh file {path_or_bytes} "
                       f"({len(buf) / 2**20:,.0f} MiB)", "decimate or split the mesh file, or use a machine with "
                       "more memory")
    want = {"vertex", "face", "tristrips"}
    if fmt == "ascii":
        data = _read_ascii(buf, start, elements, want)
    else:
        order = FORMATS[fmt]
        data, pos = {}, start
        for el in elements:
            d, pos = _read_binary_element(buf, pos, el, order, el.name in want)
            if el.name in want:
                data[el.name] = d
    vx = data.get("vertex")
    if vx is None or not all(k in vx for k in ("x", "y", "z")):
        raise PlyError("the PLY file has no 'vertex' element with x, y, z properties")
    V = np.stack([vx["x"], vx["y"], vx["z"]], axis=1).astype(np.float64)
    Fs, src = [], []
    n_faces = n_polygons = n_skipped = 0
    face_uv = None
    fe = data.get("face")
    if fe is not None:
        key = "vertex_indices" if "vertex_indices" in fe else "vertex_index" if "vertex_index" in fe else None
        if key is None or not isinstance(fe[key], tuple):
            raise PlyError("the 'face' element has no 'vertex_indices' list")
        flat, cnt = fe[key]
        F, poly, n_polygons, n_skipped = polygons_to_triangles(flat, cnt)
        Fs.append(F)
        src.append(poly)
        n_faces = len(cnt)
        tc = fe.get("texcoord")
        if isinstance(tc, tuple) and np.array_equal(tc[1], 2 * cnt):
            cuv = np.asarray(tc[0], np.float64).reshape(-1, 2)
            # per-corner uv of the same fan as the indices
            face_uv = cuv[polygons_to_triangles(np.arange(len(flat)), cnt)[0]]
    ts = data.get("tristrips")
    if ts is not None:
        key = "vertex_indices" if "vertex_indices" in ts else "vertex_index" if "vertex_index" in ts else None
        if key is None or not isinstance(ts[key], tuple):
            raise PlyError("the 'tristrips' element has no 'vertex_indices' list")
        flat, cnt = ts[key]
        F, strip = strips_to_triangles(flat, cnt)
        Fs.append(F)
        src.append(strip + n_faces)
        n_faces += len(cnt)
        if face_uv is not None:
            face_uv = None  # strips carry no corner uvs: keep none rather than some
    if not Fs:
        raise PlyError("the PLY file has no 'face' or 'tristrips' element")
    F = np.concatenate(Fs).astype(np.int64)
    if len(F) and (F.min() < 0 or F.max() >= len(V)):
        bad = int(F.max()) if F.max() >= len(V) else int(F.min())
        raise PlyError(f"a face uses vertex {bad}, but the file has {len(V)} vertices (corrupt file)")
    uv = face_uv
    if uv is None:
        vuv = _uv_of_vertices(vx)
        if vuv is not None and len(F):
            uv = vuv[F]
    return PlyData(V, F, np.concatenate(src).astype(np.int64), n_faces, n_polygons, n_skipped, uv, texture,
                   _colors_of_vertices(vx))


def _colors_of_vertices(vx):
    """(n, 3) float64 colours in [0, 1] of ``red green blue`` (integers over their type's maximum)."""
    if not all(k in vx for k in ("red", "green", "blue")):
        return None
    c = np.stack([vx["red"], vx["green"], vx["blue"]], axis=1)
    if np.issubdtype(c.dtype, np.integer):
        return c.astype(np.float64) / float(np.iinfo(c.dtype).max)
    return c.astype(np.float64)


def write_ply(path: StrPath, V: np.ndarray, faces: PolygonFaces, vertex_colors: np.ndarray | None = None,
              corner_uv: np.ndarray | None = None, texture_file: str | None = None) -> None:
    """Write a polygon mesh as binary little-endian PLY atomically.

    Parameters
    ----------
    V : (n, 3) float64, written as ``double x y z``
    faces : (m, k) int64 (``list uchar int vertex_indices``)
    vertex_colors : (n, 3) float64 in [0, 1], optional (``uchar red green blue``)
    corner_uv : (m, k, 2) float64, optional (``list uchar float texcoord``, MeshLab's layout)
    texture_file : str, optional (``comment TextureFile``)
    """
    V = np.asarray(V, dtype=np.float64).reshape(-1, 3)
    Fk = np.asarray(faces, dtype=np.int64)
    if Fk.ndim != 2 or Fk.shape[1] < 3 or Fk.shape[1] > 255:
        raise ValueError(f"faces must be an (m, k) array with 3 <= k <= 255, got shape {Fk.shape}")
    m, k = Fk.shape
    vdt = [("x", "<f8"), ("y", "<f8"), ("z", "<f8")]
    if vertex_colors is not None:
        vdt += [("red", "u1"), ("green", "u1"), ("blue", "u1")]
    va = np.empty(len(V), dtype=vdt)
    va["x"], va["y"], va["z"] = V.T
    if vertex_colors is not None:
        c8 = np.clip(np.round(np.asarray(vertex_colors, dtype=np.float64)[:, :3] * 255), 0, 255).astype(np.uint8)
        va["red"], va["green"], va["blue"] = c8.T
    fdt = [("n", "u1"), ("v", "<i4", (k,))]
    if corner_uv is not None:
        fdt += [("nt", "u1"), ("t", "<f4", (2 * k,))]
    fa = np.empty(m, dtype=fdt)
    fa["n"], fa["v"] = k, Fk
    if corner_uv is not None:
        fa["nt"], fa["t"] = 2 * k, np.asarray(corner_uv, dtype=np.float64).reshape(m, 2 * k)
    head = ["ply", "format binary_little_endian 1.0", "comment CrossLift"]
    if texture_file:
        head.append(f"comment TextureFile {texture_file}")
    head += [f"element vertex {len(V)}", "property double x", "property double y", "property double z"]
    if vertex_colors is not None:
        head += ["property uchar red", "property uchar green", "property uchar blue"]
    head += [f"element face {m}", "property list uchar int vertex_indices"]
    if corner_uv is not None:
        head.append("property list uchar float texcoord")
    head.append("end_header")
    with atomic_write(path, "wb") as fh:
        fh.write(("\n".join(head) + "\n").encode("ascii"))
        fh.write(va.tobytes())
        fh.write(fa.tobytes())
