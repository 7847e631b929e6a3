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


def test_a_torn_low_poly_single_part_is_split_into_quads_from_its_triangles():
    # one part: mapping it alone again would tear it the same way; its 80 triangles are few for
    # 400 quads, so their split is the result
    V, F = icosphere(1)
    m = from_arrays(V, F)
    fr = compute_field(m, "geometry", FieldOptions())
    param, q, _ = quad_stages(m, fr, quads=400)
    keep = np.ones(len(q.Q), bool)
    keep[:2] = False
    torn = QuadMesh(Vq=q.Vq, Q=q.Q[keep], is_pure_quad=True, is_manifold=True, diagnostics={},
                    vertex_face=q.vertex_face, V_extracted=q.V_extracted, has_holes=True)
    log = io.StringIO()
    out = broken_parts_stage(m, fr.power, torn, param.h, None, Progress(stream=log), QuadOptions())
    assert "split into quads from the 80 triangles" in log.getvalue()
    # 3 quads per triangle, not split again: 4 x 240 would be over 1.5 times the 400 asked
    assert out.is_manifold and not out.has_holes and len(out.Q) == 80 * 3
    assert not hole_vertices_of(m, out.Vq, out.Q).any()
    # more triangles than that would make quads: kept as they are, said so
    V2, F2 = icosphere(3)
    m2 = from_arrays(V2, F2)
    fr2 = compute_field(m2, "geometry", FieldOptions())
    p2, q2, _ = quad_stages(m2, fr2, quads=100)
    keep2 = np.ones(len(q2.Q), bool)
    keep2[:1] = False
    torn2 = QuadMesh(Vq=q2.Vq, Q=q2.Q[keep2], is_pure_quad=True, is_manifold=True, diagnostics={},
                     vertex_face=q2.vertex_face, V_extracted=q2.V_extracted, has_holes=True)
    log2 = io.StringIO()
    out2 = broken_parts_stage(m2, fr2.power, torn2, p2.h, None, Progress(stream=log2), QuadOptions())
    assert out2 is torn2 and "kept as they are" in log2.getvalue()
