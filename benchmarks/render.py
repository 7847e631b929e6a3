"""Rendering speed: ray casting and conditioning images of the views.

Target (issue 3): the 6 canonical views at 1024 x 1024 of a ~100k-face mesh in under 5 s on 2
cores. Prints a table; not a test (timings depend on the machine and its load).

    .venv/bin/python benchmarks/render.py [--resolution 1024] [--repeat 3] [--wireframe]

Meshes: Spot loop-subdivided twice (93,696 faces, the ~100k case), the bumpy cube (39,936) and
Spot as shipped (5,856). Times are of the fastest of ``--repeat`` runs: ``build`` the Embree
scene, ``raycast`` the 6 ViewRasters, ``images`` everything else ``render_views`` does (shading
normals, depth, normal, render, textured), ``total`` = scene building + render_views (wall
clock), ``cpu`` the process CPU time of that run (a fairer figure on a loaded machine). With
``--wireframe`` the wireframe prior's 6 guidance images of Spot's artist quads are timed too.
"""

from __future__ import annotations

import argparse
import os
import sys
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
MESHES = os.path.join(HERE, "..", "..", "shared", "meshes")
if not os.path.isdir(MESHES):
    MESHES = "/work/shared/meshes"


def _subdivide(mesh, times):
    import trimesh

    from crosslift.mesh.types import Mesh

    V, F = mesh.V, mesh.F
    for _ in range(times):
        V, F = trimesh.remesh.subdivide(V, F)
    return Mesh(V, F)


class _TimedRaycaster:
    """A Raycaster that adds up the time spent in :meth:`render`."""

    def __init__(self, V, F):
        from crosslift.views.raycast import Raycaster

        self._rc = Raycaster(V, F)
        self.seconds = 0.0

    def render(self, camera):
        t = time.perf_counter()
        r = self._rc.render(camera)
        self.seconds += time.perf_counter() - t
        return r


def _best(fn, repeat):
    best, out = np.inf, None
    for _ in range(repeat):
        t = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t)
    return best, out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--resolution", type=int, default=1024)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--wireframe", action="store_true")
    args = ap.parse_args(argv)

    from crosslift.mesh.load import load_mesh
    from crosslift.views.cameras import canonical_views
    from crosslift.views.render import render_views

    spot = load_mesh(os.path.join(MESHES, "spot", "spot_triangulated.obj"),
                     texture=os.path.join(MESHES, "spot", "spot_texture.png"))
    cases = [("spot x4 subdiv", _subdivide(spot, 2)), ("bumpy-cube", load_mesh(os.path.join(MESHES, "bumpy-cube.obj"))),
             ("spot (textured)", spot)]
    res = args.resolution
    print(f"6 canonical views at {res}x{res}, best of {args.repeat}, {os.cpu_count()} CPUs")
    print(f"{'mesh':<18}{'faces':>8}{'build s':>9}{'raycast s':>11}{'images s':>10}{'total s':>9}{'cpu s':>8}"
          f"{'target':>8}")
    for name, mesh in cases:
        cams = canonical_views(mesh.V, res)
        best = None
        for _ in range(args.repeat):
            c0 = time.process_time()
            t0 = time.perf_counter()
            rc = _TimedRaycaster(mesh.V, mesh.F)
            t1 = time.perf_counter()
            render_views(mesh, cams, raycaster=rc)
            t2 = time.perf_counter()
            row = (t1 - t0, rc.seconds, t2 - t1 - rc.seconds, t2 - t0, time.process_time() - c0)
            best = row if best is None or row[3] < best[3] else best
        tb, tr, ti, tt, tc = best
        ok = "ok" if (mesh.n_faces < 80_000 or tt < 5.0 or res != 1024) else "SLOW"
        print(f"{name:<18}{mesh.n_faces:>8}{tb:>9.2f}{tr:>11.2f}{ti:>10.2f}{tt:>9.2f}{tc:>8.2f}{ok:>8}")
    if args.wireframe:
        from crosslift.priors import get_prior

        m = load_mesh(os.path.join(MESHES, "spot", "spot_remeshed.obj"))
        views = render_views(m, canonical_views(m.V, res))
        prior = get_prior("wireframe", reference=os.path.join(MESHES, "spot", "spot_quadrangulated.obj"))
        tw, _ = _best(lambda: prior.guidance(views), args.repeat)
        print(f"wireframe prior, spot_quadrangulated over spot_remeshed, 6 views: {tw:.2f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
