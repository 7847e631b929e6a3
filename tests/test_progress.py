"""The one timer of the package: Progress stages and the Deadline of long computations."""

import io
import time

import pytest

from crosslift.errors import TimeLimitError
from crosslift.progress import Deadline, Progress


def test_deadline_records_laps_reports_them_and_stops_past_its_limit():
    lines = []
    d = Deadline(10.0, lines.append, task="quad meshing", hint="raise --time-limit")
    d.lap("first")
    d.lap("second")
    assert list(d.timings) == ["first", "second"] and all(t >= 0 for t in d.timings.values())
    assert [ln.split(":")[0] for ln in lines] == ["first", "second"]
    d.limit = 1e-9
    with pytest.raises(TimeLimitError, match=r"^quad meshing passed its time limit of 1e-09 s during 'third'; "
                                             r"raise --time-limit$") as e:
        d.check("third")
    assert e.value.exit_code == 5


def test_deadline_without_limit_never_stops_and_reports_to_a_progress():
    stream = io.StringIO()
    d = Deadline(None, Progress(stream=stream))
    time.sleep(0.01)
    d.lap("step")
    d.check("later")
    assert d.timings["step"] >= 0.01
    assert stream.getvalue().startswith("[crosslift] step: ")
    quiet = io.StringIO()
    Deadline(None, Progress(quiet=True, stream=quiet)).lap("step")
    assert quiet.getvalue() == ""
