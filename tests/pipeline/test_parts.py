"""Parts of a multi-part mesh whose quads the joint map tore are made again on their own."""

import io

import numpy as np
from quad.helpers import icosphere

from crosslift.mesh.load import from_arrays
from crosslift.outputs import quads_ok
from crosslift.pipeline import FieldOptions, compute_field, quad_stages
from crosslift.pipeline.mapping import broken_parts_stage, hole_vertices_of
from crosslift.pipeline.options import QuadOptions
from crosslift.progress import Progress
from crosslift.quad.quadmesh import QuadMesh, check_quad_mesh


def test_a_torn_part_is_made_again_alone_and_the_others_kept():
    V, F = icosphere(3)
    m = from_arrays(np.vstack([V, V + (3.0, 0, 0)]), np.vstack([F, F + len(V)]))
    fr = compute_field(m, "geometry", FieldOptions())
    param, q, _ = quad_stages(m, fr, quads=400)
    assert quads_ok(q) and not q.has_holes
    # tear the second sphere: two of its quads gone (a hole the input has not)
    right = q.Vq[q.Q].mean(axis=1)[:, 0] > 1.5
    gone = np.flatnonzero(right)[:2]
    keep = np.ones(len(q.Q), bool)
    keep[gone] = False
    torn = QuadMesh(Vq=q.Vq, Q=q.Q[keep], is_pure_quad=True, is_manifold=True, diagnostics=dict(q.diagnostics),
                    vertex_face=q.vertex_face, V_extracted=q.V_extracted, has_holes=True)
    assert hole_vertices_of(m, torn.Vq, torn.Q).sum() >= 6
    log = io.StringIO()
    out = broken_parts_stage(m, fr.power, torn, param.h, None, Progress(stream=log), QuadOptions())
    assert "1 of 2 parts had holes" in log.getvalue() and "1 made again on their own" in log.getvalue()
    assert not out.has_holes and check_quad_mesh(out.Q, len(out.Vq))["manifold"]
    assert not hole_vertices_of(m, out.Vq, out.Q).any()
    # the left sphere's quads are the same ones; the right sphere has quads again, none torn
    left_out = out.Vq[out.Q].mean(axis=1)[:, 0] < 1.5
    assert left_out.sum() == (~right).sum()
    assert abs((~left_out).sum() - right.sum()) <= 0.25 * right.sum()
