"""Field files: ``field.npz`` and the exchange formats of QuadWild (``.rosy``, ``.sharp``) and
Directional (``.rawfield``). See ``../shared/FORMATS.md``.

``field.npz`` holds

* ``V`` (n, 3) float64, ``F`` (m, 3) int64: the mesh the field lives on;
* ``face_dirs`` (m, 3) float64: one unit tangent direction of each face's cross (the others are
  its 90-degree rotations about the face normal);
* ``singular_vertices`` (k,) int64 and ``singular_indices`` (k,) float64 (in turns, e.g. 0.25);
* ``power`` (m,) complex128: the power field ``u**n`` in the bases of
  :func:`crosslift.core.geometry.tangent_basis` (exact round trip), and ``n`` the symmetry;
* ``face_map`` (m,) int64: the input face of every face;
* ``feature_edges`` (k, 2) int64: the vertex pairs of the edges the field was hard-constrained to
  (the sharp edges chosen and the artist's feature edges), which ``crosslift quad`` makes quad
  edges (absent in files of earlier versions: no feature edges);
* ``transition_faces`` (f,) int64, where there are any: the faces of the strips of singularity
  pairs by held rims (:mod:`crosslift.field.transitions`), which the map's dipole removal keeps.

All writers go through :func:`atomic_write`, so a failure leaves no half-written file.
"""

from __future__ import annotations

import os
import zipfile
from dataclasses import dataclass
from typing import Any

import numpy as np

from crosslift.core.geometry import directions_to_power
from crosslift.errors import InputError
from crosslift.io.atomic import atomic_write
from crosslift.io.npz import save_npz
from crosslift.io.paths import StrPath, require_regular_file
from crosslift.io.text import write_rows


@dataclass
class FieldData:
    """Contents of ``field.npz`` (see the module docstring for shapes and meaning)."""

    V: np.ndarray
    F: np.ndarray
    face_dirs: np.ndarray
    power: np.ndarray
    singular_vertices: np.ndarray
    singular_indices: np.ndarray
    n: int = 4
    face_map: np.ndarray | None = None
    feature_edges: np.ndarray | None = None
    transition_faces: np.ndarray | None = None


def save_field(path: StrPath, data: FieldData) -> None:
    """Write ``field.npz`` atomically."""
    arrays: dict[str, Any] = dict(
        V=np.asarray(data.V, np.float64), F=np.asarray(data.F, np.int64),
        face_dirs=np.asarray(data.face_dirs, np.float64), power=np.asarray(data.power, np.complex128),
        singular_vertices=np.asarray(data.singular_vertices, np.int64),
        singular_indices=np.asarray(data.singular_indices, np.float64), n=np.int64(data.n),
        face_map=np.arange(len(data.F)) if data.face_map is None else np.asarray(data.face_map, np.int64),
    )
    if data.feature_edges is not None:
        arrays["feature_edges"] = np.asarray(data.feature_edges, np.int64).reshape(-1, 2)
    if data.transition_faces is not None and len(data.transition_faces):
        arrays["transition_faces"] = np.asarray(data.transition_faces, np.int64).reshape(-1)
    with atomic_write(path, "wb") as fh:
        save_npz(fh, **arrays)


def load_field(path: StrPath) -> FieldData:
    """Read ``field.npz``.

    Raises
    ------
    InputError
        Missing or unreadable file, missing keys, or arrays of inconsistent shapes.
    """

    path = os.fspath(path)
    if not os.path.exists(path):
        raise InputError(f"field file not found: {path}; create it with 'crosslift field'")
    require_regular_file(path, "field file")
    try:
        with np.load(path, allow_pickle=False) as z:
            arrays = {k: z[k] for k in z.files}
    except (OSError, ValueError, EOFError, zipfile.BadZipFile) as exc:
        raise InputError(f"cannot read field file {path} ({exc}); re-create it with 'crosslift field'") from exc
    missing = [k for k in ("V", "F", "face_dirs") if k not in arrays]
    if missing:
        raise InputError(f"field file {path} lacks {', '.join(missing)}; re-create it with 'crosslift field'")
    V, F, dirs = arrays["V"], arrays["F"], arrays["face_dirs"]
    if V.ndim != 2 or V.shape[1] != 3 or F.ndim != 2 or F.shape[1] != 3 or dirs.shape != F.shape:
        raise InputError(
            f"field file {path} is inconsistent: V {V.shape}, F {F.shape}, face_dirs {dirs.shape} "
            "(expected (n, 3), (m, 3), (m, 3)); re-create it with 'crosslift field'"
        )
    n = int(arrays["n"]) if "n" in arrays else 4
    if "power" in arrays:
        power = arrays["power"]
    else:

        power = directions_to_power(V, F, dirs, n)
    if power.shape != (len(F),):
        raise InputError(f"field file {path} is inconsistent: {len(F)} faces but {power.shape} power values")
    features = arrays.get("feature_edges")
    if features is not None and (features.ndim != 2 or features.shape[1] != 2 or np.any(features < 0)
                                 or np.any(features >= len(V))):
        raise InputError(f"field file {path} is inconsistent: feature_edges {features.shape} must be (k, 2) "
                         f"vertex indices below {len(V)}; re-create it with 'crosslift field'")
    strips = arrays.get("transition_faces")
    if strips is not None and (strips.ndim != 1 or np.any(strips < 0) or np.any(strips >= len(F))):
        raise InputError(f"field file {path} is inconsistent: transition_faces {strips.shape} must be face "
                         f"indices below {len(F)}; re-create it with 'crosslift field'")
    return FieldData(
        V, F, dirs, power,
        arrays.get("singular_vertices", np.zeros(0, np.int64)),
        arrays.get("singular_indices", np.zeros(0)),
        n, arrays.get("face_map"), features, strips,
    )


def write_rosy(path: StrPath, face_dirs: np.ndarray, n: int = 4) -> None:
    """QuadWild ``.rosy``: face count, symmetry, then one world direction per face."""
    with atomic_write(path) as fh:
        fh.write(f"{len(face_dirs)}\n{n}\n")
        write_rows(fh, face_dirs)


def read_rosy(path: StrPath) -> np.ndarray:
    """Read a QuadWild ``.rosy`` file: (m, 3) float64 directions.

    Raises
    ------
    InputError
        Malformed header or a number of rows that does not match it.
    """
    require_regular_file(path, ".rosy file")
    try:
        with open(path) as fh:
            m = int(fh.readline())
            sym = int(fh.readline())
            dirs = np.loadtxt(fh, ndmin=2) if m else np.zeros((0, 3))
    except (OSError, ValueError) as exc:
        raise InputError(f"cannot read .rosy file {path} ({exc})") from exc
    if dirs.shape != (m, 3):
        raise InputError(f"{path}: expected {m} directions of 3 numbers, found an array of shape {dirs.shape}")
    if sym != 4:
        raise InputError(f"{path}: symmetry {sym} in a .rosy file; QuadWild reads 4 only")
    return dirs


def read_rawfield(path: StrPath) -> tuple[int, np.ndarray]:
    """Read a Directional raw field: (N, (m, 3N) float64 rows)."""
    require_regular_file(path, "raw field")
    try:
        with open(path) as fh:
            N, m = (int(t) for t in fh.readline().split())
            rows = np.loadtxt(fh, ndmin=2) if m else np.zeros((0, 3 * N))
    except (OSError, ValueError) as exc:
        raise InputError(f"cannot read raw field {path} ({exc})") from exc
    if rows.shape != (m, 3 * N):
        raise InputError(f"{path}: expected {m} rows of {3 * N} numbers, found {rows.shape}")
    return N, rows


def write_rawfield(path: StrPath, face_dirs: np.ndarray, normals: np.ndarray, n: int = 4) -> None:
    """Directional raw field: ``N numFaces`` then the N vectors of each face, CCW."""
    vecs = [face_dirs]
    for _ in range(n - 1):
        vecs.append(np.cross(normals, vecs[-1]))
    rows = np.concatenate(vecs, axis=1)
    with atomic_write(path) as fh:
        fh.write(f"{n} {len(face_dirs)}\n")
        write_rows(fh, rows)


def write_sharp(path: StrPath, sharp: list[tuple[int, int, int]]) -> None:
    """QuadWild ``.sharp``: count, then ``type,face,edge`` lines (0 concave, 1 convex)."""
    with atomic_write(path) as fh:
        fh.write(f"{len(sharp)}\n")
        for t, f, e in sharp:
            fh.write(f"{t},{f},{e}\n")


def check_field_matches_mesh(fd: FieldData, mesh: Any, field_path: str = "the field", mesh_path: str = "the mesh",
                             rtol: float = 1e-6) -> None:
    """Refuse a field made for another mesh: same faces, and every vertex within ``rtol`` times
    the bounding-box diagonal of the mesh's (a mesh of the same connectivity but another shape
    would otherwise get quads on the field's geometry).

    Raises
    ------
    InputError
        Other counts, other faces or moved vertices, in one line naming both files.
    """
    V = np.asarray(mesh.V, dtype=np.float64)
    F = np.asarray(mesh.F, dtype=np.int64)
    fix = f"compute the field on this mesh with 'crosslift field {mesh_path}'"
    if len(fd.F) != len(F) or len(fd.V) != len(V):
        raise InputError(f"{field_path} was made for a mesh of {len(fd.F)} faces / {len(fd.V)} vertices but "
                         f"{mesh_path} has {len(F)} / {len(V)} after validation; {fix}")
    if not np.array_equal(np.asarray(fd.F, dtype=np.int64), F):
        raise InputError(f"{field_path} was made for a mesh with other faces than {mesh_path}; {fix}")
    diag = float(np.linalg.norm(V.max(0) - V.min(0))) if len(V) else 0.0
    dev = float(np.max(np.abs(np.asarray(fd.V, dtype=np.float64) - V))) if len(V) else 0.0
    if not dev <= rtol * max(diag, np.finfo(float).tiny):
        raise InputError(f"{field_path} was made for another mesh: its vertices are up to {dev:.3g} away from "
                         f"those of {mesh_path} (diagonal {diag:.3g}); {fix}")
