"""The one OFF reader of the package (meshes to remesh and quad meshes), vectorized, and the
OFF writer of quad meshes (:func:`write_off`).

An ASCII OFF file is a header (``OFF``, or ``COFF``/``NOFF``/``CNOFF``/``STOFF``... whose extra
vertex values are ignored), the counts ``nv nf ne`` (on the header line or the next), ``nv``
vertex lines and ``nf`` face lines ``k i_1 ... i_k [colour]``; ``#`` starts a comment. The bytes
are tokenized with numpy (:mod:`crosslift.io.text`) and the numbers parsed in one C pass per
block, so a million faces read in about a second; a bad file names what is wrong.
"""

from __future__ import annotations

import re

import numpy as np

from crosslift.core.topology import PolygonFaces, polygon_corners
from crosslift.errors import MeshError
from crosslift.io.atomic import atomic_write
from crosslift.io.paths import StrPath
from crosslift.io.text import blank_comments, leading_values, parse_numbers, read_text_mesh_bytes, tokens_per_line

__all__ = ["OffArrays", "read_off", "parse_off", "write_off"]


class OffArrays:
    """Result of :func:`read_off`.

    Attributes
    ----------
    V : (n, 3) float64
    corners : (k,) int64, the corners of all faces one after another (0-based)
    sizes : (m,) int64, corners of every face (faces with fewer than 3 are kept; the caller
        skips or refuses them)
    """

    def __init__(self, V: np.ndarray, corners: np.ndarray, sizes: np.ndarray) -> None:
        self.V, self.corners, self.sizes = V, corners, sizes


def read_off(path: StrPath) -> OffArrays:
    """Read an ASCII OFF file.

    Raises
    ------
    MeshError
        Unreadable file, binary or 4D OFF, missing header or counts, truncated blocks,
        malformed numbers, face indices out of range.
    """
    data = read_text_mesh_bytes(path)
    try:
        return parse_off(data)
    except MeshError as exc:
        raise MeshError(f"cannot read OFF {path}: {exc}; fix or re-export the file") from exc


def _lines(data: bytes | bytearray):
    """(buffer with comments blanked, starts of the non-empty lines, their token counts)."""
    buf = blank_comments(np.frombuffer(data, np.uint8))
    ls = np.r_[0, np.flatnonzero(buf == 10) + 1]
    ls = ls[ls < len(buf)] if len(buf) else ls[:0]
    cnt = tokens_per_line(buf, ls)
    keep = cnt > 0
    return buf, ls[keep], cnt[keep]


def _header(buf, ls):
    """(vertex count, face count, index of the first vertex line among the non-empty lines)."""
    if len(ls) == 0:
        raise MeshError("the file is empty")
    head = bytes(buf[ls[0]:ls[1] if len(ls) > 1 else len(buf)]).split()
    tag = head[0].decode("ascii", "replace")
    glued = re.fullmatch(r"([A-Za-z4]*OFF)(\d+)", tag, re.I)
    if glued:  # "OFF8 6 12": the vertex count written against the keyword (trimesh reads it too)
        tag = glued.group(1)
        head = [head[0][: len(tag)], glued.group(2).encode(), *head[1:]]
    if not tag.upper().endswith("OFF") or set(tag[:-3].upper()) - set("STCN4"):
        raise MeshError(f"missing OFF header (the first word is '{tag[:20]}')")
    # [ST][C][N][4][n]OFF (Geomview): 4 is a 4D file, a final lowercase n gives the dimension
    if "4" in tag[:-3] or tag[:-3].endswith("n"):
        raise MeshError(f"'{tag}' (not 3D) is not supported; export a 3D OFF")
    if b"BINARY" in [h.upper() for h in head[1:2]]:
        raise MeshError("binary OFF is not supported; export ASCII OFF, OBJ or PLY")
    counts, first = head[1:], 1
    if not counts:
        if len(ls) < 2:
            raise MeshError("the counts line (vertices faces edges) is missing")
        counts, first = bytes(buf[ls[1]:ls[2] if len(ls) > 2 else len(buf)]).split(), 2
    try:
        nv, nf = int(counts[0]), int(counts[1])
    except (ValueError, IndexError) as exc:
        raise MeshError("the counts line must give the numbers of vertices and faces") from exc
    if nv < 0 or nf < 0:
        raise MeshError(f"negative counts ({nv} vertices, {nf} faces)")
    return nv, nf, first


def _block(buf, ls, lines):
    """The bytes of the (consecutive non-empty) lines ``lines``."""
    end = ls[lines.stop] if lines.stop < len(ls) else len(buf)
    return buf[ls[lines.start]:end] if lines.stop > lines.start else buf[:0]


def _faces_across_lines(buf, ls, first_face_line: int, nv: int, nf: int):
    """``(corners, sizes)`` of face records read as one stream of numbers (a record's corners
    written over several lines, as libigl's inspired_mesh_quads_*.off), or None unless the
    numbers after the vertices are exactly ``nf`` records ``k i_1 .. i_k`` of whole numbers."""
    if first_face_line >= len(ls):
        return None
    tail = bytes(buf[ls[first_face_line]:]).split()
    try:
        vals = np.array([int(t) for t in tail], dtype=np.int64)
    except ValueError:
        return None
    sizes, pos = [], 0
    for _ in range(nf):
        if pos >= len(vals) or vals[pos] < 3 or pos + 1 + vals[pos] > len(vals):
            return None
        sizes.append(int(vals[pos]))
        pos += 1 + int(vals[pos])
    if pos != len(vals):
        return None
    sizes_a = np.array(sizes, dtype=np.int64)
    starts = np.cumsum(sizes_a + 1) - sizes_a
    corners = vals[np.repeat(starts - (np.cumsum(sizes_a) - sizes_a), sizes_a) + np.arange(int(sizes_a.sum()))]
    if len(corners) and (corners.min() < 0 or corners.max() >= nv):
        return None
    return corners, sizes_a


def parse_off(data: bytes | bytearray) -> OffArrays:
    """Parse the bytes of an ASCII OFF file (see the module)."""
    buf, ls, cnt = _lines(data)
    nv, nf, first = _header(buf, ls)
    if len(ls) < first + nv + nf:
        raise MeshError(f"truncated file: {nv} vertices and {nf} faces announced, "
                        f"{max(len(ls) - first, 0)} lines given")
    vlines, flines = slice(first, first + nv), slice(first + nv, first + nv + nf)
    vc, fc = cnt[vlines], cnt[flines]
    if np.any(vc < 3):
        raise MeshError(f"vertex {int(np.argmax(vc < 3))} has fewer than 3 coordinates")
    vals = parse_numbers(_block(buf, ls, vlines), int(vc.sum()))
    if vals is None:
        raise MeshError("a vertex coordinate is not a number")
    V = np.ascontiguousarray(leading_values(vals, vc, 3), dtype=np.float64)
    # face lines may end in a colour (floats): parse as floats, then check the indices are whole
    fv = parse_numbers(_block(buf, ls, flines), int(fc.sum()))
    if fv is None:
        raise MeshError("a face record holds something that is not a number")
    start = np.cumsum(fc) - fc
    k = fv[start] if nf else np.zeros(0)
    if np.any(k != np.round(k)) or np.any(k < 0) or np.any(k + 1 > fc):
        spread = _faces_across_lines(buf, ls, first + nv, nv, nf)
        if spread is not None:
            return OffArrays(V, *spread)
        bad = int(np.argmax((k != np.round(k)) | (k < 0) | (k + 1 > fc)))
        raise MeshError(f"face {bad} announces {fv[start[bad]]:g} corners but its line holds {fc[bad] - 1} numbers")
    sizes = k.astype(np.int64)
    pos = np.repeat(start + 1 - (np.cumsum(sizes) - sizes), sizes) + np.arange(int(sizes.sum()))
    idx = fv[pos]
    if np.any(idx != np.round(idx)):
        raise MeshError("a face index is not a whole number")
    corners = idx.astype(np.int64)
    if len(corners) and (corners.min() < 0 or corners.max() >= nv):
        raise MeshError(f"a face index is out of range (the file has {nv} vertices)")
    return OffArrays(V, corners, sizes)


def write_off(path: StrPath, V: np.ndarray, faces: PolygonFaces) -> None:
    """Write a polygon OFF (``OFF``, counts, vertices, ``k i_1 .. i_k`` per face) atomically.

    Parameters
    ----------
    V : (n, 3) float64
    faces : (m, k) int64 or a list of (k_i,) int arrays
    """
    V = np.asarray(V, dtype=np.float64)
    c = polygon_corners(faces, len(V))
    with atomic_write(path) as fh:
        fh.write(f"OFF\n{len(V)} {c.n_faces} 0\n")
        np.savetxt(fh, V, fmt="%.9g %.9g %.9g")
        one = c.vertex.astype(str)
        fh.writelines(f"{n} " + " ".join(one[s:s + n]) + "\n" for s, n in zip(c.start.tolist(), c.sizes.tolist()))
