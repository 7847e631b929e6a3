"""mesh.types."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass
class Mesh:
    """A validated, consistently oriented, edge-manifold triangle mesh.

    Attributes
    ----------
    V : (n, 3) float64
        Vertex positions.
    F : (m, 3) int64
        Triangles, counter-clockwise seen from outside.
    uv : (m, 3, 2) float64 or None
        Per-corner texture coordinates (corners keep their own UV, so seams survive merging).
    texture : (h, w, 3) uint8 or None
        Texture image, row 0 at the top (UV v=1 is the top row).
    face_map : (m,) int64
        Input face (or polygon) index of every face.
    vertex_map : (n,) int64
        Input vertex index of every vertex.
    repairs : list of str
        What repair changed, empty when the input was used as is.
    source : str or None
        File the mesh came from.
    vertex_colors : (n, 3) float64 in [0, 1] or None
        Per-vertex colours of the input (OBJ ``v x y z r g b``, PLY ``red green blue``).
    face_material : (m,) int64 or None
        Index into ``materials`` of every face (-1: none), from the OBJ ``usemtl`` records.
    materials : list of str
    face_group : (m,) int64 or None
        Index into ``groups`` of every face (-1: none), from the OBJ ``g`` (else ``o``) records.
    groups : list of str
    material_file : str or None
        The input's material library (the OBJ ``mtllib``), when it exists.
    texture_file : str or None
        The file ``texture`` was read from (a copy of it is never more readable than it).
    """

    V: np.ndarray
    F: np.ndarray
    uv: np.ndarray | None = None
    texture: np.ndarray | None = None
    face_map: np.ndarray | None = None
    vertex_map: np.ndarray | None = None
    repairs: list[str] = field(default_factory=list)
    source: str | None = None
    vertex_colors: np.ndarray | None = None
    face_material: np.ndarray | None = None
    materials: list[str] = field(default_factory=list)
    face_group: np.ndarray | None = None
    groups: list[str] = field(default_factory=list)
    material_file: str | None = None
    texture_file: str | None = None

    def __post_init__(self):
        self.V = np.ascontiguousarray(self.V, dtype=np.float64)
        self.F = np.ascontiguousarray(self.F, dtype=np.int64)
        if self.face_map is None:
            self.face_map = np.arange(len(self.F), dtype=np.int64)
        if self.vertex_map is None:
            self.vertex_map = np.arange(len(self.V), dtype=np.int64)

    @property
    def n_vertices(self) -> int:
        return len(self.V)

    @property
    def n_faces(self) -> int:
        return len(self.F)

    @property
    def diagonal(self) -> float:
        """Length of the bounding-box diagonal."""
        return float(np.linalg.norm(self.V.max(0) - self.V.min(0)))

    def copy(self) -> Mesh:
        def c(a):
            return None if a is None else a.copy()

        return Mesh(
            self.V.copy(), self.F.copy(), c(self.uv), self.texture,
            self.face_map.copy(), self.vertex_map.copy(), list(self.repairs), self.source,
            c(self.vertex_colors), c(self.face_material), list(self.materials), c(self.face_group),
            list(self.groups), self.material_file, self.texture_file,
        )
