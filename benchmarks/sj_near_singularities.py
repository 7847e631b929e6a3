"""Where the low scaled Jacobians are (issue 19: singularities placed so that quads around them stay
near square), with and without the corner-angle step ``crosslift.quad.relax.square_quads``.

Per mesh (the default geometry prior, the default quad scale, as ``quad_quality.py`` runs it) the
quads are grouped by their ring distance (in quad edges, from their nearest vertex) to the nearest
irregular vertex and to the boundary; per group: the count, the mean SJ and the share of the
mesh's SJ deficit ``sum(1 - SJ)``. Also the part of the deficit that comes from non-planar quads
(SJ against the sine of each corner's own angle: a quad bent over a crease of the input loses SJ
however its vertices slide on the surface) and the valence bound: on a plane the ``c`` quads of a
vertex share its angle sum ``A`` (360° inside), so their corners there give at best
``c sin(A / c)`` together (a valence-3 vertex: three quads of SJ 0.866); summed over independent
irregular vertices (no two in one quad), with the vertices' present angle sums, this bounds the
mean SJ any placement of the same quads reaches on a flat mesh (woody) and estimates it elsewhere.

Usage::

    .venv/bin/python benchmarks/sj_near_singularities.py --meshes suzanne woody
"""

from __future__ import annotations

import argparse
import os
import sys

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))


def load(name, mesh_dir):
    """A shared mesh by name, repaired (suzanne's edge on three faces left as it is, as
    ``quad_quality.py`` does)."""
    sys.path.insert(0, HERE)
    from quad_quality import find_meshes

    from crosslift.mesh.load import load_mesh

    path = find_meshes(mesh_dir)[name]
    try:
        return load_mesh(path)
    except Exception:  # noqa: BLE001 - the validator refuses it; the benchmark still runs it
        return load_mesh(path, repair=False)


def ring_distance(Q, k, sources):
    """(q,) ring distance of every quad to the vertices ``sources`` (99 where there are none)."""
    from scipy.sparse.csgraph import dijkstra

    from crosslift.quad.relax import edge_adjacency

    if not np.any(sources):
        return np.full(len(Q), 99)
    d = dijkstra(edge_adjacency(Q, k), unweighted=True, indices=np.flatnonzero(sources), min_only=True)
    return d[Q].min(1)


def corner_angles(Vq, Q):
    """(q, 4) corner angles in radians and (q, 4) their sines (the SJ of a planar quad)."""
    P = Vq[Q]
    a = np.roll(P, -1, axis=1) - P
    b = np.roll(P, 1, axis=1) - P
    cos = np.einsum("qcd,qcd->qc", a, b) / np.maximum(np.linalg.norm(a, axis=2) * np.linalg.norm(b, axis=2), 1e-300)
    ang = np.arccos(np.clip(cos, -1, 1))
    return ang, np.sin(ang)


def valence_bound(Vq, Q, irregular):
    """Upper bound of the SJ sum from the angle sums at independent irregular vertices."""
    k = len(Vq)
    ang, _ = corner_angles(Vq, Q)
    total = np.bincount(Q.ravel(), weights=ang.ravel(), minlength=k)
    count = np.bincount(Q.ravel(), minlength=k)
    # the corners at a vertex share its angle sum; equal shares maximize the sum of their sines
    best = count * np.sin(np.clip(total / np.maximum(count, 1), 0.0, np.pi))
    loss = np.where(irregular, count - best, 0.0)
    taken = np.zeros(len(Q), dtype=bool)
    lost = 0.0
    for v in np.argsort(-loss):
        if loss[v] <= 1e-12:
            break
        mine = np.any(Q == v, axis=1)
        if not np.any(taken & mine):
            taken |= mine
            lost += loss[v]
    return len(Q) - lost


def table(name, Vq, Q, label):
    from crosslift.core.topology import vertex_valences
    from crosslift.evaluate.quality import face_scaled_jacobian, irregular_vertices

    k = len(Vq)
    sj = face_scaled_jacobian(Vq, Q)
    _, sines = corner_angles(Vq, Q)
    planar = sines.min(1)
    deficit = np.sum(1 - sj)
    irr = irregular_vertices(Q, k)
    _, boundary, _ = vertex_valences(Q, k)
    bound = valence_bound(Vq, Q, irr) / len(Q)
    print(f"| {name} | {label} | {len(Q)} | {sj.mean():.4f} | {bound:.4f} | "
          f"{max(np.sum(planar - sj), 0.0) / max(deficit, 1e-12) * 100:.0f} % |", end="")
    for dist in (ring_distance(Q, k, irr), ring_distance(Q, k, boundary)):
        cells = []
        for r in (0, 1, 2, 3):
            m = dist == r if r < 3 else (dist >= 3) & (dist < 99)
            cells.append(f"{sj[m].mean():.3f} ({np.sum(1 - sj[m]) / deficit * 100:.0f} %)" if np.any(m) else "-")
        print(" " + " / ".join(cells) + " |", end="")
    print(flush=True)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--meshes", nargs="+", default=["suzanne", "woody", "cow", "spot"])
    ap.add_argument("--mesh-dir", default=os.path.join(HERE, "..", "..", "shared", "meshes"))
    ap.add_argument("--scale", type=float, default=16.0)
    args = ap.parse_args(argv)

    from crosslift.pipeline import FieldOptions, geometric_field
    from crosslift.quad.extract import extract_quads
    from crosslift.quad.seamless import parameterize

    print("| mesh | step | quads | mean SJ | valence bound | non-planar share | by rings to irregular: "
          "0 / 1 / 2 / 3+ (share of deficit) | by rings to boundary: 0 / 1 / 2 / 3+ |")
    print("|---|---|---|---|---|---|---|---|")
    for name in args.meshes:
        mesh = load(name, args.mesh_dir)
        power = geometric_field(mesh, "geometry", FieldOptions()).power
        param = parameterize(mesh.V, mesh.F, power, scale=args.scale)
        for label, sweeps in (("without", 0), ("with", None)):
            q = extract_quads(param) if sweeps is None else extract_quads(param, square_sweeps=sweeps)
            table(name, q.Vq, np.asarray(q.Q), label)
    return 0


if __name__ == "__main__":
    sys.exit(main())
