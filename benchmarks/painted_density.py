"""How faithfully the quads follow a painted density: 4x the quads per area painted on the
vertices above the median height (y), the rest 1x, through the quad stage of ``crosslift run
--density`` (:func:`crosslift.pipeline.mapping.mesh_quads` with ``MapInputs(vertex_density=...)``),
geometry prior, a count asked. Printed per mesh and size uniformity: the quads per area of the
upper part over the lower one (the painted 4 is perfect), with the quads within ``--band`` quad
edges of the median height left out (the density changes over about two quads there), and the
mean SJ.

    PYTHONPATH=src .venv/bin/python benchmarks/painted_density.py --meshes spot bunny cow \\
        --quads 1000 5000 --shares 0 1
"""

from __future__ import annotations

import argparse
import os
import sys

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))


def ratio(q, split: float, band: float, axis: int = 1) -> float:
    """Quads per area above ``split + band`` over those below ``split - band`` (by quad centre)."""
    from crosslift.evaluate.quality import polygon_areas

    area = polygon_areas(q.Vq, q.Q)
    c = q.Vq[np.asarray(q.Q)].mean(1)[:, axis]
    up, low = c > split + band, c < split - band
    return float(np.mean(area[low]) / np.mean(area[up]))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--meshes", nargs="+", default=["spot", "bunny", "cow"])
    ap.add_argument("--quads", type=int, nargs="+", default=[1000, 5000])
    ap.add_argument("--shares", type=float, nargs="+", default=[0.0, 1.0], metavar="U")
    ap.add_argument("--band", type=float, default=2.0, help="quad edges left out either side of the split")
    args = ap.parse_args(argv)

    sys.path.insert(0, HERE)
    from quad_quality import DEFAULT_MESH_DIR, find_meshes

    from crosslift.evaluate.quality import face_scaled_jacobian
    from crosslift.mesh.load import load_mesh
    from crosslift.pipeline import FieldOptions, geometric_field
    from crosslift.pipeline.mapping import MapInputs, mesh_quads
    from crosslift.pipeline.options import QuadOptions
    from crosslift.quad.size import target_edge_length

    paths = find_meshes(DEFAULT_MESH_DIR)
    print("| mesh | quads asked | --size-uniformity | quads | upper / lower quads per area | mean SJ |")
    print("|---|---|---|---|---|---|")
    for name in args.meshes:
        mesh = load_mesh(paths[name])
        split = float(np.median(mesh.V[:, 1]))
        vd = np.where(mesh.V[:, 1] > split, 4.0, 1.0)
        for n in args.quads:
            power = geometric_field(mesh, "geometry", FieldOptions(geometry_region_quads=n)).power
            h = target_edge_length(mesh.V, mesh.F, target_quads=n)
            for u in args.shares:
                _, q = mesh_quads(mesh.V, mesh.F, power, options=QuadOptions(quads=n, size_uniformity=u),
                                  inputs=MapInputs(vertex_density=vd))
                sj = float(np.mean(face_scaled_jacobian(q.Vq, q.Q)))
                print(f"| {name} | {n} | {u:g} | {len(q.Q)} | {ratio(q, split, args.band * h):.2f} | {sj:.4f} |",
                      flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
