"""The map and its quads as the stages ``parameterization`` and ``quad extraction`` at the
default even sizes, one pair per try where broken quads are made again with less even sizes."""

import io
import json

from quad.helpers import icosphere

from crosslift.field.power_field import smoothest_field
from crosslift.pipeline.mapping import mesh_quads
from crosslift.pipeline.options import QuadOptions
from crosslift.progress import Progress


def stages(stream):
    return [e["stage"] for e in map(json.loads, stream.getvalue().splitlines()) if e.get("event") == "start"]


def test_default_even_sizes_report_the_two_stages_and_each_fallback_try(monkeypatch):
    import crosslift.pipeline.mapping as mapping

    V, F = icosphere(2)
    P = smoothest_field(V, F).field
    stream = io.StringIO()
    param, q = mesh_quads(V, F, P, Progress(json_lines=True, stream=stream), QuadOptions(scale=4.0))
    assert stages(stream) == ["parameterization", "quad extraction"]
    assert param.diagnostics["even_sizes"]["share"] == 1.0 and q.is_pure_quad

    real = mapping.extract_quads

    def holes_at_full_share(param, **kw):
        q = real(param, **kw)
        q.has_holes = param.diagnostics["even_sizes"]["share"] > 0.95
        return q

    monkeypatch.setattr(mapping, "extract_quads", holes_at_full_share)
    stream = io.StringIO()
    param, q = mesh_quads(V, F, P, Progress(json_lines=True, stream=stream), QuadOptions(scale=4.0))
    assert stages(stream) == ["parameterization", "quad extraction"] * 2
    assert param.diagnostics["even_sizes"]["share"] == 0.9 and not q.has_holes
