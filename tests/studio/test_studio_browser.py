"""The studio in a real browser (headless chromium through Playwright): draw helices with the
mouse on a cylinder's side views, solve, check the field against the analytic helix, the 3D
viewer, reload, undo / redo / eraser / clear, cancel, and the token.

Run them alone with ``pytest -m browser`` (or ``-k "studio or browser"``)."""

from __future__ import annotations

import io
import json
import os
import subprocess
import sys
import time
import urllib.request

import numpy as np
import pytest
from studio_helpers import (
    cylinder_obj,
    field_helix_error_deg,
    helix_strokes,
    start_studio,
    stop_studio,
)

# a real chromium drives the page: 2 to 20 s a test
pytestmark = [pytest.mark.browser, pytest.mark.slow]

RES = 256
# a wait on the page: bounded, and long enough for a loaded 2-core machine (the jobs take seconds)
WAIT_MS = 30000


@pytest.fixture(scope="module")
def studio(tmp_path_factory):
    d = tmp_path_factory.mktemp("studio_browser")
    mesh = cylinder_obj(d / "cylinder.obj")
    out = d / "out"
    # the strokes alone: the cap rims, sharp features by default, would hold the faces beside
    # them along the rim, off the helix the test measures
    proc, base, token, _ = start_studio(mesh, out, "--resolution", RES, "--quads", 150, "--sharp-edges", 0)
    yield {"proc": proc, "base": base, "token": token, "out": out, "mesh": mesh, "dir": d}
    stop_studio(proc)


@pytest.fixture(scope="module")
def page(chromium, studio):
    ctx = chromium.new_context(viewport={"width": 1280, "height": 900})
    pg = ctx.new_page()
    errors = []
    pg.on("pageerror", lambda e: errors.append(str(e)))
    # the page runs under its Content-Security-Policy: a refused script, style or request is a bug
    pg.on("console", lambda m: errors.append(m.text) if "Content Security Policy" in m.text else None)
    pg.goto(f"{studio['base']}/?token={studio['token']}")
    pg.wait_for_selector("body[data-ready='1']", timeout=30000)
    pg.uncheck("#auto-solve")  # these tests start their solves themselves
    pg.errors = errors
    yield pg
    ctx.close()


def state(studio) -> dict:
    with urllib.request.urlopen(f"{studio['base']}/api/state?token={studio['token']}") as r:
        return json.load(r)


def wait_job(studio, kind: str, timeout: float = 90.0, after: dict | None = None) -> dict:
    """The finished job's record once no job runs and the last one was ``kind`` (and not the
    record ``after``, the last one before the job was started)."""
    t0 = time.time()
    while time.time() - t0 < timeout:
        s = state(studio)
        if s["job"] is None and s["last_job"] and s["last_job"]["kind"] == kind and s["last_job"] != after:
            return s["last_job"]
        time.sleep(0.3)
    raise AssertionError(f"the {kind} job did not finish in {timeout} s")


def frames(page, n: int = 3):
    """Until the page has drawn ``n`` more animation frames (the 3D viewer renders in them)."""
    page.evaluate("(n) => new Promise((done) => { const step = (k) => k ? requestAnimationFrame(() => step(k - 1))"
                  " : done(); step(n); })", n)


def wait_saved(page):
    """Until the page's pending save reached the server."""
    page.wait_for_function("() => document.body.dataset.dirty === '0'", timeout=WAIT_MS)


def draw(page, view: str, strokes, width: int | None = None):
    """Mouse strokes on ``view``'s canvas; ``strokes`` are lists of (u, v) view pixels."""
    if width is not None:
        page.eval_on_selector("#width", "(e, w) => { e.value = w; e.dispatchEvent(new Event('input')); }", str(width))
    box = page.locator(f"canvas[data-view='{view}']").bounding_box()
    sx, sy = box["width"] / RES, box["height"] / RES
    for st in strokes:
        pts = [(box["x"] + (u + 0.5) * sx, box["y"] + (v + 0.5) * sy) for u, v in st]
        page.mouse.move(*pts[0])
        page.mouse.down()
        for p in pts[1:]:
            page.mouse.move(*p)
        page.mouse.up()


def guidance(studio, view: str) -> np.ndarray:
    """The view's guidance image on disk, once it is that of the strokes (the studio rasterizes
    off the request thread, and a loaded machine may take longer than a request waits)."""
    from crosslift.io.images import read_image

    t0 = time.time()
    while not state(studio).get("guidance_current", True) and time.time() - t0 < 30:
        time.sleep(0.1)
    return read_image(os.path.join(studio["out"], "views", f"{view}_guidance.png"))[..., 0]


def test_browser_studio_helix_strokes_solve_field(page, studio):
    from crosslift.views.cameras import load_cameras

    cams = {c.name: c for c in load_cameras(os.path.join(studio["out"], "views", "cameras.json"))}
    count = 0
    for view in ("left", "right", "front", "back"):
        strokes = helix_strokes(cams[view], spacing=0.5, step_px=12.0)
        draw(page, view, strokes)
        count += len(strokes)
    wait_saved(page)
    with open(os.path.join(studio["out"], "strokes.json")) as fh:
        doc = json.load(fh)
    assert sum(len(ops) for ops in doc["views"].values()) == count
    assert all(op["mode"] == "pen" for op in doc["views"]["front"])
    assert (guidance(studio, "front") < 100).sum() > 500  # dark lines rasterized for the images prior

    page.click("#solve")
    job = wait_job(studio, "solve")
    assert job["state"] == "done", job
    field = os.path.join(studio["out"], "field.npz")
    err = field_helix_error_deg(field)
    assert err <= 5.0, f"mean angle to the helix {err:.2f} deg"

    # the shell reproduces the studio's field from OUT/views
    shell = studio["dir"] / "shell"
    r = subprocess.run([sys.executable, "-m", "crosslift", "field", str(studio["mesh"]), "-o", str(shell), "--prior",
                        "images", "--images", os.path.join(studio["out"], "views"), "--resolution", str(RES),
                        "--sharp-edges", "0", "--quiet"], check=False, capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    a, b = np.load(field), np.load(shell / "field.npz")
    assert np.abs(a["power"] - b["power"]).max() < 1e-9

    # the 3D viewer shows the quads: its canvas is not one colour
    page.wait_for_function("() => document.body.dataset.quads === '1'", timeout=WAIT_MS)
    frames(page)
    from PIL import Image

    shot = np.asarray(Image.open(io.BytesIO(page.locator("#viewer").screenshot())).convert("RGB")).astype(int)
    background = (np.abs(shot - shot[2, 2]).sum(axis=2) < 6).mean()
    assert shot.std() > 10 and background < 0.9, (shot.std(), background)
    assert len(np.unique(shot.reshape(-1, 3), axis=0)) > 50
    # orbit: dragging turns the view
    box = page.locator("#viewer").bounding_box()
    cx, cy = box["x"] + box["width"] / 2, box["y"] + box["height"] / 2
    page.mouse.move(cx, cy)
    page.mouse.down()
    page.mouse.move(cx + 120, cy + 30, steps=5)
    page.mouse.up()
    frames(page)
    turned = np.asarray(Image.open(io.BytesIO(page.locator("#viewer").screenshot())).convert("RGB")).astype(int)
    assert np.abs(turned - shot).sum(axis=2).astype(bool).mean() > 0.02

    # feedback on the views: the kept directions and the field of the run
    page.select_option("#show", "directions")
    src = page.get_attribute("div.view[data-view='front'] img", "src")
    assert "front_directions.png" in src
    page.wait_for_function("() => document.querySelector(\"div.view[data-view='front'] img\").naturalWidth > 0")
    page.select_option("#show", "field")
    assert "front_field.png" in page.get_attribute("div.view[data-view='front'] img", "src")
    page.screenshot(path=os.path.join(studio["out"], "studio_page.png"))
    page.select_option("#show", "render")
    metrics = page.inner_text("#metrics")
    assert "mean SJ" in metrics
    assert page.locator("#downloads a", has_text="quads.obj").count() == 1
    assert not page.errors


def test_browser_studio_reload_keeps_strokes(page, studio):
    with open(os.path.join(studio["out"], "strokes.json")) as fh:
        saved = json.load(fh)
    page.reload()
    page.wait_for_selector("body[data-ready='1']", timeout=30000)
    # the reloaded page draws the stored strokes: ink on the front canvas
    inked = page.evaluate("""() => {
        const c = document.querySelector("canvas[data-view='front']");
        const a = c.getContext('2d').getImageData(0, 0, c.width, c.height).data;
        let n = 0; for (let i = 3; i < a.length; i += 4) if (a[i] > 128) n++;
        return n; }""")
    assert inked > 500
    assert page.evaluate("() => document.getElementById('undo').disabled") is False
    with open(os.path.join(studio["out"], "strokes.json")) as fh:
        assert json.load(fh) == saved


def test_browser_studio_undo_redo_eraser_clear(page, studio):
    plain = guidance(studio, "top").copy()
    assert plain.min() >= 200  # nothing drawn on the top view yet
    line = [[(60.0 + 4 * k, 128.0) for k in range(35)]]
    draw(page, "top", line, width=5)
    wait_saved(page)
    g = guidance(studio, "top")
    assert g[128, 100] == 20 and g[128 + 6, 100] == 200  # the pen's ink, and not beyond its width
    page.click("#tool-erase")
    draw(page, "top", [[(90.0, 128.0), (110.0, 128.0)]], width=9)
    page.click("#tool-pen")
    wait_saved(page)
    g = guidance(studio, "top")
    assert g[128, 100] == 200 and g[128, 70] == 20  # erased in the middle only
    page.click("#undo")
    wait_saved(page)
    assert guidance(studio, "top")[128, 100] == 20
    page.click("#redo")
    wait_saved(page)
    assert guidance(studio, "top")[128, 100] == 200
    page.click("div.view[data-view='top'] button")  # Clear
    wait_saved(page)
    assert np.array_equal(guidance(studio, "top"), plain)
    page.click("#undo")
    wait_saved(page)
    assert guidance(studio, "top")[128, 70] == 20


def test_browser_studio_token_and_traversal(chromium, studio):
    ctx = chromium.new_context()  # no cookie, no token
    try:
        r = ctx.request.get(f"{studio['base']}/api/state")
        assert r.status == 403
        r = ctx.request.get(f"{studio['base']}/files/%2e%2e/%2e%2e/etc/passwd?token={studio['token']}")
        assert r.status == 404
        r = ctx.request.get(f"{studio['base']}/files/views/front_render.png?token={studio['token']}")
        assert r.status == 200 and r.body()[:8] == b"\x89PNG\r\n\x1a\n"
    finally:
        ctx.close()


def test_browser_studio_start_from_prior_keeps_strokes(page, studio):
    """'start from curvature': every view gets the curvature hatching under its strokes, which
    stay on top, on the canvas and in the guidance image; one undo takes it back from all views."""
    before = {v: len(ops) for v, ops in state(studio)["strokes"]["views"].items()}
    drawn = guidance(studio, "top").copy()
    assert drawn[128, 70] == 20  # the pen line of the undo test
    page.select_option("#prior", "curvature")
    page.click("#load-prior")
    job = wait_job(studio, "prior")
    assert job["state"] == "done", job
    page.wait_for_function("() => document.getElementById('undo').disabled === false")
    doc = state(studio)["strokes"]["views"]
    assert all(doc[v][-1] == {"mode": "base", "prior": "curvature", "under": True} and len(doc[v]) == before[v] + 1
               for v in doc)
    base = os.path.join(studio["out"], "studio", "priors", "curvature", "top.png")
    from crosslift.io.images import read_image

    page.wait_for_function("""() => {
        const c = document.querySelector("canvas[data-view='top']");
        const a = c.getContext('2d').getImageData(0, 0, c.width, c.height).data;
        let n = 0; for (let i = 0; i < a.length; i += 4) if (a[i + 3] > 0 && a[i] < 100) n++;
        return n > 300; }""", timeout=WAIT_MS)  # the hatching's dark lines, previewed on the canvas
    ink = page.evaluate("""() => {
        const c = document.querySelector("canvas[data-view='top']");
        return Array.from(c.getContext('2d').getImageData(70, 128, 1, 1).data); }""")
    assert ink[3] > 200 and ink[0] < 60, ink  # the stroke is still drawn over the hatching
    wait_saved(page)
    g, b = guidance(studio, "top"), read_image(base)[..., 0]
    assert g[128, 70] == 20  # the stroke stays on top of the prior
    assert np.array_equal(g[:110], b[:110]) and (b[:110] < 100).sum() > 50  # the prior around it
    page.click("#undo")
    wait_saved(page)
    doc = state(studio)["strokes"]["views"]
    assert {v: len(ops) for v, ops in doc.items()} == before
    assert np.array_equal(guidance(studio, "top"), drawn)


RESULT_FILES = ("quads.obj", "field.npz", "metrics.json", "report.html", "field.rosy", "quads.png")


def result_hashes(out) -> dict:
    import hashlib

    return {n: hashlib.sha256(open(os.path.join(out, n), "rb").read()).hexdigest() for n in RESULT_FILES
            if os.path.exists(os.path.join(out, n))}


def test_browser_studio_cancel_keeps_the_result(page, studio):
    """A cancelled solve leaves the last good result whole, on disk and in the viewer."""
    kept = result_hashes(studio["out"])
    assert set(kept) >= {"quads.obj", "field.npz", "metrics.json", "report.html"}, kept
    page.click("#solve")
    page.wait_for_function("() => !document.getElementById('cancel').disabled", timeout=WAIT_MS)
    t0 = time.time()
    while time.time() - t0 < 30:  # into the field stage, where the old code had removed the result
        s = state(studio)
        if s["job"] and s["job"]["stage"] not in ("starting", "load mesh"):
            break
        time.sleep(0.1)
    before = state(studio)["last_job"]
    page.click("#cancel")
    job = wait_job(studio, "solve", timeout=90, after=before)
    assert job["state"] == "cancelled"
    assert not os.path.exists(f"/proc/{job['pid']}"), "the worker process is still there"
    page.wait_for_function("() => document.getElementById('status-text').textContent.includes('cancelled')",
                           timeout=WAIT_MS)
    assert page.evaluate("() => document.getElementById('solve').disabled") is False
    assert result_hashes(studio["out"]) == kept
    assert not os.path.exists(os.path.join(studio["out"], "studio", "staging"))
    with open(os.path.join(studio["out"], "studio", "last_job.json")) as fh:
        assert json.load(fh)["state"] == "cancelled"
    s = state(studio)
    assert "quads.obj" in s["files"] and s["metrics"] is not None
    assert page.evaluate("() => document.getElementById('viewer-empty').style.display") == "none"
    assert page.locator("#downloads a", has_text="quads.obj").count() == 1


def test_browser_studio_second_tab_sees_the_job(page, studio, chromium):
    """A job started in one tab disables Solve in another, and a refused solve says why."""
    other = page.context.new_page()
    try:
        other.goto(f"{studio['base']}/?token={studio['token']}")
        other.wait_for_selector("body[data-ready='1']", timeout=30000)
        assert "token=" not in other.url  # out of the address bar
        assert other.evaluate("() => document.getElementById('solve').disabled") is False
        before = state(studio)["last_job"]
        page.click("#solve")
        other.wait_for_function("() => document.getElementById('solve').disabled", timeout=WAIT_MS)
        assert other.evaluate("() => document.getElementById('cancel').disabled") is False
        # forced past the disabled button: the server's 409 shows on the page
        other.evaluate("() => { const b = document.getElementById('solve'); b.disabled = false; b.click(); }")
        # the running job's own status says 'running' too: wait for the refusal's error state
        other.wait_for_function("() => document.getElementById('status').classList.contains('error') && "
                                "document.getElementById('status-text').textContent.includes('running')",
                                timeout=WAIT_MS)
        other.click("#cancel")
        job = wait_job(studio, "solve", timeout=90, after=before)
        assert job["state"] == "cancelled"
        page.wait_for_function("() => !document.getElementById('solve').disabled", timeout=WAIT_MS)
    finally:
        other.close()


def test_browser_studio_controls_stale_marker_and_zoom(page, studio):
    """A stroke on a zoomed view lands at the view's own pixels and marks the result stale; the
    quad controls go with Solve, whose result is no longer stale; the 3D camera jumps to a view."""
    # zoom 4x about the centre of the top view, then a short stroke there
    box = page.locator("div.view[data-view='top'] .stage").bounding_box()
    cx, cy = box["x"] + box["width"] / 2, box["y"] + box["height"] / 2
    page.mouse.move(cx, cy)
    for _ in range(4):
        page.mouse.wheel(0, -240)
    page.wait_for_function("() => Number(document.querySelector(\"div.view[data-view='top']\").dataset.zoom) > 3")
    draw(page, "top", [[(120.0, 150.0), (136.0, 150.0)]], width=2)
    wait_saved(page)
    g = guidance(studio, "top")
    assert g[150, 128] < 60 and g[150, 110] > 150  # at the view's pixels, not the screen's
    page.locator("#stale").wait_for(state="visible", timeout=WAIT_MS)
    assert page.evaluate("() => document.body.dataset.stale") == "1"
    page.dblclick("div.view[data-view='top'] .stage")
    assert page.evaluate("() => document.querySelector(\"div.view[data-view='top']\").dataset.zoom") == "1.000"
    # the controls: 60 quads, no symmetry, a little adaptivity, no sharp features
    page.fill("#opt-quads", "60")
    page.select_option("#opt-symmetry", "")
    page.eval_on_selector("#opt-adaptive", "(e) => { e.value = 0.25; e.dispatchEvent(new Event('input')); }")
    page.fill("#opt-sharp", "0")
    before = state(studio)["last_job"]
    page.click("#solve")
    job = wait_job(studio, "solve", after=before)
    assert job["state"] == "done", job
    assert job["options"] == {"quads": 60, "symmetry": None, "adaptive": 0.25, "sharp_edges": 0}
    assert 30 <= state(studio)["metrics"]["faces"] <= 120
    page.wait_for_function("() => document.body.dataset.stale === '0'", timeout=WAIT_MS)
    assert int(page.evaluate("() => document.body.dataset.previews || '0'")) > 0  # the field before the quads
    assert page.locator("#stale").is_hidden()
    # the 3D camera at the front view's camera
    page.click("#cameras button[data-view='front']")
    assert page.evaluate("() => document.body.dataset.camera") == "front"
    assert page.locator("#legend-sj").is_visible() and page.locator("#legend-directions").is_visible()
    assert not page.errors


def test_browser_studio_draw_on_the_3d_surface(page, studio):
    """A stroke drawn on the 3D surface lands in the views that see it, as one undo step."""
    before = {v: len(ops) for v, ops in state(studio)["strokes"]["views"].items()}
    page.click("#cameras button[data-view='front']")
    page.click("#draw3d")
    box = page.locator("#viewer").bounding_box()
    cx, cy = box["x"] + box["width"] / 2, box["y"] + box["height"] / 2
    page.mouse.move(cx - 0.15 * box["width"], cy)
    page.mouse.down()
    for k in range(1, 16):
        page.mouse.move(cx - 0.15 * box["width"] + k * 0.02 * box["width"], cy + k)
    page.mouse.up()
    page.wait_for_function("() => document.getElementById('status-text').textContent.includes('stroke added')",
                           timeout=WAIT_MS)
    page.click("#draw3d")
    after = {v: len(ops) for v, ops in state(studio)["strokes"]["views"].items()}
    grown = [v for v in after if after[v] > before[v]]
    assert "front" in grown and "back" not in grown, (before, after)  # never through the surface
    op = state(studio)["strokes"]["views"]["front"][-1]
    assert op["mode"] == "pen" and len(op["points"]) >= 5
    page.wait_for_function("() => document.getElementById('undo').disabled === false")
    page.click("#undo")
    wait_saved(page)
    assert {v: len(ops) for v, ops in state(studio)["strokes"]["views"].items()} == before
    assert not page.errors


def test_browser_studio_density_brush(page, studio):
    """The density brush paints the 3D surface; the next solve follows the painting."""
    page.select_option("#density-brush", "4")
    box = page.locator("#viewer").bounding_box()
    cx, cy = box["x"] + box["width"] / 2, box["y"] + box["height"] / 2
    page.mouse.move(cx, cy - 20)
    page.mouse.down()
    for k in range(1, 9):
        page.mouse.move(cx, cy - 20 + 5 * k)
    page.mouse.up()
    page.wait_for_function("() => Number(document.body.dataset.density || 0) > 0", timeout=WAIT_MS)
    page.select_option("#density-brush", "")
    assert state(studio)["density"] > 0
    before = state(studio)["last_job"]
    page.click("#solve")
    job = wait_job(studio, "solve", after=before)
    assert job["state"] == "done", job
    with open(os.path.join(studio["out"], "diagnostics.json")) as fh:
        assert json.load(fh)["quad_density"]["painted"] == "array"
    page.click("#density-clear")
    page.wait_for_function("() => document.body.dataset.density === '0'", timeout=WAIT_MS)
    assert not page.errors


def test_browser_studio_solve_as_you_draw_shows_the_field_before_the_quads(page, studio):
    """With "solve as I draw", a stroke alone starts a solve: the field shows (views and 3D)
    before the quads, which show before the job ends; a second stroke while it runs supersedes
    it, and the result is that of the last strokes."""
    page.check("#auto-solve")
    try:
        before = state(studio)["last_job"]
        page.evaluate("() => { for (const k of ['fieldAt', 'quadsAt', 'autoSolveAt']) "
                      "delete document.body.dataset[k]; }")
        draw(page, "front", [[(100.0, 120.0), (150.0, 118.0)]], width=2)
        page.wait_for_function("() => document.body.dataset.fieldAt !== undefined", timeout=WAIT_MS)
        page.wait_for_function("() => document.body.dataset.quadsAt !== undefined", timeout=WAIT_MS)
        field_at, quads_at, asked = page.evaluate("() => [document.body.dataset.fieldAt, document.body.dataset.quadsAt,"
                                                  " document.body.dataset.autoSolveAt].map(Number)")
        assert asked < field_at < quads_at
        job = wait_job(studio, "solve", after=before)
        assert job["state"] == "done", job
        page.wait_for_function("() => document.body.dataset.stale === '0'", timeout=WAIT_MS)
        # two strokes in quick succession: the first one's solve is superseded (or had not started)
        before = state(studio)["last_job"]
        draw(page, "front", [[(100.0, 140.0), (150.0, 138.0)]], width=2)
        wait_saved(page)
        draw(page, "front", [[(100.0, 100.0), (150.0, 98.0)]], width=2)
        wait_saved(page)
        t0 = time.time()
        while time.time() - t0 < 120:
            s = state(studio)
            if s["job"] is None and not s["stale"] and s["last_job"] != before and s["last_job"]["state"] == "done":
                break
            time.sleep(0.3)
        s = state(studio)
        assert s["last_job"]["state"] == "done" and not s["stale"], s["last_job"]
    finally:
        page.uncheck("#auto-solve")
    assert not page.errors


def test_browser_studio_density_painted_on_a_view_raises_the_quads_there(page, studio):
    """4x density painted over the upper half of the front view: the next solve's quads there
    are smaller (more quads per area) than on the lower half, seen by the same view."""
    from crosslift.io.polymesh import read_polygon_obj

    page.click("#tool-density")
    page.select_option("#view-density-factor", "4")
    draw(page, "front", [[(8.0, v), (248.0, v)] for v in np.arange(8.0, 104.0, 12.0)], width=8)
    page.wait_for_function("() => document.body.dataset.densitySaved === '1' && "
                           "Number(document.body.dataset.density || 0) > 0", timeout=WAIT_MS)
    page.click("#tool-pen")
    assert state(studio)["density"] > 0
    page.fill("#opt-quads", "150")
    before = state(studio)["last_job"]
    page.click("#solve")
    job = wait_job(studio, "solve", after=before)
    assert job["state"] == "done", job
    V, Q = read_polygon_obj(os.path.join(studio["out"], "quads.obj"))
    cam = np.asarray(next(v for v in state(studio)["views"] if v["name"] == "front")["camera"]["position"])
    areas, centres = [], []
    for f in Q:
        P = V[list(f)]
        c = P.mean(axis=0)
        areas.append(0.5 * np.linalg.norm(np.cross(P[2] - P[0], P[3] - P[1])))
        centres.append(c)
    areas, centres = np.asarray(areas), np.asarray(centres)
    radial = centres * [1, 0, 1]
    side = np.linalg.norm(radial, axis=1) > 0.9
    toward = np.einsum("ij,ij->i", radial, cam - centres) > 0.5 * np.linalg.norm(cam - centres, axis=1)
    upper = side & toward & (centres[:, 1] > 0.4) & (centres[:, 1] < 1.3)
    lower = side & toward & (centres[:, 1] < -0.4) & (centres[:, 1] > -1.3)
    assert upper.sum() >= 3 and lower.sum() >= 3, (upper.sum(), lower.sum())
    # the quad stage smooths a density over about a quad: at 150 quads on this cylinder a painted
    # 4x gives about 1.5x the quads per area (as --density with the same painting: 0.65 of the
    # area; 0.5 at 600 quads), clearly more than the unpainted half
    assert np.median(areas[upper]) < 0.8 * np.median(areas[lower]), (np.median(areas[upper]), np.median(areas[lower]))
    page.click("#density-clear")
    page.wait_for_function("() => document.body.dataset.density === '0'", timeout=WAIT_MS)
    assert not page.errors
