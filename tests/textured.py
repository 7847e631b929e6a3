"""Test meshes with attributes: a box with a UV atlas (a seam along every cube edge), a checker
texture, two materials and vertex colours, built in code so the expected values are analytic."""

from __future__ import annotations

import numpy as np

from crosslift.io.images import save_png

# side s of the box: coordinates (a, b) span it, c is fixed at sign; its tile in a 4 x 4 atlas
AXES = [(0, 1, 2, 1), (0, 1, 2, -1), (1, 2, 0, 1), (1, 2, 0, -1), (2, 0, 1, 1), (2, 0, 1, -1)]
TILES = [(1, 1), (3, 1), (0, 1), (2, 1), (1, 2), (1, 0)]
BORDER_Z = 0.5  # the two-material box: material "top" above this height (a grid line for even n), "bottom" below


def atlas_uv(P, s):
    """(k, 2) UV of points ``P`` (k, 3) on side ``s`` of :func:`box`."""
    a, b, _, sign = AXES[s]
    loc = np.stack([(P[:, a] * sign + 1) / 2, (P[:, b] + 1) / 2], -1)
    return (loc + TILES[s]) / 4.0


def side_of(P):
    """(k,) side of :func:`box` of points ``P`` (k, 3) away from the cube edges (quad centres)."""
    k = np.argmax(np.abs(P), 1)
    sg = np.sign(P[np.arange(len(P)), k])
    lut = {(2, 1): 0, (2, -1): 1, (0, 1): 2, (0, -1): 3, (1, 1): 4, (1, -1): 5}
    return np.array([lut[(int(a), int(b))] for a, b in zip(k, sg)], dtype=np.int64)


def box(n=8):
    """The cube [-1, 1]^3 with every side an n x n grid of split squares, outward oriented.

    Returns ``(V, F, uv, side)``: vertices (6 (n+1)^2, 3) (duplicated along the cube edges; the
    mesh repair merges them), triangles (12 n^2, 3), per-corner UVs (12 n^2, 3, 2) of the atlas
    (:func:`atlas_uv`) and the side of every triangle."""
    Vs, Fs, UVs, side = [], [], [], []
    t = np.linspace(-1, 1, n + 1)
    off = 0
    for s, (a, b, c, sign) in enumerate(AXES):
        A, B = np.meshgrid(t, t, indexing="ij")
        P = np.zeros((n + 1, n + 1, 3))
        P[..., a], P[..., b], P[..., c] = A * sign, B, sign
        idx = np.arange((n + 1) ** 2).reshape(n + 1, n + 1)
        q = np.stack([idx[:-1, :-1], idx[1:, :-1], idx[1:, 1:], idx[:-1, 1:]], -1).reshape(-1, 4)
        tri = np.vstack([q[:, [0, 1, 2]], q[:, [0, 2, 3]]])
        Pf = P.reshape(-1, 3)
        UVs.append(atlas_uv(Pf, s)[tri])
        Vs.append(Pf)
        Fs.append(tri + off)
        side += [s] * len(tri)
        off += len(Pf)
    return np.vstack(Vs), np.vstack(Fs), np.vstack(UVs), np.array(side)


def checker(size=256, cells=16):
    """(size, size, 3) uint8 checker texture, each atlas tile its own hue."""
    y, x = np.mgrid[0:size, 0:size]
    on = ((x * cells // size) + (y * cells // size)) % 2 == 0
    img = np.zeros((size, size, 3), np.uint8)
    tile = (x * 4 // size) + 4 * (y * 4 // size)
    img[..., 0] = np.where(on, 230, 40)
    img[..., 1] = (tile * 15).astype(np.uint8)
    img[..., 2] = np.where(on, 40, 200)
    return img


def sample(img, uv):
    """Nearest texel of ``img`` at ``uv`` (k, 2) (v = 1 is the top row)."""
    h, w = img.shape[:2]
    x = np.clip((uv[:, 0] * w).astype(int), 0, w - 1)
    y = np.clip(((1 - uv[:, 1]) * h).astype(int), 0, h - 1)
    return img[y, x]


def write_box_obj(folder, n=8, materials=True, texture=True, colors=False, name="box"):
    """``folder/NAME.obj`` (+ ``NAME.mtl`` and ``checker.png``) of :func:`box`, the triangles above
    :data:`BORDER_Z` in material ``top``, the rest ``bottom`` (both with the checker ``map_Kd``),
    colours ``(x, y, z) / 2 + 1/2`` per vertex when ``colors``. Returns the OBJ path."""
    V, F, uv, _ = box(n)
    top = V[F].mean(1)[:, 2] > BORDER_Z
    lines = [f"mtllib {name}.mtl"] if materials or texture else []
    for p in V:
        color = " {:.9g} {:.9g} {:.9g}".format(*(p / 2 + 0.5)) if colors else ""
        lines.append("v {:.9g} {:.9g} {:.9g}".format(*p) + color)
    lines += ["vt {:.9g} {:.9g}".format(*t) for t in uv.reshape(-1, 2)]
    order = np.r_[np.flatnonzero(~top), np.flatnonzero(top)] if materials else np.arange(len(F))
    current = None
    for f in order:
        if materials and current != top[f]:
            current = top[f]
            lines.append("usemtl " + ("top" if top[f] else "bottom"))
        lines.append("f " + " ".join(f"{F[f, k] + 1}/{3 * f + k + 1}" for k in range(3)))
    path = f"{folder}/{name}.obj"
    with open(path, "w") as fh:
        fh.write("\n".join(lines) + "\n")
    if materials or texture:
        save_png(f"{folder}/checker.png", checker())
        with open(f"{folder}/{name}.mtl", "w") as fh:
            for m in ("bottom", "top"):
                fh.write(f"newmtl {m}\nKd 1 1 1\nmap_Kd checker.png\n")
    return path


def solid_png(path, value=128, mode=None, size=8):
    """A ``size`` x ``size`` grey PNG at ``path`` (with the permission bits ``mode`` when given)."""
    import os

    save_png(path, np.full((size, size, 3), value, np.uint8))
    if mode is not None:
        os.chmod(path, mode)
    return path
