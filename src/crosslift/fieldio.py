"""Field files: ``field.npz`` and the exchange formats of QuadWild (``.rosy``, ``.sharp``) and
Directional (``.rawfield``). See ``../shared/FORMATS.md``.

``field.npz`` holds

* ``V`` (n, 3) float64, ``F`` (m, 3) int64: the mesh the field lives on;
* ``face_dirs`` (m, 3) float64: one unit tangent direction of each face's cross (the others are
  its 90-degree rotations about the face normal);
* ``singular_vertices`` (k,) int64 and ``singular_indices`` (k,) float64 (in turns, e.g. 0.25);
* ``power`` (m,) complex128: the power field ``u**n`` in the bases of
  :func:`crosslift.geometry.tangent_basis` (exact round trip), and ``n`` the symmetry;
* ``face_map`` (m,) int64: the input face of every face.

All writers go through :func:`atomic_write`, so a failure leaves no half-written file.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from dataclasses import dataclass

import numpy as np

from .errors import InputError

__all__ = ["FieldData", "save_field", "load_field", "write_rosy", "read_rosy", "write_rawfield",
           "write_sharp", "atomic_write"]


@contextlib.contextmanager
def atomic_write(path, mode: str = "w"):
    """Open a temporary file beside ``path``; rename it over ``path`` only on success."""
    path = os.fspath(path)
    d = os.path.dirname(os.path.abspath(path))
    os.makedirs(d, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=d, prefix="." + os.path.basename(path) + ".", suffix=".tmp")
    try:
        with os.fdopen(fd, mode) as fh:
            yield fh
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise


@dataclass
class FieldData:
    V: np.ndarray
    F: np.ndarray
    face_dirs: np.ndarray
    power: np.ndarray
    singular_vertices: np.ndarray
    singular_indices: np.ndarray
    n: int = 4
    face_map: np.ndarray | None = None


def save_field(path, data: FieldData) -> None:
    """Write ``field.npz`` atomically."""
    arrays = dict(
        V=np.asarray(data.V, np.float64), F=np.asarray(data.F, np.int64),
        face_dirs=np.asarray(data.face_dirs, np.float64), power=np.asarray(data.power, np.complex128),
        singular_vertices=np.asarray(data.singular_vertices, np.int64),
        singular_indices=np.asarray(data.singular_indices, np.float64), n=np.int64(data.n),
        face_map=np.arange(len(data.F)) if data.face_map is None else np.asarray(data.face_map, np.int64),
    )
    with atomic_write(path, "wb") as fh:
        np.savez_compressed(fh, **arrays)


def load_field(path) -> FieldData:
    """Read ``field.npz``; clear errors for missing files or keys."""
    path = os.fspath(path)
    if not os.path.exists(path):
        raise InputError(f"field file not found: {path}; create it with 'crosslift field'")
    try:
        z = np.load(path, allow_pickle=False)
        V, F, dirs = z["V"], z["F"], z["face_dirs"]
    except (OSError, ValueError, KeyError) as exc:
        raise InputError(f"cannot read field file {path} ({exc}); re-create it with 'crosslift field'") from exc
    n = int(z["n"]) if "n" in z else 4
    if "power" in z:
        power = z["power"]
    else:
        from .fields import directions_to_power

        power = directions_to_power(V, F, dirs, n)
    if len(dirs) != len(F) or len(power) != len(F):
        raise InputError(f"field file {path} is inconsistent: {len(F)} faces but {len(dirs)} directions")
    return FieldData(
        V, F, dirs, power,
        z["singular_vertices"] if "singular_vertices" in z else np.zeros(0, np.int64),
        z["singular_indices"] if "singular_indices" in z else np.zeros(0),
        n, z["face_map"] if "face_map" in z else None,
    )


def write_rosy(path, face_dirs: np.ndarray, n: int = 4) -> None:
    """QuadWild ``.rosy``: face count, symmetry, then one world direction per face."""
    with atomic_write(path) as fh:
        fh.write(f"{len(face_dirs)}\n{n}\n")
        np.savetxt(fh, face_dirs, fmt="%.9g")


def read_rosy(path) -> np.ndarray:
    with open(path) as fh:
        m = int(fh.readline())
        fh.readline()
        dirs = np.loadtxt(fh, ndmin=2)
    if dirs.shape != (m, 3):
        raise InputError(f"{path}: expected {m} directions, found {dirs.shape[0]}")
    return dirs


def write_rawfield(path, face_dirs: np.ndarray, normals: np.ndarray, n: int = 4) -> None:
    """Directional raw field: ``N numFaces`` then the N vectors of each face, CCW."""
    vecs = [face_dirs]
    for _ in range(n - 1):
        vecs.append(np.cross(normals, vecs[-1]))
    rows = np.concatenate(vecs, axis=1)
    with atomic_write(path) as fh:
        fh.write(f"{n} {len(face_dirs)}\n")
        np.savetxt(fh, rows, fmt="%.9g")


def write_sharp(path, sharp: list[tuple[int, int, int]]) -> None:
    """QuadWild ``.sharp``: count, then ``type,face,edge`` lines (0 concave, 1 convex)."""
    with atomic_write(path) as fh:
        fh.write(f"{len(sharp)}\n")
        for t, f, e in sharp:
            fh.write(f"{t},{f},{e}\n")
