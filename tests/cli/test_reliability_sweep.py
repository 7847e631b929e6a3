"""Reliability, second sweep: secrets under other names, special files, bounded reads, one-line
errors where an internal error or a hang was (hangs are bounded by small limits and timeouts)."""

import json
import os

import pytest
from cli_helpers import error_line

from crosslift.cli import main
from crosslift.config import secret_lines, write_toml
from crosslift.redact import holds_secret, is_secret, redact_options, redact_text

FAST = ["--resolution", "32", "--picture-resolution", "32", "--quiet"]






def all_text(folder):
    out = []
    for d, _, names in os.walk(folder):
        for n in names:
            with open(os.path.join(d, n), "rb") as fh:
                out.append(fh.read().decode("latin-1"))
    return "\n".join(out)


# secrets under other names ---------------------------------------------------------------------


def test_credential_names_by_pattern():
    assert all(is_secret(n) for n in ("api_keys", "pwd", "db_pwd", "x-api-key", "authToken", "HF_TOKEN",
                                      "client_secrets", "dbpassword", "passphrase"))
    assert not any(is_secret(n) for n in ("keep_small", "monkey_patch", "author", "hotkey", "samples", "prompt"))


def test_url_userinfo_and_known_keys_are_redacted_in_any_value():
    text = "see https://alice:hunter2@example.com/v1 and sk-abcdefghijklmnopqrstuv"
    assert holds_secret(text) and not holds_secret("https://example.com/v1")
    red = redact_text(text)
    assert "hunter2" not in red and "alice" not in red and "sk-abc" not in red and "example.com/v1" in red
    opts = redact_options({"prompt": "x", "prior_option": ["base_url=https://u:pw@host"], "nested": {"u": text}})
    assert "pw@" not in json.dumps(opts) and "hunter2" not in json.dumps(opts)


def test_config_toml_keeps_no_credential_and_no_unknown_item(tmp_path):
    opts = {"prior": "openai", "note": "https://bob:s3cr3t@h", "prior_option": [
        "base_url=https://u:pw@host", "api_keys=K3Y", "pwd=hunter2", "nonsense=VALUE", "quality=high"]}
    kept, notes = secret_lines(opts, known_items=("base_url", "quality"))
    assert kept["prior_option"] == ["quality=high"] and "note" not in kept and len(notes) == 5
    write_toml(tmp_path / "c.toml", opts, known_items=("base_url", "quality"))
    text = (tmp_path / "c.toml").read_text()
    for secret in ("pw@", "K3Y", "hunter2", "VALUE", "s3cr3t"):
        assert secret not in text
    assert '"quality=high"' in text


def test_run_saves_no_credential_under_another_name(tmp_path, sphere, capsys):
    out = tmp_path / "o"
    rc = main(["run", str(sphere), "-o", str(out), "--prior", "smooth", "--no-quads", *FAST,
               "--prior-option", "pwd=hunter2", "--prior-option", "api_keys=K3Y42",
               "--prior-option", "base_url=https://u:pa55@host", "--prior-option", "foo=UNKNOWNVAL"])
    assert rc == 0, capsys.readouterr().err
    text = all_text(out)
    for secret in ("hunter2", "K3Y42", "pa55", "UNKNOWNVAL"):
        assert secret not in text
    assert 'pwd = "<from command line, not saved>"' in (out / "config.toml").read_text()


def test_prior_options_are_checked_before_config_toml(tmp_path, sphere, capsys):
    out = tmp_path / "o"
    (tmp_path / "imgs").mkdir()
    rc = main(["run", str(sphere), "-o", str(out), "--prior", "images", "--images", str(tmp_path / "imgs"),
               "--prior-option", "api_keys=K3Y42", *FAST])
    assert rc == 2
    line = error_line(capsys)
    assert "no option api_keys" in line and "K3Y42" not in line
    assert not (out / "config.toml").exists()


# internal errors turned into one line -----------------------------------------------------------


def test_a_file_name_that_is_not_utf8_reaches_the_report(tmp_path, sphere, capsys):
    name = os.fsdecode(b"sph\xffere.obj")
    mesh = tmp_path / name
    mesh.write_bytes(sphere.read_bytes())
    out = tmp_path / os.fsdecode(b"o\xfe")
    assert main(["run", str(mesh), "-o", str(out), "--prior", "smooth", "--quads", "60", *FAST]) == 0, \
        capsys.readouterr().err
    page = (out / "report.html").read_bytes().decode("utf-8")  # UTF-8, the byte as its escape
    assert "sph\\udcffere" in page


@pytest.mark.parametrize("scale", ["1e-300", "5e-324", "1e-30"])
def test_a_scale_near_zero_is_fewer_than_one_quad(tmp_path, sphere, capsys, scale):
    assert main(["run", str(sphere), "-o", str(tmp_path / "o"), "--prior", "smooth", "--scale", scale, *FAST]) == 2
    assert "fewer than one quad" in error_line(capsys)


# components far below one quad ------------------------------------------------------------------


def _spheres(n_small, big=True):
    """A unit sphere (when ``big``) and ``n_small`` spheres of radius 0.004 beside it."""
    import numpy as np
    import trimesh

    from crosslift.mesh.load import from_arrays

    parts = [trimesh.creation.icosphere(2)] if big else []
    small = trimesh.creation.icosphere(1)
    V, F, n = [], [], 0
    for p in parts:
        V.append(p.vertices)
        F.append(p.faces)
        n += len(p.vertices)
    for i in range(n_small):
        V.append(small.vertices * 0.004 + [3 + (i % 10) * 0.1, (i // 10) * 0.1, 0])
        F.append(small.faces + n)
        n += len(small.vertices)
    return from_arrays(np.vstack(V), np.vstack(F)), len(parts[0].faces) if big else 0


def _field(mesh):
    from crosslift.field.power_field import smoothest_field

    class Field:
        power = smoothest_field(mesh.V, mesh.F).field

    return Field


def test_components_far_below_a_quad_are_left_out_of_the_map_at_once():
    import io
    import time

    import numpy as np

    from crosslift.pipeline import quad_stages
    from crosslift.progress import Progress

    mesh, n_big = _spheres(20)
    fr = _field(mesh)
    log = io.StringIO()
    t0 = time.monotonic()
    param, q, _ = quad_stages(mesh, fr, Progress(stream=log), quads=100)
    assert time.monotonic() - t0 < 60
    text = log.getvalue()
    assert "20 component(s) far below one quad" in text and "20 small component(s)" in text, text
    assert len(param.F) == n_big  # the map saw the large sphere alone
    assert np.all(np.asarray(q.vertex_face) < n_big) and 60 <= len(q.Q) <= 140
    _, q2, _ = quad_stages(mesh, fr, Progress(quiet=True), quads=100, keep_small_components=True)
    assert q2.diagnostics["small_components"]["kept"] and q2.diagnostics["small_components"]["count"] == 20
    assert np.asarray(q2.vertex_face).max() >= n_big  # meshed alone, on their own faces


def test_a_mesh_of_components_all_far_below_a_quad_ends_at_once(tmp_path, capsys):
    import time

    from crosslift.io.obj import write_obj

    mesh, _ = _spheres(100, big=False)
    path = tmp_path / "dust.obj"
    write_obj(path, mesh.V * 100, mesh.F)
    t0 = time.monotonic()
    rc = main(["run", str(path), "-o", str(tmp_path / "o"), "--prior", "smooth", "--quads", "20", *FAST])
    line = error_line(capsys)
    assert rc == 4 and "no quads" in line
    assert time.monotonic() - t0 < 120


# an address-space limit (ulimit -v) --------------------------------------------------------------

_UNDER_LIMIT = """
import resource, sys
sys.path.insert(0, {tests!r})
from quad.helpers import icosphere
import crosslift.cli.field_cmd, crosslift.field.power_field, crosslift.mesh.load, crosslift.pipeline  # noqa: F401
from crosslift.cli import main
from crosslift.io.obj import write_obj
from crosslift.limits import available_memory
from crosslift.quad import memory
V, F = icosphere(6)
write_obj({mesh!r}, V, F)
vm = int([ln for ln in open("/proc/self/status") if ln.startswith("VmSize")][0].split()[1]) * 1024
resource.setrlimit(resource.RLIMIT_AS, (vm + (150 << 20), resource.RLIM_INFINITY))
assert available_memory() <= 150 << 20 and memory.available_memory() <= 150 << 20, available_memory()
sys.exit(main(["field", {mesh!r}, "-o", {out!r}, "--prior", "smooth", "--resolution", "32", "--quiet"]))
"""


def test_a_solve_past_ulimit_v_is_refused_before_it_allocates(tmp_path):
    import subprocess
    import sys

    tests = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    script = _UNDER_LIMIT.format(tests=tests, mesh=str(tmp_path / "m.obj"), out=str(tmp_path / "o"))
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1")
    proc = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=120, env=env,
                          check=False)
    assert proc.returncode == 2, proc.stderr
    lines = [ln for ln in proc.stderr.splitlines() if ln.startswith("crosslift: error:")]
    assert len(lines) == 1 and "field solve on 81,920 faces" in lines[0] and "available" in lines[0], proc.stderr


@pytest.mark.parametrize("limit, used, cache, left", [("1000000", "600000", 100000, 500000), ("max", "5", 0, None),
                                                     (str(1 << 62), "5", 0, None), ("100", "300", 0, 0)])
def test_a_cgroup_limit_bounds_the_memory_checks(tmp_path, monkeypatch, limit, used, cache, left):
    from crosslift import limits

    (tmp_path / "max").write_text(limit + "\n")
    (tmp_path / "cur").write_text(used + "\n")
    (tmp_path / "stat").write_text(f"anon 5\ninactive_file {cache}\nactive_file 7\n")
    files = (str(tmp_path / "max"), str(tmp_path / "cur"), str(tmp_path / "stat"), "inactive_file")
    monkeypatch.setattr(limits, "_cgroup_files", lambda: files)
    assert limits._cgroup_left() == left
    if left is not None:
        assert limits.available_memory() <= left


def test_an_error_quoting_a_key_given_in_the_wrong_place_does_not_show_it(tmp_path, sphere, capsys):
    from crosslift.batch.results import one_line

    missing = tmp_path / "missing-sk-abcdefghijklmnopqrstuv.toml"
    assert main(["run", str(sphere), "-o", str(tmp_path / "o"), "--config", str(missing)]) == 2
    assert "abcdefghijklmnop" not in error_line(capsys)
    assert "hunter2" not in one_line("cannot reach https://bob:hunter2@example.com")


def test_a_note_on_an_item_not_saved_cannot_add_a_line(tmp_path):
    import tomllib

    write_toml(tmp_path / "c.toml", {"prior_option": ["x\nresolution=99=1", "api_key\nscale=1=k", "ok=1"]},
               known_items=("ok",))
    with open(tmp_path / "c.toml", "rb") as fh:
        assert tomllib.load(fh) == {"prior-option": ["ok=1"]}
