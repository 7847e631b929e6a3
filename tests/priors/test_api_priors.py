"""The image-API priors (gemini, openai) against a stub HTTP server on the loopback address.

The stub speaks the providers' wire format (Gemini ``generateContent`` with inline image parts;
OpenAI ``/v1/images/edits`` multipart in, ``b64_json`` out); the official client libraries are
pointed at it. It answers each request with the inverse of the first input image (the render),
enlarged 2x, so every answer can be traced back to the view it belongs to.
"""

from __future__ import annotations

import base64
import io
import json
import sys
import threading
import time
from email.parser import BytesParser
from email.policy import default as email_policy
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer

import numpy as np
import pytest
from PIL import Image

pytest.importorskip("google.genai")
pytest.importorskip("openai")

from crosslift.errors import DependencyError, ImageError, InputError
from crosslift.priors import get_prior
from crosslift.priors.api_common import fit_answer, pad_to_aspect
from crosslift.priors.prompts import API_PROMPT, GRID_PROMPT
from crosslift.views.cameras import CANONICAL_NAMES
from crosslift.views.grid import compose_grid
from crosslift.views.render import ViewInputs


def _png(img):
    buf = io.BytesIO()
    Image.fromarray(np.asarray(img, np.uint8)).save(buf, format="PNG")
    return buf.getvalue()


def _unpng(data):
    with Image.open(io.BytesIO(data)) as im:
        return np.asarray(im.convert("RGB"))


def _b64(text):
    """Decode base64 as the Gemini API does: standard or URL-safe alphabet, padding optional."""
    t = text.replace("-", "+").replace("_", "/")
    return base64.b64decode(t + "=" * (-len(t) % 4))


def _answer_image(first_input, size=None):
    """255 - input, enlarged 2x (nearest), or resized to ``size`` (w, h)."""
    inv = 255 - first_input
    big = np.repeat(np.repeat(inv, 2, axis=0), 2, axis=1)
    if size is not None:
        big = np.asarray(Image.fromarray(big).resize(size, Image.NEAREST))
    return big


class Stub:
    """Loopback HTTP server: records every request; answers from ``script`` first, then normally."""

    def __init__(self):
        self.requests: list[dict] = []
        self.script: list[tuple[int, dict]] = []
        self.answer_size = None  # (w, h) to answer with another size
        self.delay = 0.0  # seconds before answering
        stub = self

        class Handler(BaseHTTPRequestHandler):
            def do_POST(self):  # the http.server API
                body = self.rfile.read(int(self.headers.get("Content-Length", 0)))
                req = {"path": self.path, "headers": {k.lower(): v for k, v in self.headers.items()}}
                ctype = self.headers.get("Content-Type", "")
                if ctype.startswith("multipart/form-data"):
                    req["form"] = stub._parse_form(ctype, body)
                else:
                    req["json"] = json.loads(body or b"{}")
                stub.requests.append(req)
                # the answer is chosen on arrival, so a late (timed-out) one cannot take another test's
                if stub.script:
                    status, payload = stub.script.pop(0)
                else:
                    status, payload = 200, stub._answer(req)
                if stub.delay:
                    time.sleep(stub.delay)
                data = json.dumps(payload).encode()
                try:
                    self.send_response(status)
                    self.send_header("Content-Type", "application/json")
                    self.send_header("Content-Length", str(len(data)))
                    self.end_headers()
                    self.wfile.write(data)
                except (BrokenPipeError, ConnectionResetError):
                    pass  # the client gave up (timeout test)

            def log_message(self, *args):
                pass

        self.server = ThreadingHTTPServer(("127.0.0.1", 0), Handler)
        self.url = f"http://127.0.0.1:{self.server.server_address[1]}"
        self.thread = threading.Thread(target=self.server.serve_forever, daemon=True)
        self.thread.start()

    @staticmethod
    def _parse_form(ctype, body):
        msg = BytesParser(policy=email_policy).parsebytes(
            b"Content-Type: " + ctype.encode() + b"\r\nMIME-Version: 1.0\r\n\r\n" + body)
        fields, files = {}, []
        for part in msg.iter_parts():
            name = part.get_param("name", header="content-disposition")
            if part.get_filename():
                files.append((name, part.get_filename(), part.get_payload(decode=True)))
            else:
                fields[name] = part.get_payload(decode=True).decode()
        return {"fields": fields, "files": files}

    def _answer(self, req):
        if "json" in req:  # Gemini generateContent
            parts = req["json"]["contents"][0]["parts"]
            first = next(p for p in parts if "inlineData" in p or "inline_data" in p)
            blob = first.get("inlineData") or first.get("inline_data")
            img = _answer_image(_unpng(_b64(blob["data"])), self.answer_size)
            return {"candidates": [{"content": {"role": "model", "parts": [
                {"text": "here it is"},
                {"inlineData": {"mimeType": "image/png", "data": base64.b64encode(_png(img)).decode()}}]}}]}
        img = _answer_image(_unpng(req["form"]["files"][0][2]), self.answer_size)
        return {"created": 0, "data": [{"b64_json": base64.b64encode(_png(img)).decode()}]}

    def close(self):
        self.server.shutdown()
        self.server.server_close()


@pytest.fixture(scope="module")
def server():
    s = Stub()
    yield s
    s.close()


@pytest.fixture
def stub(server, monkeypatch):
    server.requests.clear()
    server.script.clear()
    server.answer_size = None
    server.delay = 0.0
    for env in ("GOOGLE_API_KEY", "CROSSLIFT_GEMINI_BASE_URL", "GOOGLE_GEMINI_BASE_URL",
                "CROSSLIFT_OPENAI_BASE_URL", "OPENAI_BASE_URL", "GOOGLE_GENAI_USE_VERTEXAI"):
        monkeypatch.delenv(env, raising=False)
    monkeypatch.setenv("GEMINI_API_KEY", "gemini-test-key")
    monkeypatch.setenv("OPENAI_API_KEY", "openai-test-key")
    return server


def make_views(shape=(16, 16), names=CANONICAL_NAMES, seed=2):
    rng = np.random.default_rng(seed)
    H, W = shape
    return [ViewInputs(name=n, camera=None, raster=None,
                       depth=rng.integers(0, 256, (H, W), dtype=np.uint8),
                       normal=rng.integers(0, 256, (H, W, 3), dtype=np.uint8),
                       render=rng.integers(0, 256, (H, W, 3), dtype=np.uint8)) for n in names]


def gemini(stub, **kw):
    return get_prior("gemini", **{"base_url": stub.url, "retries": 2, "backoff": 0.01, "timeout": 10, **kw})


def openai_prior(stub, **kw):
    return get_prior("openai", **{"base_url": stub.url + "/v1", "retries": 2, "backoff": 0.01, "timeout": 10,
                                  **kw})


def _gemini_parts(req):
    parts = req["json"]["contents"][0]["parts"]
    imgs = [_unpng(_b64((p.get("inlineData") or p.get("inline_data"))["data"]))
            for p in parts if "inlineData" in p or "inline_data" in p]
    text = [p["text"] for p in parts if "text" in p]
    return imgs, text


def _rgb(depth):
    return np.repeat(depth[:, :, None], 3, axis=2)


# --- helpers -----------------------------------------------------------------------------------------
def test_pad_to_aspect_and_fit_answer():
    img = np.arange(12 * 16 * 3, dtype=np.uint8).reshape(12, 16, 3)
    padded, (top, left, h, w) = pad_to_aspect(img, 1.5)
    assert padded.shape == (12, 18, 3) and (top, left, h, w) == (0, 1, 12, 16)
    np.testing.assert_array_equal(padded[top:top + h, left:left + w], img)
    assert (padded[:, 0] == img[0, 0]).all() and (padded[:, -1] == img[0, 0]).all()
    tall, box = pad_to_aspect(img, 2 / 3)
    assert tall.shape == (24, 16, 3) and box == (6, 0, 12, 16)
    assert pad_to_aspect(img, 16 / 12)[0] is img
    big = np.repeat(np.repeat(img, 2, axis=0), 2, axis=1)
    np.testing.assert_array_equal(fit_answer(big, (12, 16), "X"), img)  # 2x nearest -> area back
    with pytest.raises(ImageError, match="aspect ratio"):
        fit_answer(big[:, :20], (12, 16), "X")
    with pytest.warns(RuntimeWarning, match="resized"):
        assert fit_answer(big[:, :31], (12, 16), "X").shape == (12, 16, 3)


# --- gemini --------------------------------------------------------------------------------------------
def test_gemini_sends_render_depth_normal_and_the_paper_prompt(stub):
    views = make_views()[:2]
    g = gemini(stub, seed=7).guidance(views)
    assert len(stub.requests) == 2
    for i, (req, v) in enumerate(zip(stub.requests, views)):
        assert req["path"].endswith("/models/gemini-3-pro-image-preview:generateContent")
        assert req["headers"]["x-goog-api-key"] == "gemini-test-key"
        imgs, text = _gemini_parts(req)
        assert len(imgs) == 3 and text == [API_PROMPT]
        np.testing.assert_array_equal(imgs[0], v.render)
        np.testing.assert_array_equal(imgs[1], _rgb(v.depth))
        np.testing.assert_array_equal(imgs[2], v.normal)
        cfg = req["json"]["generationConfig"]
        assert cfg["seed"] == 7 + i and cfg["imageConfig"]["aspectRatio"] == "1:1"
        assert "IMAGE" in cfg["responseModalities"]
    assert g.view == [0, 1]
    for img, v in zip(g.images, views):
        np.testing.assert_array_equal(img, 255 - v.render)
    assert g.record["prompt"] == API_PROMPT and "gemini-test-key" not in json.dumps(g.record)


def test_gemini_grid_mode_sends_three_grids_and_splits_the_answer(stub):
    views = make_views()
    views = [views[i] for i in (3, 0, 5, 1, 4, 2)]  # any order: matched by name
    g = gemini(stub, grid=True, samples=2).guidance(views)
    assert len(stub.requests) == 2  # one request per sample for all six views
    imgs, text = _gemini_parts(stub.requests[0])
    assert text == [GRID_PROMPT]
    assert "Each input image is a 3x2 grid containing 6 views of a 3D object." in GRID_PROMPT
    assert "TEXTURE ALL 6 VIEWS - NO EXCEPTIONS:" in GRID_PROMPT and "VISUAL CONSISTENCY:" in GRID_PROMPT
    by_name = {v.name: v for v in views}
    np.testing.assert_array_equal(imgs[0], compose_grid({n: by_name[n].render for n in CANONICAL_NAMES}))
    np.testing.assert_array_equal(imgs[1], compose_grid({n: _rgb(by_name[n].depth) for n in CANONICAL_NAMES}))
    assert imgs[0].shape == (48, 32, 3)
    assert stub.requests[0]["json"]["generationConfig"]["imageConfig"]["aspectRatio"] == "2:3"
    assert g.view == [0, 0, 1, 1, 2, 2, 3, 3, 4, 4, 5, 5]
    for img, i in zip(g.images, g.view):
        np.testing.assert_array_equal(img, 255 - views[i].render)
    with pytest.raises(InputError, match="6 canonical views"):
        gemini(stub, grid=True).guidance(views[:5])


def test_gemini_retries_on_5xx_and_429(stub):
    err = {"error": {"code": 503, "message": "overloaded", "status": "UNAVAILABLE"}}
    stub.script = [(503, err), (429, {"error": {"code": 429, "message": "slow down"}})]
    g = gemini(stub).guidance(make_views()[:1])
    assert len(stub.requests) == 3 and len(g.images) == 1
    stub.requests.clear()
    stub.script = [(500, {"error": {"code": 500, "message": "boom"}})] * 3
    with pytest.raises(DependencyError, match=r"Gemini failed 3 times \(HTTP 500"):
        gemini(stub).guidance(make_views()[:1])
    assert len(stub.requests) == 3


@pytest.mark.parametrize("provider", ["Gemini", "OpenAI"])
def test_timeouts_count_as_failed_tries(stub, provider):
    stub.delay = 1.0
    make = gemini if provider == "Gemini" else openai_prior
    with pytest.raises(DependencyError, match=rf"{provider} failed 2 times \(no connection: .*[Tt]imeout"):
        make(stub, timeout=0.2, retries=1).guidance(make_views()[:1])
    assert len(stub.requests) == 2


def test_gemini_refusals_are_one_line(stub):
    stub.script = [(401, {"error": {"code": 401, "message": "API key not valid.", "status": "UNAUTHENTICATED"}})]
    with pytest.raises(DependencyError) as err:
        gemini(stub).guidance(make_views()[:1])
    msg = str(err.value)
    assert msg.startswith("Gemini refused the request: HTTP 401") and "GEMINI_API_KEY" in msg and "\n" not in msg
    assert len(stub.requests) == 1  # not retried
    stub.script = [(400, {"error": {"code": 400, "message": "bad image", "status": "INVALID_ARGUMENT"}})]
    with pytest.raises(InputError, match=r"Gemini refused the request: HTTP 400 \(bad image\)"):
        gemini(stub).guidance(make_views()[:1])
    stub.script = [(200, {"candidates": [{"content": {"role": "model", "parts": [{"text": "I cannot"}]}}]})]
    with pytest.raises(ImageError, match="without an image: I cannot"):
        gemini(stub).guidance(make_views()[:1])


def test_missing_key_names_the_variable(stub, monkeypatch):
    monkeypatch.delenv("GEMINI_API_KEY")
    monkeypatch.delenv("OPENAI_API_KEY")
    with pytest.raises(DependencyError, match="set GEMINI_API_KEY or GOOGLE_API_KEY"):
        gemini(stub).guidance(make_views()[:1])
    with pytest.raises(DependencyError, match="set OPENAI_API_KEY"):
        openai_prior(stub).guidance(make_views()[:1])
    assert stub.requests == []
    monkeypatch.setenv("GOOGLE_API_KEY", "other-key")
    gemini(stub).guidance(make_views()[:1])
    assert stub.requests[0]["headers"]["x-goog-api-key"] == "other-key"


def test_answer_of_another_size(stub):
    stub.answer_size = (40, 20)  # 2:1 for a square view
    with pytest.raises(ImageError, match="40x20 image for a 16x16 request"):
        gemini(stub).guidance(make_views()[:1])
    stub.answer_size = (32, 31)
    with pytest.warns(RuntimeWarning, match="resized"):
        g = gemini(stub).guidance(make_views()[:1])
    assert g.images[0].shape == (16, 16, 3)


def test_api_cache_sends_no_second_request(stub, tmp_path):
    views = make_views()[:2]
    g = gemini(stub, samples=2).guidance(views, out_dir=tmp_path)
    assert len(stub.requests) == 4
    rec = json.loads((tmp_path / "guidance" / "record.json").read_text())
    assert rec["prior"] == "gemini" and rec["models"]["model"] == "gemini-3-pro-image-preview"
    assert rec["seeds"] == [[0, 1000], [1, 1001]]
    assert sorted(p.name for p in (tmp_path / "guidance").glob("*.png")) == [
        "left_s0.png", "left_s1.png", "right_s0.png", "right_s1.png"]
    again = gemini(stub, samples=2).guidance(views, out_dir=tmp_path)
    assert len(stub.requests) == 4
    for a, b in zip(g.images, again.images):
        np.testing.assert_array_equal(a, b)
    # a missing image or a broken record is a cache miss: generated again
    (tmp_path / "guidance" / "right_s1.png").unlink()
    gemini(stub, samples=2).guidance(views, out_dir=tmp_path)
    assert len(stub.requests) == 8 and (tmp_path / "guidance" / "right_s1.png").exists()
    (tmp_path / "guidance" / "record.json").write_text("{not json")
    gemini(stub, samples=2).guidance(views, out_dir=tmp_path)
    assert len(stub.requests) == 12
    openai_prior(stub).guidance(views, out_dir=tmp_path)  # another prior: generated again
    assert len(stub.requests) == 14
    assert sorted(p.name for p in (tmp_path / "guidance").glob("*.png")) == ["left_s0.png", "right_s0.png"]
    assert json.loads((tmp_path / "guidance" / "record.json").read_text())["prior"] == "openai"
    # the guidance folder itself may be given: same files, so nothing is sent
    openai_prior(stub).guidance(views, out_dir=tmp_path / "guidance")
    assert len(stub.requests) == 14 and not (tmp_path / "guidance" / "guidance").exists()


# --- openai ------------------------------------------------------------------------------------------
def test_openai_sends_the_images_edit_request(stub):
    views = make_views()[:2]
    g = openai_prior(stub, quality="high").guidance(views)
    assert len(stub.requests) == 2
    for req, v in zip(stub.requests, views):
        assert req["path"] == "/v1/images/edits"
        assert req["headers"]["authorization"] == "Bearer openai-test-key"
        f = req["form"]
        assert f["fields"]["prompt"] == API_PROMPT and f["fields"]["model"] == "gpt-image-1"
        assert f["fields"]["size"] == "1024x1024" and f["fields"]["quality"] == "high"
        assert [name for _, name, _ in f["files"]] == ["render.png", "depth.png", "normal.png"]
        assert {field for field, _, _ in f["files"]} <= {"image", "image[]"}
        sent = [_unpng(data) for _, _, data in f["files"]]
        np.testing.assert_array_equal(sent[0], v.render)
        np.testing.assert_array_equal(sent[1], _rgb(v.depth))
        np.testing.assert_array_equal(sent[2], v.normal)
    for img, v in zip(g.images, views):
        np.testing.assert_array_equal(img, 255 - v.render)


def test_openai_pads_to_an_offered_shape_and_crops_back(stub):
    views = make_views(shape=(12, 16))[:1]  # 4:3 -> the 3:2 size, padded to 12 x 18
    g = openai_prior(stub).guidance(views)
    f = stub.requests[0]["form"]
    assert f["fields"]["size"] == "1536x1024"
    sent = _unpng(f["files"][0][2])
    assert sent.shape == (12, 18, 3)
    np.testing.assert_array_equal(sent[:, 1:17], views[0].render)
    np.testing.assert_array_equal(g.images[0], 255 - views[0].render)


def test_openai_retries_and_refusal(stub, monkeypatch):
    stub.script = [(502, {"error": {"message": "bad gateway", "type": "server_error"}})]
    openai_prior(stub).guidance(make_views()[:1])
    assert len(stub.requests) == 2
    stub.requests.clear()
    stub.script = [(401, {"error": {"message": "Incorrect API key provided", "type": "invalid_request_error",
                                    "code": "invalid_api_key"}})]
    with pytest.raises(DependencyError) as err:
        openai_prior(stub).guidance(make_views()[:1])
    assert str(err.value).startswith("OpenAI refused the request: HTTP 401")
    assert "OPENAI_API_KEY" in str(err.value) and len(stub.requests) == 1
    # the base URL may come from the environment
    stub.requests.clear()
    monkeypatch.setenv("CROSSLIFT_OPENAI_BASE_URL", stub.url + "/v1")
    get_prior("openai", retries=0, timeout=10).guidance(make_views()[:1])
    assert len(stub.requests) == 1


def test_bad_api_options():
    with pytest.raises(InputError, match="no option steps"):
        get_prior("openai", steps=3)
    with pytest.raises(InputError, match="quality"):
        get_prior("openai", quality="best")
    with pytest.raises(InputError, match="samples must be at least 1"):
        get_prior("gemini", samples=0)


@pytest.mark.parametrize("name,module,extra", [("gemini", "google.genai", "gemini"),
                                                ("openai", "openai", "openai")])
def test_missing_extra_names_it(monkeypatch, name, module, extra):
    monkeypatch.setitem(sys.modules, module, None)
    with pytest.raises(DependencyError, match=rf"crosslift\[{extra}\]"):
        get_prior(name)
