"""The texture-aligned barber pole (issue 26): helical stripes meeting the two held cap rims at
about 44 degrees, with the rim transitions (``crosslift.field.transitions``, the default) and
without (``--no-rim-transitions``).

Per run: quads, mean scaled Jacobian (the min corner SJ of each quad), the share of quads below
0.9, the length of the rims on quad edges against the rims' own (1.000: closed quad-edge loops),
the irregular vertices and the seconds of the whole run (texture prior, ``--up z``, the demo's
512 px renders).

Usage::

    .venv/bin/python benchmarks/texture_rims.py
    .venv/bin/python benchmarks/texture_rims.py --turns 2       # stripes at 32 degrees
    .venv/bin/python benchmarks/texture_rims.py --quads 5000
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import os
import tempfile
import time

import numpy as np

from crosslift.cli import main
from crosslift.evaluate.quality import face_scaled_jacobian
from crosslift.examples import barber_pole, write_textured_obj
from crosslift.io.polymesh import read_polygon_mesh


def rim_share(Vq, Q, sections: int, height: float = 4.0) -> float:
    """Length of quad edges on the two rim polygons over the polygons' length."""
    rim = (np.abs(np.abs(Vq[:, 2]) - height / 2) < 1e-6) & \
        (np.hypot(Vq[:, 0], Vq[:, 1]) > np.cos(np.pi / sections) - 1e-6)
    e = np.unique(np.sort(np.stack([Q, np.roll(Q, -1, 1)], -1).reshape(-1, 2), 1), axis=0)
    e = e[rim[e].all(1)]
    rims = 2 * 2 * sections * np.sin(np.pi / sections)
    return float(np.linalg.norm(Vq[e[:, 0]] - Vq[e[:, 1]], axis=1).sum() / rims)


def main_(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sections", type=int, default=64)
    ap.add_argument("--rings", type=int, default=40)
    ap.add_argument("--turns", type=int, default=3)
    ap.add_argument("--resolution", type=int, default=512)
    ap.add_argument("--quads", type=int, default=None, help="--quads N for both runs (default: the default size)")
    args = ap.parse_args(argv)
    args.extra = [] if args.quads is None else ["--quads", str(args.quads)]
    with tempfile.TemporaryDirectory() as tmp:
        pole = write_textured_obj(os.path.join(tmp, "pole.obj"),
                                  *barber_pole(sections=args.sections, rings=args.rings, turns=args.turns))
        print("| run | quads | SJ mean | SJ < 0.9 | rims on quad edges | irregular | s |")
        print("|---|---|---|---|---|---|---|")
        for name, extra in (("default", []), ("--no-rim-transitions", ["--no-rim-transitions"])):
            out = os.path.join(tmp, name.strip("-"))
            t0 = time.perf_counter()
            with contextlib.redirect_stdout(io.StringIO()):
                rc = main(["run", pole, "-o", out, "--prior", "texture", "--up", "z", "--resolution",
                           str(args.resolution), "--picture-resolution", "64", "--quiet", *extra, *args.extra])
            dt = time.perf_counter() - t0
            if rc != 0:
                print(f"| {name} | failed ({rc}) | | | | | {dt:.1f} |")
                continue
            Vq, faces = read_polygon_mesh(os.path.join(out, "quads.obj"))
            Q = np.asarray(faces)
            sj = face_scaled_jacobian(Vq, Q)
            met = json.load(open(os.path.join(out, "metrics.json")))
            print(f"| {name} | {len(Q)} | {sj.mean():.4f} | {np.mean(sj < 0.9):.3f} | "
                  f"{rim_share(Vq, Q, args.sections):.3f} | {met['irregular']} | {dt:.1f} |")


if __name__ == "__main__":
    main_()
