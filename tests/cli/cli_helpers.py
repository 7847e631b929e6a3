"""What the command-line reliability tests share: a mesh file, the one error line, a process gone
(the ``sphere`` fixture is in ``conftest.py`` beside this file)."""

from __future__ import annotations

import time


def write_obj(path, V, F, bom=False):
    """``(V, F)`` as an OBJ file at ``path`` (with a UTF-8 byte-order mark when ``bom``)."""
    text = "".join(f"v {float(x)!r} {float(y)!r} {float(z)!r}\n" for x, y, z in V) + "".join(
        f"f {a + 1} {b + 1} {c + 1}\n" for a, b, c in F)
    path.write_bytes((b"\xef\xbb\xbf" if bom else b"") + text.encode())
    return path


def error_line(capsys):
    """The one ``crosslift: error:`` line on stderr (no traceback, no internal error)."""
    err = capsys.readouterr().err
    lines = [ln for ln in err.splitlines() if ln.startswith("crosslift: error:")]
    assert len(lines) == 1 and "Traceback" not in err and "internal error" not in err, err
    return lines[0]


def gone(pid, within=5.0) -> bool:
    """Whether process ``pid`` ends (or is a zombie) within ``within`` seconds."""
    t0 = time.monotonic()
    while time.monotonic() - t0 < within:
        try:
            with open(f"/proc/{pid}/status") as fh:
                if "zombie" in fh.read().lower():
                    return True
        except FileNotFoundError:
            return True
        time.sleep(0.05)
    return False
