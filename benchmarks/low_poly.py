"""Low-poly inputs (issue 19's faceted rule on shapes the shared meshes do not have).

Per shape (trimesh primitives at low resolution, and suzanne): the faceted share
(:func:`crosslift.field.sharp_chains.faceted_share`), the creases that guide the field and those
let go where they would pin a whole turn around a vertex
(:func:`crosslift.field.sharp_chains.release_forced_singularities`), and the geometry prior's quads
with the faceted rule (the default) and without it (``FACETED_SHARE`` set out of reach: the rule
as before session 7): quad count, mean / min SJ, IV %, pure quad + manifold without holes.

Usage::

    .venv/bin/python benchmarks/low_poly.py
"""

from __future__ import annotations

import argparse
import os
import sys
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))


def shapes():
    import trimesh

    return {
        "box (12 triangles)": trimesh.creation.box(),
        "prism, 6 sides": trimesh.creation.cylinder(radius=1, height=3, sections=6),
        "prism, 8 sides": trimesh.creation.cylinder(radius=1, height=2, sections=8),
        "cone, 8 sides": trimesh.creation.cone(radius=1, height=2, sections=8),
        "capsule, 8 x 8": trimesh.creation.capsule(height=2, radius=0.6, count=[8, 8]),
        "icosahedron": trimesh.creation.icosahedron(),
        "icosphere, 1 subdivision": trimesh.creation.icosphere(1),
        "torus, 12 x 8": trimesh.creation.torus(2.0, 0.7, 12, 8),
    }


def row(name, mesh, faceted: bool):
    import crosslift.field.sharp_chains as sc
    from crosslift.pipeline import run

    saved = sc.FACETED_SHARE
    if not faceted:
        sc.FACETED_SHARE = np.inf
    try:
        t = time.perf_counter()
        r = run(mesh, prior="geometry", report=False)
        dt = time.perf_counter() - t
    except Exception as exc:  # noqa: BLE001 - a row per failure, the table goes on
        rule = "default" if faceted else "no faceted rule"
        return f"| {name} | {rule} | - | - | - | - | {type(exc).__name__}: {exc} | - |"
    finally:
        sc.FACETED_SHARE = saved
    m, sf = r.metrics, r.field.diagnostics["sharp_features"]
    ok = m["pure_quad"] and m["manifold"] and not m["holes"]
    guides = f"{sf.get('faceted_guides', 0)} ({sf.get('faceted_released', 0)} let go)" if faceted else "-"
    return (f"| {name} | {'default' if faceted else 'no faceted rule'} | {sf.get('faceted_share', 0):.2f} | {guides} | "
            f"{m['quads']} | {m['sj_mean']:.4f} / {m['sj_min']:.3f} | {m['iv_pct']:.2f} | {'yes' if ok else 'no'} | "
            f"{dt:.1f} |")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--no-suzanne", action="store_true", help="leave out ../shared/meshes/suzanne.obj")
    args = ap.parse_args(argv)
    from crosslift.mesh.load import from_arrays

    meshes = {k: from_arrays(np.asarray(t.vertices, np.float64), np.asarray(t.faces, np.int64))
              for k, t in shapes().items()}
    if not args.no_suzanne:
        sys.path.insert(0, HERE)
        from geometry_prior import load

        meshes["suzanne"] = load("suzanne")
    print("| shape | rule | faceted share | guides | quads | mean / min SJ | IV % | pure, manifold, closed | s |")
    print("|---|---|---|---|---|---|---|---|---|")
    for name, mesh in meshes.items():
        for faceted in (True, False):
            print(row(name, mesh, faceted), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
