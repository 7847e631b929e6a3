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


def test_studio_promote_swaps_a_finished_solve_in(tmp_path):
    """The staged result replaces the last one whole: its files in, the last one's files that
    it lacks out, the guidance images (the session's own) left as they are."""
    import json

    from crosslift.studio.session import promote

    out, stage = tmp_path / "out", tmp_path / "out" / "studio" / "staging"
    for rel, text in (("quads_broken.obj", "old"), ("field.npz", "old"), ("views/front_guidance.png", "mine"),
                      ("views/front_field.png", "old"), ("notes.txt", "the user's")):
        (out / rel).parent.mkdir(parents=True, exist_ok=True)
        (out / rel).write_text(text)
    for rel in ("quads.obj", "field.npz", "views/front_field.png", "views/front_guidance.png"):
        (stage / rel).parent.mkdir(parents=True, exist_ok=True)
        (stage / rel).write_text("new")
    new = promote(str(stage), str(out))
    assert new == ["field.npz", "quads.obj", "views/front_field.png"]
    assert (out / "quads.obj").read_text() == "new" and (out / "field.npz").read_text() == "new"
    assert not (out / "quads_broken.obj").exists()  # the last result's, not the new one's
    assert (out / "views/front_guidance.png").read_text() == "mine" and (out / "notes.txt").exists()
    assert not stage.exists()
    assert json.loads((out / "studio" / "result.json").read_text()) == new


def test_studio_solve_options_from_the_page():
    from crosslift.errors import InputError
    from crosslift.pipeline import QuadOptions
    from crosslift.studio.worker import solve_options

    spec = {"quad_options": QuadOptions(scale=12.0), "run": {"sharp_edges": None, "resolution": 64}}
    got = solve_options(spec, {"quads": 80, "symmetry": "auto", "adaptive": 0.5, "sharp_edges": 30})
    q = got["quad_options"]
    assert (q.quads, q.scale, q.symmetry, q.adaptive) == (80, None, "auto", 0.5)
    assert got["run"]["sharp_edges"] == 30.0 and spec["run"]["sharp_edges"] is None  # a copy
    assert solve_options(spec, {"quads": None})["quad_options"].scale == 12.0  # the command line's size
    with pytest.raises(InputError, match="adaptive"):
        solve_options(spec, {"adaptive": -1})


def test_studio_help_shows_prior_as_optional():
    import subprocess
    import sys

    r = subprocess.run([sys.executable, "-m", "crosslift", "studio", "--help"], capture_output=True, text=True,
                       timeout=60, check=True)
    text = " ".join(r.stdout.split())
    assert "--prior PRIOR start every view from this prior's guidance (optional" in text
    assert "(required)" not in text
