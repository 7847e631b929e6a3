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
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field

import numpy as np

from .errors import InputError

__all__ = ["Camera", "look_at", "canonical_views", "fibonacci_views", "frame_cameras",
           "save_cameras", "load_cameras", "CANONICAL_NAMES"]

CANONICAL_NAMES = ("left", "right", "front", "back", "top", "bottom")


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
    """

    name: str
    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float
    world_to_camera: np.ndarray = field(default_factory=lambda: np.eye(4))

    def __post_init__(self):
        self.world_to_camera = np.asarray(self.world_to_camera, dtype=np.float64).reshape(4, 4)

    @property
    def K(self) -> np.ndarray:
        return np.array([[self.fx, 0, self.cx], [0, self.fy, self.cy], [0, 0, 1.0]])

    @property
    def R(self) -> np.ndarray:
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
        return np.asarray(points, dtype=np.float64) @ self.R.T + self.t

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
        return (pc - self.t) @ self.R

    def rays(self):
        """Ray origins (3,) and unit world directions (H*W, 3) through every pixel centre,
        row-major (index ``i * W + j``)."""
        j, i = np.meshgrid(np.arange(self.width), np.arange(self.height))
        d = np.stack([(j.ravel() - self.cx) / self.fx, (i.ravel() - self.cy) / self.fy,
                      np.ones(j.size)], axis=1)
        d = d @ self.R  # camera -> world (R orthonormal)
        d /= np.linalg.norm(d, axis=1, keepdims=True)
        return self.position, d

    def to_dict(self) -> dict:
        return dict(name=self.name, width=self.width, height=self.height, fx=self.fx, fy=self.fy,
                    cx=self.cx, cy=self.cy, world_to_camera=self.world_to_camera.tolist())

    @staticmethod
    def from_dict(d: dict) -> "Camera":
        return Camera(d["name"], int(d["width"]), int(d["height"]), float(d["fx"]), float(d["fy"]),
                      float(d["cx"]), float(d["cy"]), np.array(d["world_to_camera"], dtype=np.float64))


def look_at(eye, target, up) -> np.ndarray:
    """World-to-camera matrix of a camera at ``eye`` looking at ``target`` with image-up ``up``
    (camera ``-y``)."""
    eye, target, up = (np.asarray(a, dtype=np.float64) for a in (eye, target, up))
    z = target - eye
    z /= np.linalg.norm(z)
    x = np.cross(z, -up)  # camera x = right = forward x down
    if np.linalg.norm(x) < 1e-9:
        raise ValueError("look_at: up vector is parallel to the viewing direction")
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    R = np.stack([x, y, z])
    M = np.eye(4)
    M[:3, :3] = R
    M[:3, 3] = -R @ eye
    return M


def _orthonormal_frame(up):
    up = np.asarray(up, dtype=np.float64)
    up = up / np.linalg.norm(up)
    # "front" looks along -forward_axis; choose +Z as the front axis unless up is Z-like
    ref = np.array([0.0, 0.0, 1.0]) if abs(up[2]) < 0.9 else np.array([0.0, -1.0, 0.0])
    front = ref - up * (ref @ up)
    front /= np.linalg.norm(front)
    right = np.cross(up, front)
    return up, front, right


def frame_cameras(V, directions, names, ups, resolution: int = 1024, fov_deg: float = 40.0,
                  margin: float = 0.1) -> list[Camera]:
    """Cameras looking at the bounding-sphere centre of ``V`` from each unit ``direction`` (from
    the centre towards the camera), at a distance where the bounding sphere fills the view
    minus ``margin`` (fraction of the half-width) for any mesh scale and position."""
    V = np.asarray(V, dtype=np.float64)
    lo, hi = V.min(0), V.max(0)
    center = 0.5 * (lo + hi)
    radius = float(np.linalg.norm(V - center, axis=1).max())
    radius = max(radius, 1e-12)
    half = np.deg2rad(fov_deg) / 2
    dist = radius / np.sin(half) / (1.0 - margin)
    f = 0.5 * resolution / np.tan(half)
    c = (resolution - 1) / 2.0
    cams = []
    for d, name, up in zip(directions, names, ups):
        d = np.asarray(d, dtype=np.float64)
        d = d / np.linalg.norm(d)
        M = look_at(center + dist * d, center, up)
        cams.append(Camera(name, resolution, resolution, f, f, c, c, M))
    return cams


def canonical_views(V, resolution: int = 1024, up=(0.0, 1.0, 0.0), **kw) -> list[Camera]:
    """The paper's 6 canonical views: left, right, front, back, top, bottom.

    ``up`` is the mesh's up axis (default +Y). The front camera sits on the front axis (+Z for a
    Y-up mesh) looking back; left and right sit on -X and +X of the viewer's frame... precisely:
    'left' shows the object's left side seen from the viewer of the front view (camera on
    -right), 'right' the other side; 'top' looks down the up axis, 'bottom' up it.
    """
    up, front, right = _orthonormal_frame(up)
    dirs = [-right, right, front, -front, up, -up]
    ups = [up, up, up, up, -front, front]
    return frame_cameras(V, dirs, list(CANONICAL_NAMES), ups, resolution, **kw)


def fibonacci_views(V, count: int, resolution: int = 1024, up=(0.0, 1.0, 0.0), **kw) -> list[Camera]:
    """``count`` extra views on a Fibonacci sphere around the mesh (CrossLift appendix)."""
    if count <= 0:
        return []
    up_, front, right = _orthonormal_frame(up)
    golden = np.pi * (3.0 - np.sqrt(5.0))
    k = np.arange(count)
    y = 1 - 2 * (k + 0.5) / count
    r = np.sqrt(1 - y**2)
    th = golden * k
    dirs = (r * np.cos(th))[:, None] * right + y[:, None] * up_ + (r * np.sin(th))[:, None] * front
    ups = []
    for d in dirs:
        ups.append(up_ if abs(d @ up_) < 0.99 else front)
    names = [f"fib{i:02d}" for i in range(count)]
    return frame_cameras(V, dirs, names, ups, resolution, **kw)


def save_cameras(path, cameras: list[Camera]) -> None:
    from .fieldio import atomic_write

    with atomic_write(path) as fh:
        json.dump({"convention": __doc__.split("\n\n")[1].strip(), "cameras": [c.to_dict() for c in cameras]},
                  fh, indent=1)


def load_cameras(path) -> list[Camera]:
    path = os.fspath(path)
    if not os.path.exists(path):
        raise InputError(f"cameras file not found: {path}; create it with 'crosslift render'")
    try:
        with open(path) as fh:
            d = json.load(fh)
        return [Camera.from_dict(c) for c in d["cameras"]]
    except (ValueError, KeyError, TypeError) as exc:
        raise InputError(f"cannot read cameras file {path} ({exc}); re-create it with 'crosslift render'") from exc
