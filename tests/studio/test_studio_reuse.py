"""A re-solve with other guidance reuses what did not change (crosslift.pipeline.guided.FieldMemo,
the studio worker's Reuse) and gives the field a fresh solve gives; the studio's solve job
announces the field before the quads; the density painted on the views reaches the surface."""

from __future__ import annotations

import os
import queue

import numpy as np
import pytest
from studio_helpers import cylinder_obj, helix_strokes

from crosslift.io.fieldfiles import load_field
from crosslift.io.images import save_png
from crosslift.mesh.load import load_mesh
from crosslift.pipeline import FieldOptions
from crosslift.pipeline import run as run_pipeline
from crosslift.pipeline.guided import FieldMemo
from crosslift.progress import Progress
from crosslift.studio.strokes import (
    density_image,
    rasterize_view,
    validate_density_document,
    view_density_vertices,
)
from crosslift.studio.worker import prepare_views

RES = 64


@pytest.fixture(scope="module")
def drawn(tmp_path_factory):
    """A cylinder, its views rendered into OUT and helix strokes drawn on every view."""
    d = tmp_path_factory.mktemp("reuse")
    mesh_path = cylinder_obj(d / "cylinder.obj", sections=24, rings=8)
    out = d / "out"
    opts = FieldOptions(resolution=RES).validate()
    mesh = load_mesh(mesh_path)
    render = prepare_views(mesh, opts, str(out), Progress(quiet=True))
    strokes = {}
    for v in render.views:
        strokes[v.name] = [{"mode": "pen", "width": 2.0, "points": [list(map(float, p)) for p in s]}
                           for s in helix_strokes(v.raster.camera, spacing=0.5)]
    return {"mesh": mesh_path, "out": out, "render": render, "strokes": strokes}


def draw(drawn, strokes) -> None:
    for v in drawn["render"].views:
        img = rasterize_view(strokes[v.name], v.raster.face_id >= 0)
        save_png(os.path.join(drawn["out"], "views", f"{v.name}_guidance.png"), img)


def field(drawn, stages=None, tag="a"):
    """The field of the guidance now in OUT/views (no quads), solved into its own folder."""
    res = run_pipeline(drawn["mesh"], prior="images", prior_options={"directory": os.path.join(drawn["out"], "views")},
                       out_dir=str(drawn["out"] / f"solve_{tag}"), quad=False, report=False, resolution=RES,
                       sharp_edges=0, stages=stages)
    return res.field


def test_resolve_unchanged_guidance_is_bit_identical_and_reuses_every_view(drawn):
    draw(drawn, drawn["strokes"])
    fresh = field(drawn, tag="fresh")
    memo = FieldMemo()
    first = field(drawn, {"memo": memo}, tag="m1")
    assert memo.hits == 0 and memo.misses > 0
    again = field(drawn, {"memo": memo}, tag="m2")
    # every view's line spacing, directions, back-projection and per-view field came from the memo
    assert memo.misses == 0 and memo.hits == 4 * len(drawn["render"].views)
    for fr in (first, again):
        assert np.array_equal(fr.power, fresh.power)
        assert np.array_equal(fr.face_dirs, fresh.face_dirs)


def test_resolve_after_one_view_changed_matches_a_fresh_solve(drawn):
    memo = FieldMemo()
    draw(drawn, drawn["strokes"])
    field(drawn, {"memo": memo}, tag="c1")
    changed = dict(drawn["strokes"])
    front = drawn["render"].views[[v.name for v in drawn["render"].views].index("front")]
    H, W = front.raster.face_id.shape
    # horizontal rings over the front view's helix: that view's guidance changes, no other's
    changed["front"] = [{"mode": "pen", "width": 2.0, "points": [[0.2 * W, y], [0.8 * W, y]]}
                        for y in np.linspace(0.3 * H, 0.7 * H, 5)]
    draw(drawn, changed)
    reused = field(drawn, {"memo": memo}, tag="c2")
    assert memo.misses == 4 and memo.hits == 4 * (len(drawn["render"].views) - 1)  # only the front view redone
    fresh = field(drawn, tag="c3")
    assert np.allclose(reused.power, fresh.power, atol=1e-9)
    before = load_field(os.path.join(drawn["out"], "solve_c1", "field.npz"))
    assert not np.allclose(before.power, fresh.power, atol=1e-3)  # the stroke did change the field


@pytest.mark.slow  # two solves with quads and pictures: 10 to 20 s on a loaded 2-core machine
def test_solve_job_announces_the_field_before_the_quads(drawn, tmp_path):
    """The studio's solve: the field event (field.npz in staging) comes before the quads
    event, which comes before any picture; the next solve reuses the per-view results."""
    import argparse

    import crosslift.cli as cli
    from crosslift.cli.common import job_kwargs
    from crosslift.cli.options import quad_options
    from crosslift.studio.worker import REUSE, QueueProgress, solve_job

    draw(drawn, drawn["strokes"])
    out = str(drawn["out"])
    args = cli.build_parser().parse_args(["studio", drawn["mesh"], "-o", out, "--resolution", str(RES),
                                          "--quads", "60", "--sharp-edges", "0"])
    run = job_kwargs(argparse.Namespace(**{**vars(args), "prior": "images", "images": os.path.join(out, "views"),
                                           "prior_option": []}))
    spec = {"mesh": drawn["mesh"], "out": out, "run": run, "quad": True, "quad_options": quad_options(args),
            "config": {}}
    order = []
    for _ in range(2):
        q = queue.Queue()
        res = solve_job(spec, QueueProgress(q))
        events = []
        while not q.empty():
            events.append(q.get())
        names = [e.get("event") if e.get("event") in ("field", "views", "quads") else e.get("stage")
                 for e in events if e.get("event") in ("field", "views", "quads", "start")]
        order.append(names)
        assert res["ok"], res
    for names in order:
        assert names.index("field") < names.index("views") < names.index("parameterization and extraction")
        assert names.index("parameterization and extraction") < names.index("quads") < names.index("quad pictures")
        assert names.index("quads") < names.index("field picture")
    assert REUSE.memo.misses == 0  # the second solve of the same strokes reused every view


def test_view_density_back_projects_to_the_faces_seen_there(drawn):
    """4x painted over the top 40 % of the front view: 4 at the vertices seen well inside it,
    1 at those seen well outside it and at every vertex the front camera does not see; a 1x
    stroke over it paints it away."""
    render = drawn["render"]
    rasters = {v.name: v.raster for v in render.views}
    H, W = rasters["front"].face_id.shape
    band = [{"width": 6.0, "factor": 4, "points": [[x, y] for y in np.arange(0.0, 0.4 * H, 3.0)
                                                   for x in (0.0, float(W))]}]
    doc = validate_density_document({"views": {"front": band}}, list(rasters))
    assert doc["views"]["front"][0]["factor"] == 4.0
    mesh = load_mesh(drawn["mesh"])
    d = view_density_vertices({"front": density_image(doc["views"]["front"], (H, W))}, rasters, mesh.F,
                              len(mesh.V))
    V = mesh.V
    cam = rasters["front"].camera
    uv, _ = cam.project(V)
    side = np.hypot(V[:, 0], V[:, 2]) > 0.99
    toward = np.einsum("ij,ij->i", V * [1, 0, 1], cam.position - V) > 0.5 * np.linalg.norm(cam.position - V, axis=1)
    inside = side & toward & (uv[:, 1] < 0.3 * H)
    outside = side & toward & (uv[:, 1] > 0.55 * H)
    assert inside.sum() >= 5 and outside.sum() >= 5
    assert np.allclose(d[inside], 4.0)
    assert np.allclose(d[outside], 1.0)
    away = side & (np.einsum("ij,ij->i", V * [1, 0, 1], cam.position - V) < -0.1)
    assert np.allclose(d[away], 1.0)  # the far side: no camera that painted sees it
    erase = band + [dict(band[0], factor=1)]
    doc = validate_density_document({"views": {"front": erase}}, list(rasters))
    assert view_density_vertices({"front": density_image(doc["views"]["front"], (H, W))}, rasters, mesh.F,
                                 len(mesh.V)) is None


@pytest.mark.parametrize("bad, message", [({"views": {"front": [{"width": 8, "points": [[1, 2]], "factor": 40}]}},
                                           "factor must be in 1/16..16"),
                                          ({"views": {"nowhere": []}}, "unknown view 'nowhere'"),
                                          ({"views": {"front": [{"width": 8, "points": [[1, 2]]}]}},
                                           "factor must be a finite number")])
def test_view_density_document_refused_with_the_reason(bad, message):
    from crosslift.errors import InputError

    with pytest.raises(InputError, match=message):
        validate_density_document(bad, ["front", "back"])


def test_working_mesh_kept_for_the_next_map_of_the_same_surface(drawn, monkeypatch):
    """A working mesh made once (MapInputs.working_cache) serves the next map of the same
    surface and size without simplifying again; another surface gets its own."""
    import crosslift.pipeline.mapping as mapping
    from crosslift.field.power_field import smoothest_field
    from crosslift.pipeline.options import QuadOptions

    made = []
    real = mapping.simplify_mesh
    monkeypatch.setattr(mapping, "simplify_mesh", lambda *a, **k: made.append(1) or real(*a, **k))
    mesh = load_mesh(cylinder_obj(drawn["out"] / "fine.obj", sections=64, rings=24))  # 3.2k triangles
    power = smoothest_field(mesh.V, mesh.F).field
    opts = QuadOptions(quads=40, working_mesh="on")
    cache: dict = {}
    p1, q1 = mapping.mesh_quads(mesh.V, mesh.F, power, options=opts, inputs=mapping.MapInputs(working_cache=cache))
    assert len(made) == 1 and len(cache) == 1
    p2, q2 = mapping.mesh_quads(mesh.V, mesh.F, power, options=opts, inputs=mapping.MapInputs(working_cache=cache))
    assert len(made) == 1  # not simplified again
    assert p1.diagnostics["working_mesh"]["faces"] == p2.diagnostics["working_mesh"]["faces"] < len(mesh.F)
    assert np.array_equal(q1.Vq, q2.Vq) and [list(f) for f in q1.Q] == [list(f) for f in q2.Q]
    V2 = mesh.V * 1.01
    mapping.mesh_quads(V2, mesh.F, power, options=opts, inputs=mapping.MapInputs(working_cache=cache))
    assert len(made) == 2 and len(cache) == 1  # another surface: made, and the only one kept
