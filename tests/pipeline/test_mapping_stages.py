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


def test_held_faces_follow_the_part_and_reach_the_map():
    import numpy as np

    from crosslift.mesh.types import Mesh
    from crosslift.pipeline.mapping import MapInputs, MapPart, map_options

    V, F = icosphere(1)
    faces = np.array([2, 3, 5, 9])
    used, Fp = np.unique(F[faces], return_inverse=True)
    part = MapPart(Mesh(V[used], Fp.reshape(-1, 3)), np.ones(len(faces), complex), faces, used, 0.1)
    got = part.inputs(MapInputs(held_faces=np.array([3, 5, 7, 40])))
    # input faces 3 and 5 are the part's faces 1 and 2; 7 and 40 are not in it
    assert got.held_faces.tolist() == [1, 2]
    assert map_options(QuadOptions(), 0.1, held_faces=got.held_faces)["held_faces"].tolist() == [1, 2]
    assert "held_faces" not in map_options(QuadOptions(), 0.1)


def test_a_map_memo_gives_the_quads_of_a_fresh_map_and_is_used_at_the_same_edge_length():
    # the studio's re-solve (crosslift.quad.memo through MapInputs.map_memo): a field turned a
    # little keeps its singularities, so the next map at the edge length the last one kept
    # reuses its matrix pieces, and its quads are those of a map made without them
    import numpy as np

    from crosslift.pipeline.mapping import MapInputs
    from crosslift.quad.memo import MapMemo

    V, F = icosphere(3)
    V = V * np.array([1.0, 1.0, 2.5])
    P = smoothest_field(V, F).field
    memo = MapMemo()
    opts = QuadOptions(quads=300)
    first, _ = mesh_quads(V, F, P, None, opts, inputs=MapInputs(map_memo=memo))
    assert not first.diagnostics["map_kept"]
    P2 = P * np.exp(4j * 0.03 * np.sin(2.0 * V[F].mean(1)[:, 2]))
    param, q = mesh_quads(V, F, P2, None, opts, inputs=MapInputs(map_memo=memo, first_h=first.h))
    fresh, qf = mesh_quads(V, F, P2, None, opts, inputs=MapInputs(first_h=first.h))
    assert param.diagnostics["map_kept"] and not fresh.diagnostics["map_kept"] and memo.hits >= 1
    assert np.array_equal(q.Q, qf.Q) and np.array_equal(q.Vq, qf.Vq)
    assert not np.array_equal(param.uv, first.uv)  # the turned field did change the map
