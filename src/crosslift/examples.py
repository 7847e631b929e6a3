"""Bundled examples: Spot with its artist quad layout, and a procedural barber pole (a tube with a
spiral stripe texture, the paper's texture-aligned application)."""

from __future__ import annotations

import os

import numpy as np

from .fieldio import atomic_write

__all__ = ["data_path", "spot_paths", "barber_pole", "write_textured_obj"]

DATA = os.path.join(os.path.dirname(__file__), "data")


def data_path(name: str) -> str:
    return os.path.join(DATA, name)


def spot_paths() -> tuple[str, str]:
    """(input triangle mesh, reference quad layout) of Spot."""
    return data_path("spot_remeshed.obj"), data_path("spot_quadrangulated.obj")


def barber_pole(sections: int = 64, rings: int = 40, radius: float = 1.0, height: float = 4.0,
                turns: int = 3, texture_size: int = 512):
    """An open tube with per-vertex UVs and a spiral stripe texture.

    The stripes follow ``turns * u + 2 v = const`` in texture space, a helix on the tube; the
    seam at ``u = 0 / 1`` is invisible because ``turns`` is an integer.

    Returns
    -------
    V (n, 3), F (m, 3), UV (n, 2), texture (s, s, 3) uint8
    """
    th = np.linspace(0, 2 * np.pi, sections + 1)
    z = np.linspace(-height / 2, height / 2, rings + 1)
    T, Z = np.meshgrid(th, z)
    V = np.stack([radius * np.cos(T), radius * np.sin(T), Z], axis=-1).reshape(-1, 3)
    UV = np.stack([T / (2 * np.pi), (Z + height / 2) / height], axis=-1).reshape(-1, 2)
    idx = np.arange((rings + 1) * (sections + 1)).reshape(rings + 1, sections + 1)
    a, b = idx[:-1, :-1].ravel(), idx[:-1, 1:].ravel()
    c, d = idx[1:, 1:].ravel(), idx[1:, :-1].ravel()
    F = np.concatenate([np.stack([a, b, c], 1), np.stack([a, c, d], 1)])
    s = texture_size
    u, v = np.meshgrid((np.arange(s) + 0.5) / s, 1 - (np.arange(s) + 0.5) / s)  # row 0 is v = 1
    stripe = ((turns * u + 2 * v) % 1.0) < 0.5
    tex = np.where(stripe[..., None], np.array([200, 30, 40], np.uint8), np.array([245, 245, 245], np.uint8))
    return V, F, UV, tex.astype(np.uint8)


def write_textured_obj(path: str, V, F, UV, texture) -> str:
    """Write an OBJ with ``vt`` coordinates, an MTL and the texture PNG beside it."""
    from PIL import Image

    stem = os.path.splitext(os.path.basename(path))[0]
    d = os.path.dirname(os.path.abspath(path))
    with atomic_write(os.path.join(d, stem + "_texture.png"), "wb") as fh:
        Image.fromarray(texture).save(fh, format="PNG")
    with atomic_write(os.path.join(d, stem + ".mtl")) as fh:
        fh.write(f"newmtl material0\nKd 1 1 1\nmap_Kd {stem}_texture.png\n")
    with atomic_write(path) as fh:
        fh.write(f"mtllib {stem}.mtl\nusemtl material0\n")
        np.savetxt(fh, V, fmt="v %.9g %.9g %.9g")
        np.savetxt(fh, UV, fmt="vt %.9g %.9g")
        f1 = F + 1
        np.savetxt(fh, np.repeat(f1, 2, axis=1), fmt="f %d/%d %d/%d %d/%d")
    return path
