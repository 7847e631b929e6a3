"""mesh.simplify: quadric decimation."""

from __future__ import annotations

import numpy as np
import trimesh

from crosslift.mesh.simplify import decimate


def test_decimate_keeps_the_sphere_and_its_topology():
    s = trimesh.creation.icosphere(5)  # 20480 faces
    V, F = decimate(s.vertices, s.faces, 2000, compact=True)
    assert abs(len(F) - 2000) <= 100
    t = trimesh.Trimesh(V, F, process=False)
    assert t.is_watertight and t.euler_number == 2
    # every vertex used, all on the unit sphere to within the chord of the coarse mesh
    assert len(np.unique(F)) == len(V)
    assert np.allclose(np.linalg.norm(V, axis=1), 1.0, atol=0.03)
