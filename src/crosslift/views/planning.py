"""View planning: extra cameras where the views taken so far see the surface poorly.

The multi-view solve (CrossLift Sec. 3.6) weighs view ``b``'s field on face ``f`` by
``w_view = (l_b . N_f)^2``; a face no view sees gets only the smoothness fill, and one seen at a
grazing angle gets little alignment weight (and few, foreshortened pixels). The paper's 6
canonical views leave such faces in cavities and behind appendages (armpits, under a chin,
between fins). This module scores every face by its best ``w_view`` over a set of cameras and
greedily adds cameras from a candidate set (Fibonacci directions at the framing distance, and
close-ups framed on the worst-seen region) until the weakly seen area is small enough or a view
budget is spent.

Everything here is a pure function of ``(V, F, cameras)``; visibility is decided by casting one
ray per face from the camera centre to the face centroid (independent of the image resolution):
a face is visible when it lies inside the image and nothing hits the ray before its centroid.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from crosslift.core.geometry import face_areas, face_normals
from crosslift.views.cameras import Camera, fibonacci_views, look_at, parse_up
from crosslift.views.raycast import Raycaster

__all__ = ["face_view_weights", "best_view_weights", "coverage_summary", "plan_views", "ViewPlan",
           "closeup_camera", "enclosed_faces"]


def _check(V, F):
    V = np.asarray(V, dtype=np.float64)
    F = np.asarray(F, dtype=np.int64)
    if V.ndim != 2 or V.shape[1] != 3 or F.ndim != 2 or F.shape[1] != 3:
        raise ValueError(f"need V (n, 3) and F (m, 3), got {V.shape} and {F.shape}")
    return V, F


def face_view_weights(V, F, camera: Camera, raycaster: Raycaster | None = None) -> np.ndarray:
    """``w_view = (l . N_f)^2`` of every face that ``camera`` sees, 0 on the others.

    Parameters
    ----------
    V : (n, 3) float64
    F : (m, 3) int64
    camera : Camera
        Its ``near`` distance (camera-space depth, default 0) clips what lies closer.
    raycaster : Raycaster, optional
        A scene of ``(V, F)`` to reuse.

    Returns
    -------
    (m,) float64 in [0, 1]
        ``l`` is the unit vector from the face centroid to the camera centre (as in
        :func:`crosslift.field.multi_view.view_weights`); a face counts as seen when its centroid
        projects inside the image, lies beyond the near plane and the first hit of the ray from
        the camera centre towards it is the face itself (or within 1e-4 of the diagonal of it).
    """
    V, F = _check(V, F)
    rc = raycaster or Raycaster(V, F)
    c = V[F].mean(axis=1)
    uv, z = camera.project(c)
    near = float(getattr(camera, "near", 0.0) or 0.0)
    inside = (z > max(near, 0.0)) & np.all(np.isfinite(uv), axis=1)
    inside &= (uv[:, 0] >= -0.5) & (uv[:, 0] <= camera.width - 0.5)
    inside &= (uv[:, 1] >= -0.5) & (uv[:, 1] <= camera.height - 0.5)
    idx = np.flatnonzero(inside)
    w = np.zeros(len(F))
    if len(idx) == 0:
        return w
    eye = camera.position
    d = c[idx] - eye
    dist = np.linalg.norm(d, axis=1)
    d /= dist[:, None]
    # start the rays at the near plane (depth ``near`` along the axis is ``near / (d . forward)``
    # along a ray)
    t0 = near / np.maximum(d @ camera.forward, 1e-12) if near > 0 else np.zeros(len(idx))
    fid, t, _ = rc.intersect(eye + t0[:, None] * d, d)
    t = t + t0
    diag = float(np.linalg.norm(V.max(0) - V.min(0)))
    seen = (fid == idx) | ((fid >= 0) & (t >= dist - 1e-4 * diag))
    n = rc.normals[idx]
    w[idx] = np.where(seen, np.einsum("ij,ij->i", -d, n) ** 2, 0.0)
    return w


def best_view_weights(V, F, cameras, raycaster: Raycaster | None = None) -> np.ndarray:
    """(m,) float64: every face's largest :func:`face_view_weights` over ``cameras`` (0 when no
    camera sees it)."""
    V, F = _check(V, F)
    rc = raycaster or Raycaster(V, F)
    best = np.zeros(len(F))
    for cam in cameras:
        np.maximum(best, face_view_weights(V, F, cam, rc), out=best)
    return best


def enclosed_faces(V, F, raycaster: Raycaster | None = None, directions: int = 64) -> np.ndarray:
    """(m,) bool: faces from which no ray escapes the mesh, such as the hidden half of an eye set
    into a head, or the parts of intersecting components inside each other.

    From every face centroid (lifted off the face by 1e-5 of the diagonal) rays go out along
    ``directions`` Fibonacci directions of its front hemisphere; a face whose rays all hit the
    mesh again is enclosed. No camera outside the object sees such a face, so view planning does
    not spend views on it and the coverage report counts it apart. Faces are dropped from the
    cast as soon as one ray escapes, so the cost is a few rays per face on an open surface.
    """
    V, F = _check(V, F)
    rc = raycaster or Raycaster(V, F)
    c = V[F].mean(axis=1)
    n = rc.normals
    lift = 1e-5 * float(np.linalg.norm(V.max(0) - V.min(0)))
    i = np.arange(directions) + 0.5
    polar = np.arccos(1.0 - 2.0 * i / directions)
    azim = np.pi * (1.0 + 5.0**0.5) * i
    D = np.stack([np.cos(azim) * np.sin(polar), np.sin(azim) * np.sin(polar), np.cos(polar)], axis=1)
    open_ = np.zeros(len(F), dtype=bool)
    for d in D:
        f = np.flatnonzero(~open_ & (n @ d > 0.05))
        if len(f) == 0:
            continue
        fid, _, _ = rc.intersect(c[f] + lift * n[f], np.broadcast_to(d, (len(f), 3)))
        open_[f[fid < 0]] = True
    return ~open_


def coverage_summary(V, F, weights, weak: float = 0.25, enclosed=None) -> dict:
    """Shares of the surface area by best view weight.

    Parameters
    ----------
    weights : (m,) float64
        Best ``w_view`` per face (0: no guidance).
    weak : float
        Below this a face counts as weakly guided.

    Returns
    -------
    dict
        ``no_guidance`` (share of area with weight 0), ``weak_guidance`` (0 < w < weak),
        ``covered`` (w >= weak), ``mean_weight`` (area-weighted), ``weak_threshold``; with
        ``enclosed`` ((m,) bool, :func:`enclosed_faces`) also ``enclosed`` (the share of the
        area no outside camera sees) and ``covered_visible`` (the covered share of the rest).
    """
    V, F = _check(V, F)
    w = np.asarray(weights, dtype=np.float64)
    if w.shape != (len(F),):
        raise ValueError(f"weights must have shape ({len(F)},), got {w.shape}")
    a = face_areas(V, F)
    A = max(float(a.sum()), 1e-300)
    none = w <= 0
    weak_ = (~none) & (w < weak)
    out = {"no_guidance": float(a[none].sum() / A), "weak_guidance": float(a[weak_].sum() / A),
           "covered": float(a[w >= weak].sum() / A), "mean_weight": float((a * w).sum() / A),
           "weak_threshold": float(weak)}
    if enclosed is not None:
        enc = np.asarray(enclosed, dtype=bool)
        vis = max(float(a[~enc].sum()), 1e-300)
        out["enclosed"] = float(a[enc].sum() / A)
        out["covered_visible"] = float(a[(w >= weak) & ~enc].sum() / vis)
    return out


@dataclass
class ViewPlan:
    """Result of :func:`plan_views`.

    Attributes
    ----------
    cameras : list of Camera
        The added cameras only, in the order chosen.
    weights_before, weights_after : (m,) float64
        Best view weight per face with the given cameras, and with the added ones too.
    reason : str
        Why the planning stopped: ``"covered"`` (weak area at or below the threshold),
        ``"budget"`` (view budget reached) or ``"no gain"`` (no candidate helps any more).
    history : list of dict
        Per added view: its name, kind (fibonacci / closeup) and the weak area share after it
        (of the area outside ``enclosed``).
    enclosed : (m,) bool
        The faces no outside camera sees (:func:`enclosed_faces`), left out of the planning.
    """

    cameras: list
    weights_before: np.ndarray
    weights_after: np.ndarray
    reason: str
    history: list = field(default_factory=list)
    enclosed: np.ndarray | None = None  # (m,) bool, enclosed_faces


def _face_adjacency(F, m):
    """Sparse face adjacency through shared edges."""
    e = np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]])
    f = np.tile(np.arange(m), 3)
    e = np.sort(e, axis=1)
    order = np.lexsort((e[:, 1], e[:, 0]))
    e, f = e[order], f[order]
    same = np.all(e[1:] == e[:-1], axis=1)
    a, b = f[:-1][same], f[1:][same]
    return coo_matrix((np.ones(len(a)), (a, b)), shape=(m, m))


def closeup_camera(V, F, faces, name: str, resolution: int, up, raycaster: Raycaster,
                   fov_deg: float = 40.0, margin: float = 0.1, use_near: bool = True,
                   from_surface: bool = False) -> Camera | None:
    """A camera framed on a group of faces, looking against their mean normal.

    The camera looks at the area-weighted centroid of ``faces`` from along their area-weighted
    mean normal, at the distance that frames their extent. When the surface blocks the line
    from the centroid to that eye (a cavity: the opposite wall is in between), either a near
    plane just before the blocking surface clips it (``use_near``) or, without one, the eye moves
    to 80 % of the free distance (inside the cavity). With ``from_surface`` the test starts at
    the faces' own highest point along the normal, so that a convex group (whose centroid lies
    under its own surface) does not block itself.

    Returns
    -------
    Camera or None
        None when the faces have no usable mean normal (they face all ways).
    """
    V, F = _check(V, F)
    faces = np.asarray(faces, dtype=np.int64)
    a = face_areas(V, F)[faces]
    nrm = face_normals(V, F)[faces]
    c = V[F[faces]].mean(axis=1)
    A = max(float(a.sum()), 1e-300)
    target = (a[:, None] * c).sum(0) / A
    n = (a[:, None] * nrm).sum(0)
    if np.linalg.norm(n) < 0.2 * A:
        return None
    n /= np.linalg.norm(n)
    P = V[np.unique(F[faces])] - target
    half = np.deg2rad(fov_deg) / 2
    T = (1.0 - margin) * np.tan(half)
    lat = np.linalg.norm(P - np.outer(P @ n, n), axis=1)
    diag = float(np.linalg.norm(V.max(0) - V.min(0)))
    dist = max(float((P @ n + lat / T).max()), 0.05 * diag)
    # how far the line from the target along n is free
    lift = max(float((P @ n).max()), 0.0) if from_surface else 0.0
    fid, t, _ = raycaster.intersect(target + (lift + 1e-5 * diag) * n, n[None, :])
    t = t + lift
    near = 0.0
    if fid[0] >= 0 and t[0] < dist:
        if use_near:
            near = dist - 0.98 * t[0]
        else:
            dist = 0.8 * t[0]
    up = np.asarray(up, dtype=np.float64)
    if abs(up @ n) > 0.99 * np.linalg.norm(up):
        up = np.cross(n, [1.0, 0.0, 0.0]) if abs(n[0]) < 0.9 else np.cross(n, [0.0, 1.0, 0.0])
    eye = target + dist * n
    M = look_at(eye, target, up)
    f = 0.5 * resolution / np.tan(half)
    cc = (resolution - 1) / 2.0
    cam = Camera(name, resolution, resolution, f, f, cc, cc, M, near=near)
    return cam


def _worst_region(V, F, best, weak, area, adjacency, max_faces: int = 4000):
    """Faces of the largest (by area) connected group of weakly seen faces, cut to about
    ``max_faces`` around the face with the largest deficit when bigger."""
    bad = (best < weak) & (area > 0)  # enclosed faces carry no area here (plan_views)
    idx = np.flatnonzero(bad)
    if len(idx) == 0:
        return None
    sub = adjacency.tocsr()[idx][:, idx]
    k, lab = connected_components(sub, directed=False)
    comp_area = np.bincount(lab, weights=area[idx], minlength=k)
    pick = idx[lab == int(np.argmax(comp_area))]
    if len(pick) > max_faces:
        c = V[F[pick]].mean(axis=1)
        seed = c[np.argmax(area[pick] * (weak - best[pick]))]
        pick = pick[np.argsort(np.linalg.norm(c - seed, axis=1))[:max_faces]]
    return pick


def _gain(w, best, area, weak):
    """Area that a view lifts towards the weak threshold (capped there): sum a (min(w, t) -
    min(best, t))+."""
    return float((area * np.maximum(np.minimum(w, weak) - np.minimum(best, weak), 0.0)).sum())


def plan_views(V, F, cameras, weak: float = 0.25, max_weak_area: float = 0.01, budget: int = 12,
               resolution: int = 1024, up="y", candidates: int = 48, closeups: bool = True,
               use_near: bool = True, raycaster: Raycaster | None = None,
               prefix: str = "auto", enclosed=None) -> ViewPlan:
    """Greedy view planning: add the candidate view that lifts most of the weakly seen area.

    Parameters
    ----------
    V : (n, 3) float64
    F : (m, 3) int64
    cameras : list of Camera
        Views taken so far (e.g. the canonical ones).
    weak : float
        A face with best ``w_view`` below this is weakly seen (0.25: seen at more than 60
        degrees from its normal, or not at all).
    max_weak_area : float
        Stop when the weakly seen share of the area is at or below this.
    budget : int
        At most this many views are added.
    resolution : int
        Image size of the added cameras.
    up : str or (3,) float
        The mesh's up axis (image up of the Fibonacci candidates).
    candidates : int
        Number of Fibonacci directions around the object (at the canonical framing distance).
    closeups : bool
        Also offer, in every round, a close-up framed on the largest weakly seen region.
    use_near : bool
        Close-ups whose line of sight is blocked get a near plane (else move into the cavity).
    prefix : str
        Added views are named ``prefix00``, ``prefix01``, ...
    enclosed : (m,) bool, optional
        :func:`enclosed_faces` of the mesh when already cast (else cast here).

    Returns
    -------
    ViewPlan
    """
    V, F = _check(V, F)
    if budget < 0:
        raise ValueError(f"budget must be >= 0, got {budget}")
    rc = raycaster or Raycaster(V, F)
    enclosed = enclosed_faces(V, F, rc) if enclosed is None else np.asarray(enclosed, dtype=bool)
    # faces no outside camera sees neither count as weakly seen nor attract views
    area = np.where(enclosed, 0.0, face_areas(V, F))
    A = max(float(area.sum()), 1e-300)
    best0 = best_view_weights(V, F, cameras, rc)
    best = best0.copy()
    upv = parse_up(up)
    cands = fibonacci_views(V, candidates, resolution, up=upv) if candidates > 0 else []
    cw = [face_view_weights(V, F, c, rc) for c in cands]
    adjacency = _face_adjacency(F, len(F)) if closeups else None
    chosen, history = [], []
    reason = "budget"
    while True:
        weak_area = float(area[best < weak].sum() / A)
        if weak_area <= max_weak_area:
            reason = "covered"
            break
        if len(chosen) >= budget:
            reason = "budget"
            break
        options = [(c, w, "fibonacci") for c, w in zip(cands, cw)]
        if closeups:
            region = _worst_region(V, F, best, weak, area, adjacency)
            if region is not None:
                cam = closeup_camera(V, F, region, "closeup", resolution, upv, rc, use_near=use_near)
                if cam is not None:
                    options.append((cam, face_view_weights(V, F, cam, rc), "closeup"))
        gains = [_gain(w, best, area, weak) for _, w, _ in options]
        if not gains or max(gains) <= 1e-9 * A:
            reason = "no gain"
            break
        k = int(np.argmax(gains))
        cam, w, kind = options[k]
        name = f"{prefix}{len(chosen):02d}"
        cam = Camera(name, cam.width, cam.height, cam.fx, cam.fy, cam.cx, cam.cy, cam.world_to_camera,
                     near=getattr(cam, "near", 0.0))
        chosen.append(cam)
        np.maximum(best, w, out=best)
        if kind == "fibonacci":
            del cands[k], cw[k]
        history.append({"name": name, "kind": kind, "near": float(cam.near),
                        "weak_area": float(area[best < weak].sum() / A)})
    return ViewPlan(chosen, best0, best, reason, history, enclosed)

