"""What the files trimesh reads (STL, GLB, glTF) must be before it reads them: their first bytes
of their format (:func:`check_head`), and the files a glTF names regular files inside its
folder, read in chunks (:class:`AssetFiles`, trimesh's resolver)."""

from __future__ import annotations

import os
import urllib.parse

from crosslift.errors import MeshError
from crosslift.io.material import asset_file
from crosslift.io.paths import open_regular, read_regular
from crosslift.limits import mesh_file_bytes, require_memory

__all__ = ["AssetFiles", "check_head"]


class AssetFiles:
    """The files a glTF names (its buffers and images) as trimesh asks for them
    (``resolver[name]``): a regular file inside the glTF's folder only
    (:func:`crosslift.io.material.asset_file`), read in chunks; anything else (a named pipe,
    ``/dev/zero``, a file elsewhere) is refused in one line, never opened."""

    def __init__(self, path: str):
        self.path = path
        self.folder = os.path.dirname(os.path.abspath(path))

    def get(self, name) -> bytes:
        """The bytes of the file ``name`` (relative to the glTF's folder).

        Raises
        ------
        MeshError
            Not a regular file inside the folder, or too large for the memory.
        """
        name = str(name).strip()
        real, why = asset_file(name, self.folder)
        if real is None and urllib.parse.unquote(name) != name:
            real, why = asset_file(urllib.parse.unquote(name), self.folder)
        if real is None:
            raise MeshError(f"cannot read mesh {self.path}: the file {name[:200]} it names is not read ({why}; only "
                            "a regular file inside the mesh's folder is); put it beside the mesh or embed it")
        require_memory(mesh_file_bytes(os.path.getsize(real)), f"reading {real}, named by the mesh {self.path}",
                       "decimate or split the mesh, or use a machine with more memory")
        return bytes(read_regular(real, "the file named by the mesh", MeshError))

    __getitem__ = get

    def keys(self):
        """No listing: trimesh asks for the files it needs by name."""
        return []

    def __contains__(self, name) -> bool:
        return asset_file(str(name).strip(), self.folder)[0] is not None


def check_head(path: str) -> None:
    """Refuse at once a file whose first bytes are not of its format: an STL neither binary of
    the size its triangle count gives (what trimesh requires of a binary STL) nor text, a glTF
    that is not JSON text, a GLB without its magic. trimesh would parse such a file as text to
    its end (a sparse file of zeros for minutes, in gigabytes)."""
    ext = os.path.splitext(path)[1].lower()
    size = os.path.getsize(path)
    with open_regular(path, "mesh file", MeshError) as fh:
        head = fh.read(1 << 16)
    text = b"\0" not in head
    if ext == ".stl":
        count = int.from_bytes(head[80:84], "little") if len(head) >= 84 else 0
        if (len(head) >= 84 and 84 + 50 * count == size) or (text and head.lstrip().lower().startswith(b"solid")):
            return
        raise MeshError(f"cannot read mesh {path}: not a binary STL (its {count:,} triangles would take "
                        f"{84 + 50 * count:,} bytes, the file has {size:,}) nor an ASCII one; re-export it")
    if ext == ".gltf" and not (text and head.lstrip(b"\xef\xbb\xbf \t\r\n").startswith(b"{")):
        raise MeshError(f"cannot read mesh {path}: a .gltf file is JSON text, this one is not; re-export it")
    if ext == ".glb" and not head.startswith(b"glTF"):
        raise MeshError(f"cannot read mesh {path}: a .glb file starts with 'glTF', this one does not; re-export it")
