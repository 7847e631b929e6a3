"""Quadric-error decimation of a triangle mesh (``fast-simplification``, MIT): the bulk step of
the working mesh (:mod:`crosslift.quad.working_mesh`) and the proxy the principal curvatures of
a large input are fitted on (:func:`crosslift.field.constraints.principal_curvatures`)."""

from __future__ import annotations

import numpy as np

from crosslift.errors import DependencyError

__all__ = ["decimate"]


def decimate(V, F, target_faces: int, aggressiveness: float = 7.0, compact: bool = False):
    """About ``target_faces`` triangles by quadric edge collapses (boundaries kept).

    Parameters
    ----------
    V : (n, 3) float64
    F : (m, 3) int
    target_faces : int
    aggressiveness : float
        ``fast-simplification``'s ``agg`` (7, its default: speed over the last bit of quality).
    compact : bool
        Drop the vertices no face uses.

    Returns
    -------
    (V (k, 3) float64, F (t, 3) int64)
    """
    try:
        import fast_simplification
    except ImportError:
        raise DependencyError("fast-simplification is not installed; pip install fast-simplification") from None
    Vs, Fs = fast_simplification.simplify(np.asarray(V, dtype=np.float64), np.asarray(F).astype(np.int32),
                                          target_count=int(target_faces), agg=aggressiveness,
                                          preserve_border=True)
    Vs, Fs = np.asarray(Vs, dtype=np.float64), np.asarray(Fs, dtype=np.int64)
    if compact:
        used = np.zeros(len(Vs), dtype=bool)
        used[Fs.ravel()] = True
        Vs, Fs = Vs[used], (np.cumsum(used) - 1)[Fs]
    return Vs, Fs
