"""Bundled examples: Spot with its artist quad layout, and a procedural barber pole (a tube with a
spiral stripe texture, the paper's texture-aligned application)."""

from __future__ import annotations

import os

import numpy as np
from scipy.spatial import Delaunay

from crosslift.io.atomic import atomic_write
from crosslift.io.images import save_png

__all__ = ["data_path", "spot_paths", "barber_pole", "write_textured_obj"]

DATA = os.path.join(os.path.dirname(__file__), "data")


def data_path(name: str) -> str:
    return os.path.join(DATA, name)


def spot_paths() -> tuple[str, str]:
    """(input triangle mesh, reference quad layout) of Spot."""
    return data_path("spot_remeshed.obj"), data_path("spot_quadrangulated.obj")


def barber_pole(sections: int = 64, rings: int = 40, radius: float = 1.0, height: float = 4.0,
                turns: int = 3, texture_size: int = 512):
    """A closed, capped cylinder with a spiral stripe texture (the paper's barber pole).

    The side maps to ``v`` in [0, 0.9] of the texture, where the stripes follow
    ``turns * u + 2 v / 0.9 = const`` (a helix; the seam at ``u = 0 / 1`` is invisible because
    ``turns`` is an integer); the caps map to a plain white band at the top of the texture, so
    they carry no pattern. Per-corner UVs keep the seam without duplicating vertices.

    Returns
    -------
    V (n, 3), F (m, 3), UV (m, 3, 2) per corner, texture (s, s, 3) uint8
    """
    th = 2 * np.pi * np.arange(sections) / sections
    z = np.linspace(-height / 2, height / 2, rings + 1)
    T, Z = np.meshgrid(th, z)
    ring = np.stack([radius * np.cos(T), radius * np.sin(T), Z], axis=-1).reshape(-1, 3)
    V = ring
    idx = np.arange((rings + 1) * sections).reshape(rings + 1, sections)
    nxt = np.roll(idx, -1, axis=1)
    a, b = idx[:-1].ravel(), nxt[:-1].ravel()
    c, d = nxt[1:].ravel(), idx[1:].ravel()
    side = np.concatenate([np.stack([a, b, c], 1), np.stack([a, c, d], 1)])
    # side UVs per corner: u = k / sections, with the wrap-around corners at u = 1
    k = np.arange(sections)
    u0 = np.tile(k / sections, rings)
    u1 = np.tile((k + 1) / sections, rings)
    vlo = np.repeat(0.9 * np.arange(rings) / rings, sections)
    vhi = np.repeat(0.9 * np.arange(1, rings + 1) / rings, sections)
    uv_a, uv_b = np.stack([u0, vlo], 1), np.stack([u1, vlo], 1)
    uv_c, uv_d = np.stack([u1, vhi], 1), np.stack([u0, vhi], 1)
    side_uv = np.concatenate([np.stack([uv_a, uv_b, uv_c], 1), np.stack([uv_a, uv_c, uv_d], 1)])
    # caps: Delaunay triangulations of concentric rings (a fan would force the cap's whole
    # +1 index into one centre vertex, which no quad mesh can realise)
    V, caps = _add_cap(V, idx[0], th, radius, -height / 2, flip=True)
    V, caps_top = _add_cap(V, idx[-1], th, radius, height / 2, flip=False)
    caps = np.concatenate([caps, caps_top])
    caps_uv = np.full((len(caps), 3, 2), [0.5, 0.975])
    F = np.concatenate([side, caps])
    UV = np.concatenate([side_uv, caps_uv])
    s = texture_size
    u, v = np.meshgrid((np.arange(s) + 0.5) / s, 1 - (np.arange(s) + 0.5) / s)  # row 0 is v = 1
    stripe = (((turns * u + 2 * v / 0.9) % 1.0) < 0.5) & (v < 0.95)
    tex = np.where(stripe[..., None], np.array([200, 30, 40], np.uint8), np.array([245, 245, 245], np.uint8))
    return V, F, UV, tex.astype(np.uint8)


def _add_cap(V, ring_ids, th, radius, z, flip):

    sections = len(ring_ids)
    n_rings = max(2, int(round(sections / (2 * np.pi))))
    pts = [np.stack([np.cos(th), np.sin(th)], 1) * radius]
    for i in range(n_rings - 1, 0, -1):
        r = radius * i / n_rings
        k = max(6, int(round(sections * i / n_rings)))
        a = 2 * np.pi * (np.arange(k) + 0.5 * (i % 2)) / k
        pts.append(np.stack([np.cos(a), np.sin(a)], 1) * r)
    pts.append(np.zeros((1, 2)))
    P = np.concatenate(pts)
    tri = Delaunay(P).simplices
    ids = np.concatenate([ring_ids, len(V) + np.arange(len(P) - sections)])
    newV = np.concatenate([V, np.column_stack([P[sections:], np.full(len(P) - sections, z)])])
    F = ids[tri]
    # orient: bottom cap faces -z, top cap +z
    e1, e2 = P[tri[:, 1]] - P[tri[:, 0]], P[tri[:, 2]] - P[tri[:, 0]]
    up = e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0] > 0
    wrong = up if flip else ~up
    F[wrong] = F[wrong][:, ::-1]
    return newV, F


def write_textured_obj(path: str, V, F, UV, texture) -> str:
    """Write an OBJ with per-corner ``vt`` coordinates (UV (m, 3, 2)), an MTL and the texture PNG."""
    stem = os.path.splitext(os.path.basename(path))[0]
    d = os.path.dirname(os.path.abspath(path))
    save_png(os.path.join(d, stem + "_texture.png"), np.asarray(texture, dtype=np.uint8))
    with atomic_write(os.path.join(d, stem + ".mtl")) as fh:
        fh.write(f"newmtl material0\nKd 1 1 1\nmap_Kd {stem}_texture.png\n")
    with atomic_write(path) as fh:
        fh.write(f"mtllib {stem}.mtl\nusemtl material0\n")
        np.savetxt(fh, V, fmt="v %.9g %.9g %.9g")
        np.savetxt(fh, np.asarray(UV).reshape(-1, 2), fmt="vt %.9g %.9g")
        t1 = np.arange(1, 3 * len(F) + 1).reshape(-1, 3)
        np.savetxt(fh, np.stack([F + 1, t1], axis=2).reshape(-1, 6), fmt="f %d/%d %d/%d %d/%d")
    return path
