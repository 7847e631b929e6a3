"""Small meshes for the batch tests: ten that mesh in about a second each at ~120 quads, and
two broken files (a corrupt OBJ and one with a NaN vertex)."""

from __future__ import annotations

import os

import trimesh

# the run options of every batch test: few quads, small renders and pictures
OPTS = ["--prior", "curvature", "--quads", "120", "--resolution", "64", "--picture-resolution", "96"]

GOOD = ["annulus", "box", "capsule", "ellipsoid", "ico1", "ico2", "torus", "sub/ico2", "sub/torus_fat",
        "sub/deep/ellipsoid_tilted"]
BROKEN = {"corrupt": "malformed 'v' line", "nan_vertex": "NaN or infinite coordinates"}


def _ellipsoid(scale, angle=0.0):
    m = trimesh.creation.icosphere(2)
    m.vertices *= scale
    if angle:
        m.apply_transform(trimesh.transformations.rotation_matrix(angle, [1, 0, 0]))
    return m


def make_meshes(root) -> dict:
    """Write the twelve meshes under ``root`` (some in sub-folders, two named ico2: a name
    collision); returns ``relative name -> path``."""
    root = os.fspath(root)
    shapes = {
        "annulus.obj": trimesh.creation.annulus(0.5, 1.0, height=0.3, sections=24).subdivide(),
        "box.off": trimesh.creation.box().subdivide().subdivide(),
        "capsule.obj": trimesh.creation.capsule(height=1.0, radius=0.5, count=[12, 12]),
        "ellipsoid.obj": _ellipsoid([1.0, 0.6, 0.8]),
        "ico1.obj": trimesh.creation.icosphere(1, radius=2.0),
        "ico2.obj": trimesh.creation.icosphere(2),
        "torus.ply": trimesh.creation.torus(1.0, 0.4, major_sections=24, minor_sections=12),
        "sub/ico2.obj": trimesh.creation.icosphere(2, radius=3.0),
        "sub/torus_fat.stl": trimesh.creation.torus(1.0, 0.55, major_sections=24, minor_sections=12),
        "sub/deep/ellipsoid_tilted.obj": _ellipsoid([1.0, 0.7, 0.9], angle=0.4),
    }
    out = {}
    for rel, mesh in shapes.items():
        path = os.path.join(root, rel)
        os.makedirs(os.path.dirname(path), exist_ok=True)
        mesh.export(path)
        out[os.path.splitext(rel)[0]] = path
    with open(os.path.join(root, "corrupt.obj"), "wb") as fh:
        fh.write(b"v 1 2\nf garbage\n\x00\x01\x02")
    with open(os.path.join(root, "nan_vertex.obj"), "w") as fh:
        fh.write("v nan 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nf 1 2 3\nf 1 3 4\n")
    out["corrupt"] = os.path.join(root, "corrupt.obj")
    out["nan_vertex"] = os.path.join(root, "nan_vertex.obj")
    assert len(out) == 12
    return out
