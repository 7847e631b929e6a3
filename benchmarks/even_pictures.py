"""Pictures of the two ends of ``--size-uniformity`` for the docs: a mesh's quads coloured by
``log2`` of their area over the median (the colours of ``quads_area.png``), at 0 (the curl
reduction's sizes) and at 1 (the default), from the same field and the same cameras, with the
area CV, p99:p1, mean SJ and irregular vertices of each printed.

    PYTHONPATH=src .venv/bin/python benchmarks/even_pictures.py --mesh spot --quads 2000 \\
        --out docs/images
"""

from __future__ import annotations

import argparse
import os

HERE = os.path.dirname(os.path.abspath(__file__))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--mesh", default="spot", help="a mesh name of benchmarks/quad_quality.py (default spot)")
    ap.add_argument("--quads", type=int, default=2000)
    ap.add_argument("--shares", type=float, nargs="+", default=[0.0, 1.0], metavar="U")
    ap.add_argument("--views", type=int, default=2)
    ap.add_argument("--resolution", type=int, default=384)
    ap.add_argument("--out", default=os.path.join(HERE, "..", "docs", "images"))
    args = ap.parse_args(argv)

    import sys

    sys.path.insert(0, HERE)
    from quad_quality import DEFAULT_MESH_DIR, find_meshes

    from crosslift.evaluate.quality import quad_metrics
    from crosslift.io.images import save_png
    from crosslift.mesh.load import load_mesh
    from crosslift.pipeline import FieldOptions, geometric_field
    from crosslift.quad.count import quads_for_count
    from crosslift.viz.pictures import AREA_SCALE, quad_picture, relative_log_areas

    mesh = load_mesh(find_meshes(DEFAULT_MESH_DIR)[args.mesh])
    # the field of `crosslift run --quads N` (the region cost counted in its quads)
    power = geometric_field(mesh, "geometry", FieldOptions(geometry_region_quads=args.quads)).power
    cmap, lo, hi, label = AREA_SCALE
    print("| --size-uniformity | quads | area CV | p99:p1 | mean SJ | irr |\n|---|---|---|---|---|---|")
    for u in args.shares:
        _, q, _ = quads_for_count(mesh.V, mesh.F, power, args.quads, size_uniformity=u)
        m = quad_metrics(q.Vq, q.Q, mesh.V, mesh.F)
        img = quad_picture(q.Vq, q.Q, views=args.views, face_values=relative_log_areas(q.Vq, q.Q), cmap=cmap, vmin=lo,
                           vmax=hi, resolution=args.resolution, label=label)
        path = os.path.join(args.out, f"even_{args.mesh}_u{u:g}.png")
        save_png(path, img)
        print(f"| {u:g} | {len(q.Q)} | {m.area_cv:.3f} | {m.area_p99_p1:.1f} | {m.sj_mean:.4f} | {m.irregular} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
