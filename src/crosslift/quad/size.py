"""The quad size of the CrossLift appendix "Quad Extraction Scale": the gradient size and the target
edge length it gives."""

from __future__ import annotations

import weakref

import numpy as np

from crosslift.core.geometry import dihedral_angles, face_areas
from crosslift.core.topology import edge_topology
from crosslift.errors import InputError


def quad_size(V: np.ndarray, F: np.ndarray, s: float = 16.0) -> float:
    """The paper's gradient size ``g = s sqrt(k / sqrt(A))`` (CrossLift appendix, "Quad
    Extraction Scale").

    Parameters
    ----------
    V : (n, 3) float64
    F : (m, 3) int64
    s : float
        User scale (16 in the paper).

    Returns
    -------
    float
        Dimensionless gradient size: the number of quad edges along the bounding-box diagonal
        (see the module docstring). ``k / sqrt(A)`` is floored by :func:`outline_ratio`, so that
        a flat or nearly flat open sheet, where the paper's ``k`` (interior edges only) is 0 or
        small, gets quads that resolve its outline, and at 4 (``g >= 2 s``) for anything else.
    """
    V = np.asarray(V, dtype=np.float64)
    F = np.asarray(F, dtype=np.int64)
    if s <= 0 or not np.isfinite(s):
        raise InputError(f"the quad scale must be a positive number, got {s}")
    k, A, P = _measures(V, F)
    ratio = k / np.sqrt(A) if A > 0 else 0.0
    return float(s * np.sqrt(max(ratio, outline_ratio(P, A), 4.0)))


def outline_ratio(perimeter: float, area: float) -> float:
    """The floor of ``k / sqrt(A)`` for an open sheet: ``pi P / sqrt(2 A)`` for its boundary
    length ``P`` and area ``A``.

    The paper's ``k`` sums the interior edges only, so a flat sheet has none and the formula gives
    no size (a floor of 4 alone gives woody three quads across a hand, where the singularities its
    round ends need hold the mean SJ low). A sheet is here sized as
    the thin closed slab it is a side of: the slab's rim is two right-angle folds along ``P``
    (``k = pi P``) on twice the area. That floor is above the curved shapes' own ratio only for
    nearly flat sheets: of the shared meshes only woody, while lilium's petals keep their own
    ratio (benchmarks/README.md, "Flat sheets")."""
    if not (area > 0 and perimeter > 0):
        return 0.0
    return float(np.pi * perimeter / np.sqrt(2.0 * area))


# the last meshes' (k, A, P) of _measures: a run asks for its quad size at several stages (the
# field's sharp features and smoothing, the map, the count calibration), and on millions of faces
# each answer walks every edge (seconds)
_SIZE_CACHE: list = []
_SIZE_CACHE_LEN = 4


def _fingerprint(V, F) -> tuple:
    """What a cached answer is checked against: the arrays' identity, shape and sums (an array
    changed in place gets another sum)."""
    return (id(V), id(F), V.shape, F.shape, float(V.sum()), int(F.sum()))


def _measures(V, F) -> tuple[float, float, float]:
    """``(k, A, P)``: :func:`total_curvature_and_area` and the boundary length, remembered for the
    last few meshes."""
    V = np.asarray(V, dtype=np.float64)
    F = np.asarray(F, dtype=np.int64)
    key = _fingerprint(V, F)
    for ref_v, ref_f, k0, value in _SIZE_CACHE:
        if ref_v() is V and ref_f() is F and k0 == key:
            return value
    topo = edge_topology(F, len(V))
    theta = dihedral_angles(V, F, topo)
    length = np.linalg.norm(V[topo.edges[:, 1]] - V[topo.edges[:, 0]], axis=1)
    value = (float(np.sum(length[topo.interior] * np.abs(theta[topo.interior]))), float(face_areas(V, F).sum()),
             float(np.sum(length[topo.boundary])))
    _SIZE_CACHE.insert(0, (weakref.ref(V), weakref.ref(F), key, value))
    del _SIZE_CACHE[_SIZE_CACHE_LEN:]
    return value


def total_curvature_and_area(V: np.ndarray, F: np.ndarray) -> tuple[float, float]:
    """``k``, the sum over interior edges of length times |dihedral angle|, and the area ``A``
    of the mesh (the two numbers of :func:`quad_size`), remembered for the last few meshes."""
    k, A, _ = _measures(V, F)
    return k, A


def target_edge_length(V: np.ndarray, F: np.ndarray, scale: float | None = None,
                       target_quads: int | None = None) -> float:
    """Target quad edge length ``h``: ``sqrt(A / N)`` for a quad count ``N``, otherwise
    ``diagonal / quad_size(V, F, scale)`` (scale 16 when not given)."""
    V = np.asarray(V, dtype=np.float64)
    if target_quads is not None:
        if int(target_quads) < 1:
            raise InputError(f"--quads must be a positive number of quads, got {target_quads}")
        return float(np.sqrt(face_areas(V, F).sum() / int(target_quads)))
    g = quad_size(V, F, 16.0 if scale is None else float(scale))
    diag = float(np.linalg.norm(V.max(0) - V.min(0)))
    return diag / g


def estimated_quads(V: np.ndarray, F: np.ndarray, scale: float | None = None, target_quads: int | None = None) -> float:
    """About how many quads a quad size gives: ``A / h**2`` for the target edge length ``h`` of
    :func:`target_edge_length` (``target_quads`` itself when given). Cheap (one pass over the
    edges), so a size that cannot fit is refused before the field and the map are computed."""
    if target_quads is not None:
        return float(target_quads)
    V = np.asarray(V, dtype=np.float64)
    A = float(face_areas(V, F).sum())
    if not A > 0:
        return 0.0
    h = target_edge_length(V, F, scale)
    if not h > 0:
        return float("inf")
    try:
        return A / h**2
    except OverflowError:  # h**2 beyond the largest float (a scale near 0): far below one quad
        return 0.0
    except ZeroDivisionError:  # h**2 below the smallest float: beyond any count
        return float("inf")
