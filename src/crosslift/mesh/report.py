"""mesh.report."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components

from crosslift.core.topology import edge_topology
from crosslift.mesh.types import Mesh


@dataclass
class MeshReport:
    n_vertices: int
    n_faces: int
    n_edges: int
    n_components: int
    n_boundary_loops: int
    genus: int
    euler_characteristic: int
    closed: bool
    bbox_min: list
    bbox_max: list
    diagonal: float
    has_uv: bool
    has_texture: bool
    repairs: list
    materials: list = field(default_factory=list)
    groups: list = field(default_factory=list)
    has_colors: bool = False

    def lines(self) -> list[str]:
        return [
            f"vertices        {self.n_vertices}",
            f"faces           {self.n_faces}",
            f"edges           {self.n_edges}",
            f"components      {self.n_components}",
            f"boundary loops  {self.n_boundary_loops}",
            f"genus           {self.genus}",
            f"euler char.     {self.euler_characteristic}",
            f"closed          {'yes' if self.closed else 'no'}",
            f"bbox min        {' '.join(f'{x:.6g}' for x in self.bbox_min)}",
            f"bbox max        {' '.join(f'{x:.6g}' for x in self.bbox_max)}",
            f"diagonal        {self.diagonal:.6g}",
            f"uv / texture    {'yes' if self.has_uv else 'no'} / {'yes' if self.has_texture else 'no'}",
            f"vertex colours  {'yes' if self.has_colors else 'no'}",
            f"materials       {len(self.materials)}" + (f" ({', '.join(self.materials[:8])}"
                                                       f"{', ...' if len(self.materials) > 8 else ''})"
                                                       if self.materials else ""),
            f"groups          {len(self.groups)}",
            "repairs         " + ("; ".join(self.repairs) if self.repairs else "none"),
        ]


def mesh_report(mesh: Mesh) -> MeshReport:
    """Counts, components, boundary loops and genus (summed over components)."""

    topo = edge_topology(mesh.F, len(mesh.V))
    m = len(mesh.F)
    fa, fb = topo.edge_faces[topo.interior, 0], topo.edge_faces[topo.interior, 1]
    g = sp.coo_matrix((np.ones(len(fa)), (fa, fb)), shape=(m, m))
    n_comp, comp = connected_components(g, directed=False)
    bedges = topo.edges[topo.boundary]
    n_loops_per_comp = np.zeros(n_comp, dtype=np.int64)
    if len(bedges):
        nv = len(mesh.V)
        bg = sp.coo_matrix((np.ones(len(bedges)), (bedges[:, 0], bedges[:, 1])), shape=(nv, nv))
        _, vlab = connected_components(bg, directed=False)
        loop_ids = np.unique(vlab[bedges[:, 0]])
        # component of each loop: component of a face on one of its edges
        bface = topo.edge_faces[topo.boundary].max(1)
        loop_of_edge = vlab[bedges[:, 0]]
        _, first = np.unique(loop_of_edge, return_index=True)
        np.add.at(n_loops_per_comp, comp[bface[first]], 1)
        n_loops = len(loop_ids)
    else:
        n_loops = 0
    # Euler characteristic per component: chi = V - E + F
    vcomp = np.zeros(len(mesh.V), dtype=np.int64)
    vcomp[mesh.F.ravel()] = np.repeat(comp, 3)
    Vc = np.bincount(vcomp, minlength=n_comp)
    Fc = np.bincount(comp, minlength=n_comp)
    ecomp = comp[topo.edge_faces.max(1)]
    Ec = np.bincount(ecomp, minlength=n_comp)
    chi_c = Vc - Ec + Fc
    genus_c = (2 - n_loops_per_comp - chi_c) // 2
    return MeshReport(
        n_vertices=len(mesh.V), n_faces=m, n_edges=len(topo.edges), n_components=int(n_comp),
        n_boundary_loops=int(n_loops), genus=int(genus_c.sum()),
        euler_characteristic=int(chi_c.sum()), closed=not np.any(topo.boundary),
        bbox_min=mesh.V.min(0).tolist(), bbox_max=mesh.V.max(0).tolist(), diagonal=mesh.diagonal,
        has_uv=mesh.uv is not None, has_texture=mesh.texture is not None, repairs=list(mesh.repairs),
        materials=list(mesh.materials), groups=list(mesh.groups), has_colors=mesh.vertex_colors is not None,
    )
