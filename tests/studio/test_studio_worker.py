"""The studio's jobs run in-process (no server, no browser): a prior's guidance as the start of
the drawing, and which priors the page offers."""

from __future__ import annotations

import os
import queue

import numpy as np
import pytest
from studio_helpers import cylinder_obj

from crosslift.io.images import read_image
from crosslift.studio.worker import QueueProgress, prior_job

SECTIONS, RINGS = 24, 8


def quad_reference(path):
    """The cylinder's own layout as a reference polygon mesh: its side quads (each a pair of the
    barber pole's triangles) and the cap triangles."""
    from crosslift.io.polymesh import read_polygon_obj

    V, F = read_polygon_obj(cylinder_obj(str(path) + ".tri.obj", sections=SECTIONS, rings=RINGS))
    n_side = 2 * SECTIONS * RINGS
    a, c = F[: n_side // 2], F[n_side // 2: n_side]  # (a, b, c) and (a, c, d) of each side quad
    quads = np.concatenate([a, c[:, 2:3]], axis=1)
    with open(path, "w") as fh:
        np.savetxt(fh, V, fmt="v %.9g %.9g %.9g")
        np.savetxt(fh, quads + 1, fmt="f %d %d %d %d")
        np.savetxt(fh, F[n_side:] + 1, fmt="f %d %d %d")
    return str(path)


def spec(tmp_path, mesh, prior, **prior_options):

    from crosslift.pipeline import FieldOptions

    return {"out": str(tmp_path / "out"), "mesh": mesh, "texture": None, "prior": prior,
            "field": FieldOptions(resolution=64).to_dict(), "prior_options": prior_options}


@pytest.mark.parametrize("prior", ["texture", "wireframe", "smooth"])
def test_studio_prior_job_writes_a_start_image_per_view(tmp_path, prior):
    mesh = cylinder_obj(tmp_path / "c.obj", sections=SECTIONS, rings=RINGS, textured=prior == "texture")
    opts = {"reference": quad_reference(tmp_path / "ref.obj")} if prior == "wireframe" else {}
    q = queue.Queue()
    res = prior_job(spec(tmp_path, mesh, prior, **opts), QueueProgress(q))
    assert res["views"] == ["left", "right", "front", "back", "top", "bottom"]
    img = read_image(os.path.join(tmp_path, "out", "studio", "priors", prior, "front.png"))
    assert img.shape == (64, 64, 3)
    assert int(img.max()) - int(img.min()) > 80  # lines or stripes, not a blank view
    events = []
    while not q.empty():
        events.append(q.get())
    assert any(e.get("event") == "done" for e in events)
    # the folder is laid out like 'crosslift render' output
    assert os.path.exists(os.path.join(tmp_path, "out", "views", "cameras.json"))


def test_studio_offered_priors_say_why_not(tmp_path):
    from crosslift.cli import build_parser
    from crosslift.cli.studio_cmd import offered_priors
    from crosslift.mesh.load import load_mesh

    mesh = cylinder_obj(tmp_path / "c.obj", sections=SECTIONS, rings=RINGS)
    args = build_parser().parse_args(["studio", mesh])
    priors, options = offered_priors(args, load_mesh(mesh))
    by = {p["name"]: p for p in priors}
    assert by["curvature"]["ready"] and by["smooth"]["ready"]
    assert not by["wireframe"]["ready"] and "--reference" in by["wireframe"]["reason"]
    assert not by["texture"]["ready"] and "texture" in by["texture"]["reason"]
    assert not by["images"]["ready"] and "--images" in by["images"]["reason"]
    args = build_parser().parse_args(["studio", mesh, "--reference", "q.obj", "--dropout", "0.2"])
    priors, options = offered_priors(args, load_mesh(mesh))
    assert options["wireframe"]["reference"] == "q.obj" and options["wireframe"]["dropout"] == 0.2


def test_studio_shell_command_names_changed_view_options(tmp_path):
    from crosslift.cli import build_parser
    from crosslift.cli.studio_cmd import shell_command

    args = build_parser().parse_args(["studio", "m.obj", "--resolution", "256", "--up", "z", "--ransac"])
    cmd = shell_command(args, "/o")
    assert cmd.startswith("crosslift field m.obj -o /o/shell --prior images --images /o/views")
    assert "--resolution 256" in cmd and "--up z" in cmd and cmd.endswith("--ransac")
    assert "--views" not in cmd  # left at its default
