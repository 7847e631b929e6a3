"""Writing results: field files, per-view pictures, diagnostics. Every file goes through
:func:`crosslift.fieldio.atomic_write`, so an interrupted run leaves no half-written file."""

from __future__ import annotations

import json
import os

import numpy as np

from .fieldio import FieldData, atomic_write, save_field, write_rawfield, write_rosy, write_sharp
from .geometry import face_normals

__all__ = ["write_field", "write_view_outputs", "write_json", "save_image"]


def write_json(path, obj) -> None:
    def default(o):
        if isinstance(o, np.generic):
            return o.item()
        if isinstance(o, np.ndarray):
            return o.tolist()
        return str(o)

    with atomic_write(path) as fh:
        json.dump(obj, fh, indent=2, default=default)


def save_image(path, image: np.ndarray) -> None:
    """Write a (H, W[, 3]) uint8 image as PNG atomically."""
    from PIL import Image

    with atomic_write(path, "wb") as fh:
        Image.fromarray(np.ascontiguousarray(image)).save(fh, format="PNG")


def write_field(out_dir, mesh, fr, n: int = 4, sharp=None, picture: bool = True) -> dict:
    """field.npz, field.rosy (QuadWild), field.rawfield (Directional), field.sharp, field.png."""
    os.makedirs(out_dir, exist_ok=True)
    sv = fr.singular_vertices
    data = FieldData(mesh.V, mesh.F, fr.face_dirs, fr.power, sv, fr.indices[sv], n, mesh.face_map)
    paths = {"field": os.path.join(out_dir, "field.npz")}
    save_field(paths["field"], data)
    paths["rosy"] = os.path.join(out_dir, "field.rosy")
    write_rosy(paths["rosy"], fr.face_dirs, n)
    paths["rawfield"] = os.path.join(out_dir, "field.rawfield")
    write_rawfield(paths["rawfield"], fr.face_dirs, face_normals(mesh.V, mesh.F), n)
    if sharp is not None and len(sharp):
        paths["sharp"] = os.path.join(out_dir, "field.sharp")
        write_sharp(paths["sharp"], sharp)
    if picture:
        from .pictures import field_picture

        paths["picture"] = os.path.join(out_dir, "field.png")
        save_image(paths["picture"], field_picture(mesh.V, mesh.F, fr.power, n=n, singular_vertices=sv,
                                                   singular_indices=fr.indices[sv]))
    return paths


def write_view_outputs(out_dir, mesh, stages: dict, fr, n: int = 4) -> list[dict]:
    """Per guidance image: the guidance image, the kept directions and the per-view field."""
    from .pictures import direction_overlay, view_field_picture

    os.makedirs(out_dir, exist_ok=True)
    render, guidance, dirs = stages["render"], stages["guidance"], stages["directions"]
    counts: dict = {}
    rows = []
    for k, (img, v) in enumerate(zip(guidance.images, guidance.view)):
        view = render.views[v]
        s = counts.get(v, 0)
        counts[v] = s + 1
        tag = view.name if s == 0 else f"{view.name}_s{s}"
        row = {"view": view.name, "guidance": os.path.join(out_dir, f"{tag}_guidance.png"),
               "directions": os.path.join(out_dir, f"{tag}_directions.png")}
        save_image(row["guidance"], img)
        d = dirs[k]
        save_image(row["directions"], direction_overlay(img, d.mask, d.directions))
        if fr.view_fields:
            vf = fr.view_fields[k]
            row["field"] = os.path.join(out_dir, f"{tag}_field.png")
            save_image(row["field"], view_field_picture(mesh.V, mesh.F, vf.field, vf.defined, view.raster, n=n))
        rows.append(row)
    return rows
