"""Cameras: conventions, framing of the canonical and Fibonacci views, cameras.json."""

import json

import numpy as np
import pytest

from crosslift.errors import InputError
from crosslift.views.cameras import (
    CANONICAL_NAMES,
    Camera,
    canonical_views,
    fibonacci_views,
    load_cameras,
    look_at,
    parse_up,
    save_cameras,
    select_canonical,
)


def _random_points(seed, scale, offset, n=200):
    rng = np.random.default_rng(seed)
    return rng.normal(size=(n, 3)) * np.array([1.0, 0.3, 2.0]) * scale + offset


def test_project_unproject_round_trip():
    cam = Camera("c", 64, 48, 50.0, 55.0, 31.5, 23.5, look_at([1.0, 2.0, 5.0], [0, 0, 0], [0, 1, 0]))
    P = np.random.default_rng(0).normal(size=(50, 3))
    uv, z = cam.project(P)
    assert np.all(z > 0)
    np.testing.assert_allclose(cam.unproject(uv, z), P, atol=1e-12)
    # depth z is the distance along the viewing direction
    np.testing.assert_allclose(z, (P - cam.position) @ cam.forward, atol=1e-12)


def test_look_at_is_right_handed_with_up_upwards():
    M = look_at([0, 0, 5.0], [0, 0, 0], [0, 1, 0])
    R = M[:3, :3]
    np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-12)
    assert np.linalg.det(R) == pytest.approx(1.0)
    cam = Camera("c", 65, 65, 40.0, 40.0, 32.0, 32.0, M)
    uv, _ = cam.project(np.array([[0, 1.0, 0], [1.0, 0, 0]]))
    assert uv[0, 1] < 32 and uv[0, 0] == pytest.approx(32)  # +Y (up) is higher in the image
    assert uv[1, 0] > 32  # standing at +Z looking at -Z, +X is on the right
    with pytest.raises(ValueError):
        look_at([0, 0, 5.0], [0, 0, 0], [0, 0, 1])


@pytest.mark.parametrize("up", ["y", "z", "-x", (1.0, 1.0, 0.0)])
@pytest.mark.parametrize("scale,offset", [(1.0, 0.0), (1e-3, 0.0), (250.0, 1e4), (0.01, -3e3)])
def test_canonical_views_frame_any_scale_and_offset(up, scale, offset):
    V = _random_points(1, scale, offset)
    margin = 0.1
    cams = canonical_views(V, resolution=128, up=up, margin=margin)
    assert [c.name for c in cams] == list(CANONICAL_NAMES)
    lim = (1 - margin) * 64 + 1e-6
    for c in cams:
        uv, z = c.project(V)
        assert np.all(z > 0)
        assert np.all(np.abs(uv - c.cx) <= lim), c.name
        # tight: in the shared framing some view reaches the margin
    reach = max(np.abs(c.project(V)[0] - c.cx).max() for c in cams)
    assert reach == pytest.approx(lim, rel=1e-6)


def test_canonical_directions():
    V = _random_points(2, 1.0, 0.0)
    cams = {c.name: c for c in canonical_views(V, 64)}
    f = {n: c.forward for n, c in cams.items()}
    np.testing.assert_allclose(f["front"], [0, 0, -1], atol=1e-12)  # camera on +Z looking back
    np.testing.assert_allclose(f["left"], [1, 0, 0], atol=1e-12)  # camera on -X
    np.testing.assert_allclose(f["top"], [0, -1, 0], atol=1e-12)
    np.testing.assert_allclose(f["bottom"], [0, 1, 0], atol=1e-12)
    # in the top view the front (+Z) is at the image bottom
    c = cams["top"]
    uv, _ = c.project(np.array([[0, 0, 1.0], [0, 0, -1.0]]))
    assert uv[0, 1] > uv[1, 1]
    # Z-up meshes (Blender): the front camera looks along +Y
    zc = {c.name: c for c in canonical_views(V, 64, up="z")}
    np.testing.assert_allclose(zc["front"].forward, [0, 1, 0], atol=1e-12)
    np.testing.assert_allclose(zc["top"].forward, [0, 0, -1], atol=1e-12)


@pytest.mark.parametrize("count", [1, 2, 7, 40])
def test_fibonacci_views(count):
    V = _random_points(3, 5.0, 100.0)
    cams = fibonacci_views(V, count, resolution=96, margin=0.05)
    assert [c.name for c in cams] == [f"fib{i:02d}" for i in range(count)]
    dirs = np.array([c.forward for c in cams])
    # distinct directions, spread over the sphere (mean direction near 0 for many views)
    if count > 1:
        g = dirs @ dirs.T
        assert np.all(g[~np.eye(count, dtype=bool)] < 0.9999)
    if count >= 40:
        assert np.linalg.norm(dirs.mean(0)) < 0.05
    for c in cams:
        uv, z = c.project(V)
        assert np.all(z > 0) and np.all(np.abs(uv - c.cx) <= 0.95 * 48 + 1e-6)
    assert fibonacci_views(V, 0) == []


def test_cameras_json_round_trip(tmp_path):
    V = _random_points(4, 2.0, 7.0)
    cams = canonical_views(V, 80) + fibonacci_views(V, 3, 80)
    p = tmp_path / "views" / "cameras.json"
    save_cameras(p, cams)
    back = load_cameras(p)
    assert [c.name for c in back] == [c.name for c in cams]
    for a, b in zip(cams, back):
        assert (a.width, a.height, a.fx, a.fy, a.cx, a.cy) == (b.width, b.height, b.fx, b.fy, b.cx, b.cy)
        np.testing.assert_array_equal(a.world_to_camera, b.world_to_camera)
    assert "x right, y down" in json.loads(p.read_text())["convention"]
    assert len(load_cameras(tmp_path / "views")) == len(cams)  # a folder means its cameras.json


def test_load_cameras_errors(tmp_path):
    with pytest.raises(InputError, match="not found.*crosslift render"):
        load_cameras(tmp_path / "nope.json")
    p = tmp_path / "cameras.json"
    p.write_text("{not json")
    with pytest.raises(InputError, match="cannot read cameras file"):
        load_cameras(p)
    cam = canonical_views(np.eye(3), 16)[0].to_dict()
    cam["world_to_camera"][0][0] = 3.0  # not a rotation
    p.write_text(json.dumps({"cameras": [cam]}))
    with pytest.raises(InputError, match="invalid"):
        load_cameras(p)


def test_parse_up_and_select_canonical():
    np.testing.assert_array_equal(parse_up("-z"), [0, 0, -1])
    np.testing.assert_array_equal(parse_up("Y"), [0, 1, 0])
    with pytest.raises(InputError, match="bad up axis"):
        parse_up("w")
    with pytest.raises(InputError, match="bad up axis"):
        parse_up((0, 0, 0))
    assert select_canonical(6) == list(CANONICAL_NAMES)
    assert select_canonical("2") == ["left", "right"]
    assert select_canonical(0) == []
    assert select_canonical("top,front") == ["front", "top"]
    with pytest.raises(InputError, match="extra-views"):
        select_canonical(8)
    with pytest.raises(InputError, match="unknown view name"):
        select_canonical("front,side")
