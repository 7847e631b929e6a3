"""Per-vertex data beside a mesh: a scalar file (``--density FILE``) and the vertex colours of the
mesh file itself (``--density vertex-colors``), both in the order of the file's vertices.

Read only when asked for, so that loading a mesh costs nothing extra: OBJ colours from ``v x y
z r g b`` lines (the common extension; every ``v`` line must have them), PLY, OFF, glTF/GLB
colours through trimesh (``red green blue`` vertex properties, COFF, ``COLOR_0``).
"""

from __future__ import annotations

import os

import numpy as np

from crosslift.errors import InputError
from crosslift.io.paths import StrPath, read_regular, require_regular_file
from crosslift.limits import mesh_file_bytes, require_memory

__all__ = ["read_vertex_scalars", "read_vertex_colors"]


def read_vertex_scalars(path: StrPath) -> np.ndarray:
    """One number per vertex from ``path``: a ``.npy`` array (any shape with one value per
    vertex), else text with one number per line (or separated by spaces or commas; ``#``
    comments).

    Returns
    -------
    (k,) float64

    Raises
    ------
    InputError
        Missing or unreadable file, not numbers.
    """
    path = os.fspath(path)
    require_regular_file(path, "density file")
    if not os.path.isfile(path):
        raise InputError(f"density file not found: {path}; give a .npy or text file with one value per vertex")
    try:
        if path.lower().endswith(".npy"):
            values = np.load(path, allow_pickle=False)
        else:
            require_memory(mesh_file_bytes(os.path.getsize(path)), f"reading the density file {path}",
                           "give one number per vertex, or use a machine with more memory")
            text = read_regular(path, "density file", InputError, text=True).decode("utf-8-sig")
            rows = [line.split("#", 1)[0].replace(",", " ") for line in text.splitlines()]
            values = np.array(" ".join(rows).split(), dtype=np.float64)
    except (ValueError, OSError, UnicodeDecodeError) as exc:
        raise InputError(f"cannot read the density file {path} ({exc}); give a .npy array or text with one "
                         "number per vertex") from exc
    values = np.asarray(values)
    if not np.issubdtype(values.dtype, np.number):
        raise InputError(f"the density file {path} holds {values.dtype} values; give numbers")
    return values.astype(np.float64).ravel()


def _obj_colors(path: str):
    rows = []
    with open(path, encoding="utf-8-sig", errors="replace") as fh:
        for line in fh:
            parts = line.split()
            if parts and parts[0] == "v":
                if len(parts) < 7:
                    return None
                rows.append(parts[4:7])
    try:
        return np.array(rows, dtype=np.float64) if rows else None
    except ValueError:
        return None


def read_vertex_colors(path: StrPath) -> np.ndarray:
    """The vertex colours of a mesh file, (k, 3) float64 in 0..1, in the file's vertex order.

    Raises
    ------
    InputError
        The file has no vertex colours (or cannot be read).
    """
    import trimesh  # on demand: STL and glTF only (its import would slow every start)

    path = os.fspath(path)
    colors = None
    if path.lower().endswith(".obj"):
        colors = _obj_colors(path)
    else:
        try:
            loaded = trimesh.load(path, process=False, force="mesh")
        except Exception as exc:  # trimesh raises many types for corrupt files
            raise InputError(f"cannot read the vertex colours of {path} ({type(exc).__name__})") from exc
        visual = getattr(loaded, "visual", None)
        if visual is not None and getattr(visual, "kind", None) == "vertex":
            colors = np.asarray(visual.vertex_colors)[:, :3].astype(np.float64) / 255.0
    if colors is None:
        raise InputError(f"{path} has no vertex colours; paint them (OBJ 'v x y z r g b', PLY red/green/blue) "
                         "or give --density FILE with one value per vertex")
    if colors.max(initial=0.0) > 1.0:
        colors = colors / 255.0
    return colors
