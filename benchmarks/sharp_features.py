"""Sharp features by default (issue 15): which meshes get default sharp-edge constraints, and do
their rims become quad edges.

Per mesh: the edges sharper than 35 degrees, their chains (``crosslift.field.sharp_chains``), the
longest chains with their length in default quad edges and roughness, and what the default keeps;
the share of the bending on creases at least a quad long (``faceted_share``: at 0.5 or more the
mesh is faceted and every edge above 35 degrees guides the field without being held).
With ``--quads``, the geometry prior's quads with the default and with ``--sharp-edges 0``: quad
count, mean / min scaled Jacobian, and the share of the default rims' edge midpoints within
0.05 quad edges of a quad edge (the chord of a curved rim sags by up to about 0.01 quad edges).

Usage::

    .venv/bin/python benchmarks/sharp_features.py                    # CAD and organic meshes
    .venv/bin/python benchmarks/sharp_features.py --meshes fandisk --quads
"""

from __future__ import annotations

import argparse
import os
import sys
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
DEFAULT = ["fandisk", "teapot", "rocker-arm", "screwdriver", "3holes", "bumpy-cube", "bunny", "cow", "homer",
           "fertility", "camelhead", "spot", "suzanne", "horse_quad", "cheburashka", "lilium", "woody", "barber_pole"]


def load(name):
    """The demo's barber pole, else a mesh by name as ``geometry_prior.py`` finds it."""
    if name == "barber_pole":
        from crosslift.examples import barber_pole
        from crosslift.mesh.load import from_arrays

        V, F, _, _ = barber_pole()
        return from_arrays(V, F)
    sys.path.insert(0, HERE)
    from geometry_prior import load as load_named

    return load_named(name)


def rim_distances(q, V, pairs, h):
    """Distance of every rim edge's midpoint to the nearest quad edge, in quad edges."""
    from scipy.spatial import cKDTree

    Q = np.asarray(q.Q)
    e = np.unique(np.sort(np.stack([Q, np.roll(Q, -1, 1)], -1).reshape(-1, 2), 1), axis=0)
    A, B = q.Vq[e[:, 0]], q.Vq[e[:, 1]]
    P = 0.5 * (V[pairs[:, 0]] + V[pairs[:, 1]])
    _, idx = cKDTree(0.5 * (A + B)).query(P, k=min(8, len(e)))
    best = np.full(len(P), np.inf)
    for k in range(idx.shape[1]):
        a, b = A[idx[:, k]], B[idx[:, k]]
        d = b - a
        t = np.clip(np.einsum("ij,ij->i", P - a, d) / np.maximum(np.einsum("ij,ij->i", d, d), 1e-300), 0, 1)
        best = np.minimum(best, np.linalg.norm(P - (a + t[:, None] * d), axis=1))
    return best / h


def chain_table(name, mesh):
    from crosslift.field.sharp_chains import choose_sharp_edges
    from crosslift.quad.size import target_edge_length

    h = target_edge_length(mesh.V, mesh.F)
    c = choose_sharp_edges(mesh.V, mesh.F, None, h)
    n = np.bincount(c.chains.chain, minlength=len(c.chains)) if len(c.chains) else np.zeros(0, int)
    top = np.argsort(-n)[:3]
    longest = ", ".join(f"{n[k]} edges {c.chains.length[k] / h:.1f} h rough {c.chains.roughness[k]:.3f}" for k in top)
    guides = f"{len(c.guides)} guides" if len(c.guides) else "-"
    print(f"| {name} | {len(mesh.F)} | {len(c.chains.edges)} | {len(c.chains)} | {longest or '-'} | "
          f"{int(c.kept.sum())} ({len(c.edges)} edges) | {c.faceted:.2f} | {guides} |", flush=True)
    return c


def quad_rows(name, mesh):
    from crosslift.pipeline import FieldOptions, geometric_field, quad_stages

    auto = geometric_field(mesh, "geometry", FieldOptions())
    if not len(auto.feature_edges):
        return
    unsharp = geometric_field(mesh, "geometry", FieldOptions(sharp_edges=0))
    for label, fr in (("default", auto), ("--sharp-edges 0", unsharp)):
        t = time.perf_counter()
        p, q, m = quad_stages(mesh, fr)
        d = rim_distances(q, mesh.V, auto.feature_edges, p.h)
        print(f"| {name} | {label} | {len(q.Q)} | {m.sj_mean:.4f} / {m.sj_min:.3f} | "
              f"{q.is_manifold and not q.has_holes} "
              f"| {np.mean(d < 0.05):.3f} | {np.median(d):.4f} | {time.perf_counter() - t:.1f} |", flush=True)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--meshes", nargs="+", default=DEFAULT)
    ap.add_argument("--quads", action="store_true", help="also mesh the ones with default features")
    args = ap.parse_args(argv)
    print("| mesh | faces | edges > 35° | chains | longest chains | kept by default | faceted share "
          "| faceted guides |")
    print("|---|---|---|---|---|---|---|---|")
    meshes = {name: load(name) for name in args.meshes}
    found = [name for name, mesh in meshes.items() if len(chain_table(name, mesh).edges)]
    if args.quads and found:
        print("\n| mesh | sharp edges | quads | SJ mean / min | manifold, closed | rims within 0.05 h | median h | s |")
        print("|---|---|---|---|---|---|---|---|")
        for name in found:
            quad_rows(name, meshes[name])
    return 0


if __name__ == "__main__":
    sys.exit(main())
