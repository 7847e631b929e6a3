"""Extrinsic smoothness coarse-to-fine, as Instant Meshes does, against refining the intrinsic field.

Per mesh and prior (smooth: no constraint; geometry: the geometry prior's constraints), the
singular vertices of three fields on the input: the intrinsic solve refined to lower the
extrinsic energy (``FieldOptions(smoothness="extrinsic")``, the shipped option) and a hierarchy
of meshes decimated by 4 down to about ``--coarsest`` faces, solved extrinsically on the
coarsest (from a random field, as Instant Meshes starts, or from the intrinsic solve there) and
carried to each finer level (nearest face, the 3D cross projected into the face) before the
sweeps there. Geometry rows also give the count after the prior's dipole rule. A prototype for
benchmarks/README.md, "Extrinsic smoothness"; not part of the library.

Usage::

    .venv/bin/python benchmarks/extrinsic_hierarchy.py --meshes bunny cow spot
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np
from geometry_prior import load
from scipy.spatial import cKDTree

from crosslift.core.geometry import tangent_basis, to_complex
from crosslift.field.constraints import geometry_constraints
from crosslift.field.extrinsic import ExtrinsicSmoother
from crosslift.field.power_field import PowerFieldSolver
from crosslift.field.singularities import vertex_indices
from crosslift.mesh.simplify import decimate
from crosslift.pipeline import FieldOptions, geometric_field
from crosslift.quad.prepare import cancel_close_dipoles
from crosslift.quad.size import target_edge_length


def world(V, F, power, faces=None):
    """3D representative of the cross of each face (or of ``faces``)."""
    bx, by, _ = tangent_basis(V, F)
    if faces is not None:
        bx, by = bx[faces], by[faces]
    u = np.exp(1j * np.angle(power) / 4)
    return u.real[:, None] * bx + u.imag[:, None] * by


def into(V, F, faces, d):
    """Unit power values of 3D directions ``d`` projected into ``faces``."""
    bx, by, _ = tangent_basis(V, F)
    z = to_complex(d, bx[faces], by[faces])
    return (z / np.maximum(np.abs(z), 1e-300)) ** 4


def hierarchy_field(V, F, cons, start, coarsest, h):
    levels = [(V, F)]
    while len(levels[-1][1]) > 4 * coarsest:
        levels.append(decimate(*levels[-1], len(levels[-1][1]) // 4, compact=True))
    p = None
    for i in range(len(levels) - 1, -1, -1):
        Vl, Fl = levels[i]
        args = (None, None, None)
        if cons is not None:
            centre, d, w = cons
            idx = cKDTree(Vl[Fl].mean(1)).query(centre)[1]
            args = (idx, into(Vl, Fl, idx, d), w)
        if p is None:
            p = (np.exp(1j * np.random.default_rng(0).uniform(-np.pi, np.pi, len(Fl))) if start == "random"
                 else PowerFieldSolver(Vl, Fl).solve(*args).field)
        else:
            Vc, Fc = levels[i + 1]
            near = cKDTree(Vc[Fc].mean(1)).query(Vl[Fl].mean(1))[1]
            p = into(Vl, Fl, np.arange(len(Fl)), world(Vc, Fc, p)[near])
        p = ExtrinsicSmoother(Vl, Fl, normal_length=h).smooth(p, *args, linear_steps=10, sweeps=300).power
    return p, [len(lv[1]) for lv in levels]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--meshes", nargs="+", default=["bunny", "cow", "spot"])
    ap.add_argument("--coarsest", type=int, default=100, help="stop decimating below 4x this many faces")
    args = ap.parse_args(argv)
    print(f"{'mesh':12s} {'prior':9s} {'refined':>9s} {'hier. random':>13s} {'hier. intr.':>12s}  levels")
    for name in args.meshes:
        m = load(name)
        V, F = m.V, m.F
        h = target_edge_length(V, F)
        g = geometry_constraints(V, F, h, align_length=2 * h, solver=PowerFieldSolver(V, F))
        c = g.constraints
        cons = (V[F[c.faces]].mean(1), world(V, F, c.values, c.faces), c.weights)
        for prior in ("smooth", "geometry"):
            t0 = time.perf_counter()
            fr = geometric_field(m, prior, FieldOptions(smoothness="extrinsic"))
            cells = [f"{fr.diagnostics.get('dipoles', {}).get('singularities_before', '')}"
                     f"{'->' if prior == 'geometry' else ''}{int(np.sum(fr.indices != 0))}"]
            for start in ("random", "intrinsic"):
                p, lv = hierarchy_field(V, F, cons if prior == "geometry" else None, start, args.coarsest, h)
                n0 = int(np.sum(vertex_indices(V, F, p) != 0))
                if prior == "geometry":
                    q, _ = cancel_close_dipoles(V, F, p, h, 2.0, rounds=3, protect=g.weight.copy())
                    cells.append(f"{n0}->{int(np.sum(vertex_indices(V, F, q) != 0))}")
                else:
                    cells.append(str(n0))
            print(f"{name:12s} {prior:9s} {cells[0]:>9s} {cells[1]:>13s} {cells[2]:>12s}  {lv} "
                  f"({time.perf_counter() - t0:.1f} s)", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
