"""Input meshes: reading every supported format, validation and repair, the report of ``crosslift info``."""

from .load import SUPPORTED, from_arrays, load_mesh, read_texture
from .repair import repair_mesh
from .report import MeshReport, mesh_report
from .types import Mesh

__all__ = ["Mesh", "load_mesh", "from_arrays", "read_texture", "repair_mesh", "mesh_report", "MeshReport",
           "SUPPORTED"]
