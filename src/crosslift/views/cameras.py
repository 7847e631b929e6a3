"""Pinhole cameras, the paper's 6 canonical views and Fibonacci-sphere views.

The one convention used everywhere (OpenCV's):

* camera space: ``x`` right, ``y`` down, ``z`` forward (the viewing direction); a point in front
  of the camera has ``z > 0``;
* ``world_to_camera`` is a 4x4 matrix ``M_WtoC`` with ``p_cam = R p_world + t``;
* pixel coordinates ``(u, v)``: ``u`` the column (to the right), ``v`` the row (downwards);
  the centre of pixel ``(row i, column j)`` is at ``u = j, v = i`` (integer coordinates are
  pixel centres), so the image spans ``[-0.5, W - 0.5] x [-0.5, H - 0.5]``;
* projection ``u = fx x / z + cx``, ``v = fy y / z + cy``; its Jacobian with respect to the
  camera-space point is CrossLift's ``J_p`` (Sec. 3.3).

An image-space direction is the complex number ``du + i dv`` in these pixel axes.

Views (CrossLift Sec. 3.1 and the appendix): :func:`canonical_views` gives the 6 canonical views
left, right, front, back, top, bottom around a configurable up axis (default +Y, see its table);
:func:`fibonacci_views` any number of extra views on a Fibonacci sphere. Both frame the mesh with a
margin for any scale and position (:func:`frame_cameras`). :func:`save_cameras` /
:func:`load_cameras` store them as ``cameras.json``: ``{"convention": CONVENTION, "cameras":
[{"name", "width", "height", "fx", "fy", "cx", "cy", "world_to_camera": 4x4 rows}]}``.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field

import numpy as np

from crosslift.errors import InputError
from crosslift.io.atomic import atomic_write
from crosslift.io.paths import require_regular_file

CANONICAL_NAMES = ("left", "right", "front", "back", "top", "bottom")


# stored in cameras.json so the file explains itself
CONVENTION = ("OpenCV pinhole: camera x right, y down, z forward; p_cam = R p_world + t with "
              "world_to_camera = [[R, t], [0, 1]]; pixel (row i, column j) has its centre at u = j, v = i; "
              "u = fx x / z + cx, v = fy y / z + cy")


@dataclass
class Camera:
    """A pinhole camera.

    Attributes
    ----------
    name : str
    width, height : int
        Image size in pixels.
    fx, fy, cx, cy : float
        Intrinsics in pixels.
    world_to_camera : (4, 4) float64
    near : float
        Near plane: camera-space depth below which nothing is seen (0: none). Close-ups that
        look into a cavity past a wall need one (views.planning).
    """

    name: str
    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float
    world_to_camera: np.ndarray = field(default_factory=lambda: np.eye(4))
    near: float = 0.0

    def __post_init__(self):
        self.world_to_camera = np.asarray(self.world_to_camera, dtype=np.float64).reshape(4, 4)
        self.near = float(self.near)

    @property
    def K(self) -> np.ndarray:  # noqa: N802 - the intrinsic matrix, as the literature names it
        return np.array([[self.fx, 0, self.cx], [0, self.fy, self.cy], [0, 0, 1.0]])

    @property
    def R(self) -> np.ndarray:  # noqa: N802 - the rotation
        return self.world_to_camera[:3, :3]

    @property
    def t(self) -> np.ndarray:
        return self.world_to_camera[:3, 3]

    @property
    def position(self) -> np.ndarray:
        """Camera centre in world space."""
        return -self.R.T @ self.t

    @property
    def forward(self) -> np.ndarray:
        """Unit viewing direction in world space (camera +z)."""
        return self.R[2]

    def to_camera(self, points: np.ndarray) -> np.ndarray:
        """World points (k, 3) -> camera-space points (k, 3)."""
        # einsum: numpy's (k, 3) @ (3, 3) is many times slower for large k
        return np.einsum("kd,ed->ke", np.asarray(points, dtype=np.float64).reshape(-1, 3), self.R) + self.t

    def project(self, points: np.ndarray):
        """World points (k, 3) -> pixel coordinates (k, 2) and depth ``z`` (k,)."""
        pc = self.to_camera(points)
        z = pc[:, 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            uv = np.stack([self.fx * pc[:, 0] / z + self.cx, self.fy * pc[:, 1] / z + self.cy], axis=1)
        return uv, z

    def unproject(self, uv: np.ndarray, depth: np.ndarray) -> np.ndarray:
        """Pixel coordinates (k, 2) and camera depth ``z`` (k,) -> world points (k, 3)."""
        uv = np.asarray(uv, dtype=np.float64)
        z = np.asarray(depth, dtype=np.float64)
        pc = np.stack([(uv[:, 0] - self.cx) / self.fx * z, (uv[:, 1] - self.cy) / self.fy * z, z], axis=1)
        return np.einsum("ke,ed->kd", pc - self.t, self.R)

    def rays(self):
        """Ray origins (3,) and unit world directions (H*W, 3) through every pixel centre,
        row-major (index ``i * W + j``)."""
        j, i = np.meshgrid(np.arange(self.width), np.arange(self.height))
        d = np.stack([(j.ravel() - self.cx) / self.fx, (i.ravel() - self.cy) / self.fy,
                      np.ones(j.size)], axis=1)
        d = np.einsum("ke,ed->kd", d, self.R)  # camera -> world (R orthonormal)
        d /= np.linalg.norm(d, axis=1, keepdims=True)
        return self.position, d

    def to_dict(self) -> dict:
        d = dict(name=self.name, width=self.width, height=self.height, fx=self.fx, fy=self.fy,
                 cx=self.cx, cy=self.cy, world_to_camera=self.world_to_camera.tolist())
        if self.near > 0:  # only then: files (and cache keys) of cameras without one stay as they were
            d["near"] = self.near
        return d

    @staticmethod
    def from_dict(d: dict) -> Camera:
        return Camera(d["name"], int(d["width"]), int(d["height"]), float(d["fx"]), float(d["fy"]),
                      float(d["cx"]), float(d["cy"]), np.array(d["world_to_camera"], dtype=np.float64),
                      float(d.get("near", 0.0)))


def scaled_camera(camera: Camera, factor: float) -> Camera:
    """The same view with ``factor`` times the pixels along each side (same pose and field of
    view): width and height ``round(factor * size)``, focal lengths scaled with the width and
    height, principal point moved so that pixel centres keep this module's convention."""
    if not factor > 0:
        raise InputError(f"camera scale factor must be > 0, got {factor}")
    W, H = max(1, int(round(camera.width * factor))), max(1, int(round(camera.height * factor)))
    kx, ky = W / camera.width, H / camera.height
    return Camera(camera.name, W, H, camera.fx * kx, camera.fy * ky, (camera.cx + 0.5) * kx - 0.5,
                  (camera.cy + 0.5) * ky - 0.5, camera.world_to_camera.copy(), camera.near)


def look_at(eye, target, up) -> np.ndarray:
    """World-to-camera matrix of a camera at ``eye`` looking at ``target`` with image-up ``up``.

    Parameters
    ----------
    eye, target, up : (3,) float
        ``up`` is the world direction that appears upwards in the image (camera ``-y``); it is
        orthogonalised against the viewing direction.

    Returns
    -------
    (4, 4) float64
        ``M_WtoC`` with rows of the rotation ``x`` (right), ``y`` (down), ``z`` (forward).
    """
    eye, target, up = (np.asarray(a, dtype=np.float64) for a in (eye, target, up))
    z = target - eye
    nz = np.linalg.norm(z)
    if nz == 0:
        raise ValueError("look_at: eye and target coincide")
    z /= nz
    # right-handed camera frame: x = y cross z with y = -up, i.e. x = z cross up
    x = np.cross(z, up)
    if np.linalg.norm(x) < 1e-9 * max(np.linalg.norm(up), 1e-300):
        raise ValueError("look_at: up vector is parallel to the viewing direction")
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    R = np.stack([x, y, z])
    M = np.eye(4)
    M[:3, :3] = R
    M[:3, 3] = -R @ eye
    return M


def orthonormal_frame(up):
    """(up, front, right) unit vectors of the viewer's frame for a mesh with up axis ``up``.

    The front axis is world +Z for a Y-up mesh (glTF / OpenGL "front") and world -Y for a Z-up
    mesh (Blender's front view); in general +Z orthogonalised against ``up``, or -Y when ``up``
    is close to the Z axis. ``right = up x front`` (+X for both of these).
    """
    up = np.asarray(up, dtype=np.float64).reshape(3)
    n = np.linalg.norm(up)
    if not np.isfinite(n) or n == 0:
        raise InputError(f"up axis must be a non-zero vector, got {up.tolist()}")
    up = up / n
    ref = np.array([0.0, 0.0, 1.0]) if abs(up[2]) < 0.9 else np.array([0.0, -1.0, 0.0])
    front = ref - up * (ref @ up)
    front /= np.linalg.norm(front)
    right = np.cross(up, front)
    return up, front, right


_AXES = {"x": (1.0, 0.0, 0.0), "y": (0.0, 1.0, 0.0), "z": (0.0, 0.0, 1.0)}


def parse_up(spec) -> np.ndarray:
    """Up axis from ``"x" | "y" | "z"`` with an optional sign (``"-z"``, ``"+y"``) or a 3-vector.

    Raises
    ------
    InputError
        Anything else.
    """
    if isinstance(spec, str):
        t = spec.strip().lower()
        sign = -1.0 if t.startswith("-") else 1.0
        t = t.lstrip("+-")
        if t not in _AXES:
            raise InputError(f"bad up axis '{spec}'; use one of x, y, z, -x, -y, -z")
        return sign * np.array(_AXES[t])
    v = np.asarray(spec, dtype=np.float64).reshape(-1)
    if v.shape != (3,) or not np.all(np.isfinite(v)) or not np.any(v):
        raise InputError(f"bad up axis {spec!r}; give x, y, z (optionally signed) or a non-zero 3-vector")
    return v


def _bounding_sphere(V):
    V = np.asarray(V, dtype=np.float64).reshape(-1, 3)
    if len(V) == 0 or not np.all(np.isfinite(V)):
        raise InputError("cannot place cameras around an empty mesh or one with NaN/inf vertices")
    center = 0.5 * (V.min(0) + V.max(0))
    radius = float(np.linalg.norm(V - center, axis=1).max())
    # a single point (or a mesh of coincident points) still gets a usable, tiny frame
    return center, max(radius, 1e-12 * max(1.0, float(np.abs(center).max())), 1e-300)


def frame_cameras(V, directions, names, ups, resolution: int = 1024, fov_deg: float = 40.0,
                  margin: float = 0.1, shared: bool = True) -> list[Camera]:
    """Square cameras looking at the bounding-box centre of ``V`` from unit ``directions``.

    Each camera is moved just far enough back that every vertex projects within
    ``(1 - margin)`` of the half image size from the image centre (exact for the pinhole
    model: for a vertex at lateral offsets ``x, y`` and height ``s`` along the viewing axis, the
    distance ``s + max(|x|, |y|) / ((1 - margin) tan(fov / 2))`` suffices). With ``shared`` all
    cameras of the call use the largest of those distances, so all views have one scale (the
    guidance images then show quads of comparable pixel size) and the tightest view is filled.
    Any mesh scale and position works.

    Parameters
    ----------
    V : (n, 3) float
    directions : (k, 3) float
        From the centre towards each camera (need not be unit).
    names : list of k str
    ups : (k, 3) float
        World direction shown upwards in each image.
    resolution : int
        Width = height in pixels.
    fov_deg : float
        Full field of view.
    margin : float in [0, 1)
        Fraction of the half image size kept free around the mesh.
    shared : bool
        One camera distance for all views (default) or a tight one per view.

    Returns
    -------
    list of Camera
    """
    if int(resolution) < 1:
        raise InputError(f"resolution must be a positive number of pixels, got {resolution}")
    if not 0 < fov_deg < 180:
        raise InputError(f"field of view must be between 0 and 180 degrees, got {fov_deg}")
    if not 0 <= margin < 1:
        raise InputError(f"margin must be in [0, 1), got {margin}")
    resolution = int(resolution)
    V = np.asarray(V, dtype=np.float64).reshape(-1, 3)
    center, radius = _bounding_sphere(V)
    half = np.deg2rad(fov_deg) / 2
    T = (1.0 - margin) * np.tan(half)
    f = 0.5 * resolution / np.tan(half)
    c = (resolution - 1) / 2.0
    P = V - center
    frames, dists = [], []
    for d, up in zip(directions, ups):
        d = np.asarray(d, dtype=np.float64)
        d = d / np.linalg.norm(d)
        R = look_at(d, np.zeros(3), up)[:3, :3]  # orientation only
        lat = P @ R[:2].T  # image-plane offsets of every vertex
        s = P @ d  # height towards the camera
        need = s + np.abs(lat).max(1) / T
        # never closer than just outside the mesh (a vertex on the axis needs z > 0)
        dists.append(max(float(need.max()), float(s.max()) + 1e-3 * radius))
        frames.append((d, R))
    if shared and dists:
        dists = [max(dists)] * len(dists)
    cams = []
    for (d, R), dist, name in zip(frames, dists, names):
        eye = center + dist * d
        M = np.eye(4)
        M[:3, :3] = R
        M[:3, 3] = -R @ eye
        cams.append(Camera(str(name), resolution, resolution, f, f, c, c, M))
    return cams


def canonical_views(V, resolution: int = 1024, up=(0.0, 1.0, 0.0), **kw) -> list[Camera]:
    """The paper's 6 canonical views (CrossLift Sec. 3.1), in the order of
    :data:`CANONICAL_NAMES`: left, right, front, back, top, bottom.

    With the viewer's frame of :func:`orthonormal_frame` (for the default Y-up mesh: up +Y,
    front +Z, right +X):

    ======  =================  ==================
    view    camera on axis     image up
    ======  =================  ==================
    left    -right (-X)        up
    right   +right (+X)        up
    front   +front (+Z)        up
    back    -front (-Z)        up
    top     +up (+Y)           -front (front edge at the image bottom)
    bottom  -up (-Y)           +front
    ======  =================  ==================

    i.e. "left" is the side that appears on the left of the front view, like a third-angle
    engineering drawing.

    Parameters
    ----------
    V : (n, 3) float
        Mesh vertices (only their bounding box / sphere is used).
    resolution : int
    up : (3,) float or str
        The mesh's up axis (``"y"``, ``"-z"`` or a vector); default +Y.
    **kw
        ``fov_deg``, ``margin``, ``shared`` of :func:`frame_cameras`.
    """
    up, front, right = orthonormal_frame(parse_up(up))
    dirs = [-right, right, front, -front, up, -up]
    ups = [up, up, up, up, -front, front]
    return frame_cameras(V, dirs, list(CANONICAL_NAMES), ups, resolution, **kw)


def select_canonical(spec) -> list[str]:
    """Which canonical views ``--views`` asks for.

    Parameters
    ----------
    spec : int, str
        An integer ``k`` in 0..6: the first ``k`` views of :data:`CANONICAL_NAMES` (6 = all of
        them, the paper's setting; 0 = none, only ``--extra-views``); or comma-separated view
        names (``"front,back,top"``), kept in canonical order.

    Raises
    ------
    InputError
        A count outside 0..6 or an unknown name.
    """
    if isinstance(spec, (int, np.integer)) or (isinstance(spec, str) and spec.strip().lstrip("+").isdigit()):
        k = int(spec)
        if not 0 <= k <= len(CANONICAL_NAMES):
            raise InputError(f"--views must be 0..6 (the first k of {', '.join(CANONICAL_NAMES)}) or a "
                             f"comma-separated list of those names, got {spec}; use --extra-views for more")
        return list(CANONICAL_NAMES[:k])
    names = [t.strip().lower() for t in str(spec).split(",") if t.strip()]
    bad = [t for t in names if t not in CANONICAL_NAMES]
    if bad or not names:
        raise InputError(f"unknown view name(s) {', '.join(bad) or repr(spec)}; choose from "
                         f"{', '.join(CANONICAL_NAMES)} or give a count 0..6")
    return [n for n in CANONICAL_NAMES if n in names]


def fibonacci_views(V, count: int, resolution: int = 1024, up=(0.0, 1.0, 0.0), **kw) -> list[Camera]:
    """``count`` extra views on a Fibonacci sphere around the mesh (CrossLift appendix,
    "Using additional views"), named ``fib00``, ``fib01``, ...

    Point ``k`` of ``count`` has height ``1 - 2 (k + 0.5) / count`` along the up axis and azimuth
    ``k`` times the golden angle, measured from ``right`` towards ``front``. Image up is the mesh's
    up axis, except near the poles, where it is ``front``.
    """
    count = int(count)
    if count < 0:
        raise InputError(f"the number of extra views must be >= 0, got {count}")
    if count == 0:
        return []
    up_, front, right = orthonormal_frame(parse_up(up))
    golden = np.pi * (3.0 - np.sqrt(5.0))
    k = np.arange(count)
    y = 1 - 2 * (k + 0.5) / count
    r = np.sqrt(1 - y**2)
    th = golden * k
    dirs = (r * np.cos(th))[:, None] * right + y[:, None] * up_ + (r * np.sin(th))[:, None] * front
    ups = [up_ if abs(d @ up_) < 0.99 else front for d in dirs]
    names = [f"fib{i:02d}" for i in range(count)]
    return frame_cameras(V, dirs, names, ups, resolution, **kw)


def save_cameras(path, cameras: list[Camera]) -> None:
    """Write ``cameras.json`` atomically: ``{"convention": ..., "cameras": [Camera.to_dict()]}``."""

    with atomic_write(path) as fh:
        json.dump({"convention": CONVENTION,
                   "cameras": [c.to_dict() for c in cameras]}, fh, indent=1)


def load_cameras(path) -> list[Camera]:
    """Read ``cameras.json`` written by :func:`save_cameras`.

    Raises
    ------
    InputError
        Missing file, bad JSON, missing keys, bad sizes or a non-rigid extrinsic matrix.
    """
    path = os.fspath(path)
    if os.path.isdir(path):
        path = os.path.join(path, "cameras.json")
    if not os.path.exists(path):
        raise InputError(f"cameras file not found: {path}; create it with 'crosslift render'")
    require_regular_file(path, "cameras file")
    try:
        with open(path) as fh:
            d = json.load(fh)
        cams = [Camera.from_dict(c) for c in d["cameras"]]
    except (ValueError, KeyError, TypeError) as exc:
        raise InputError(f"cannot read cameras file {path} ({exc}); re-create it with 'crosslift render'") from exc
    for c in cams:
        R = c.R
        ok = (c.width > 0 and c.height > 0 and c.fx > 0 and c.fy > 0 and np.all(np.isfinite(c.world_to_camera))
              and np.isfinite(c.near) and c.near >= 0
              and np.allclose(R @ R.T, np.eye(3), atol=1e-6) and np.linalg.det(R) > 0)
        if not ok:
            raise InputError(f"camera '{c.name}' in {path} is invalid (sizes, focal lengths or rotation); "
                             "re-create the file with 'crosslift render'")
    return cams
