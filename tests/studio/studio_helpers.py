"""Shared pieces of the studio tests: a small capped cylinder (axis +Y) with a helix on its side,
and a studio started as a subprocess."""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import time

import numpy as np

URL_LINE = re.compile(r"^studio: (http://127\.0\.0\.1:(\d+))/\?token=([A-Za-z0-9_-]{16,})$")
HELIX_ANGLE = np.deg2rad(30.0)  # the helix climbs 30 degrees over the horizontal circles
RADIUS, HEIGHT = 1.0, 3.0


def cylinder_obj(path, sections=32, rings=12, textured=False) -> str:
    """A closed capped cylinder of radius 1 and height 3 along +Y (the bundled barber pole,
    turned from +Z to +Y), as OBJ (with its stripe texture when ``textured``)."""
    from crosslift.examples import barber_pole, write_textured_obj

    V, F, UV, T = barber_pole(sections=sections, rings=rings, radius=RADIUS, height=HEIGHT, texture_size=128)
    V = np.stack([V[:, 0], V[:, 2], -V[:, 1]], axis=1)  # rotation about x: +Z -> +Y
    if textured:
        return write_textured_obj(str(path), V, F, UV, T)
    with open(path, "w") as fh:
        np.savetxt(fh, V, fmt="v %.9g %.9g %.9g")
        np.savetxt(fh, F + 1, fmt="f %d %d %d")
    return str(path)


def helix_tangent(points) -> np.ndarray:
    """Unit tangent (k, 3) of the helices ``y = y0 + tan(a) * theta`` at points of the side."""
    th = np.arctan2(points[:, 2], points[:, 0])
    t = np.stack([-np.sin(th), np.full(len(th), np.tan(HELIX_ANGLE)), np.cos(th)], axis=1)
    return t / np.linalg.norm(t, axis=1, keepdims=True)


def helix_strokes(camera, spacing=0.3, step_px=3.0, margin=0.15):
    """Pixel polylines (lists of (u, v)) of the helices seen by ``camera``: strands ``spacing``
    apart in height, only where the side faces the camera (not near the contour) and away
    from the caps."""
    p = np.tan(HELIX_ANGLE)
    th = np.linspace(-np.pi, np.pi, 721)
    eye = camera.position
    strokes = []
    for y0 in np.arange(-HEIGHT, HEIGHT, spacing):
        for turn in (-2 * np.pi, 0.0, 2 * np.pi):
            y = y0 + p * (th + turn)
            P = np.stack([RADIUS * np.cos(th), y, RADIUS * np.sin(th)], axis=1)
            n = np.stack([np.cos(th), np.zeros_like(th), np.sin(th)], axis=1)
            to_eye = eye - P
            facing = np.einsum("kd,kd->k", n, to_eye) / np.linalg.norm(to_eye, axis=1)
            ok = (facing > 0.45) & (np.abs(y) < HEIGHT / 2 - margin)
            uv, _ = camera.project(P)
            run = []
            for k in range(len(th)):
                if ok[k]:
                    if not run or np.hypot(*(uv[k] - run[-1])) >= step_px:
                        run.append(uv[k])
                elif run:
                    if len(run) >= 3:
                        strokes.append(run)
                    run = []
            if len(run) >= 3:
                strokes.append(run)
    return strokes


def field_helix_error_deg(field_npz) -> float:
    """Mean 4-RoSy angle in degrees between the field and the helix on the side faces."""
    from crosslift.core.geometry import face_normals
    from crosslift.io.fieldfiles import load_field

    fd = load_field(field_npz)
    n = face_normals(fd.V, fd.F)
    side = np.abs(n[:, 1]) < 0.1
    c = fd.V[fd.F].mean(axis=1)[side]
    d = fd.face_dirs[side]
    t = helix_tangent(c)
    ns = n[side]
    a = np.arctan2(np.einsum("kd,kd->k", t, np.cross(ns, d)), np.einsum("kd,kd->k", t, d))
    err = np.abs((a + np.pi / 4) % (np.pi / 2) - np.pi / 4)
    return float(np.rad2deg(err).mean())


def _default_sigint():
    # a test run started in the background of a non-interactive shell ignores SIGINT, and an
    # ignored signal stays ignored in its children: the studio must see its Ctrl-C as a terminal's
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def start_studio(mesh, out, *extra, timeout=60.0):
    """``crosslift studio MESH -o OUT --no-browser ...`` as a subprocess; returns
    (process, base URL, token, the first stdout line)."""
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    # stderr to a file: a pipe nobody reads could fill and stall the studio
    log = str(out).rstrip("/") + ".stderr.log"
    with open(log, "w") as err:
        proc = subprocess.Popen([sys.executable, "-m", "crosslift", "studio", str(mesh), "-o", str(out),
                                 "--no-browser", *map(str, extra)], stdout=subprocess.PIPE, stderr=err, text=True,
                                env=env, preexec_fn=_default_sigint)
    proc.stderr_path = log
    t0 = time.time()
    line = proc.stdout.readline().rstrip("\n")
    if not line:
        proc.wait(10)
        with open(proc.stderr_path) as fh:
            raise RuntimeError(f"studio did not start ({time.time() - t0:.1f} s): {fh.read()}")
    m = URL_LINE.match(line)
    if m is None:
        proc.kill()
        raise RuntimeError(f"unexpected first line: {line!r}")
    return proc, m.group(1), m.group(3), line


def stop_studio(proc, timeout=10.0) -> int:
    import signal

    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(timeout)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(5)
    proc.stdout.close()
    return proc.returncode
