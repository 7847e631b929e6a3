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
    vertex_colors : (n, 3) float64 or None
        RGB in 0..1 per vertex where known (``--density vertex-colors`` paints the quad density
        with them, :func:`crosslift.quad.density.colors_to_density`); the loader leaves it None
        and the density reads the colours from ``source`` when asked.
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

    def copy(self) -> "Mesh":
        return Mesh(
            self.V.copy(), self.F.copy(),
            None if self.uv is None else self.uv.copy(), self.texture,
            self.face_map.copy(), self.vertex_map.copy(), list(self.repairs), self.source,
            None if self.vertex_colors is None else self.vertex_colors.copy(),
        )
