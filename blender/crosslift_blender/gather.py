"""What the worker needs from Blender, as numpy arrays: the evaluated mesh in world space, the
material of each triangle, marked edges, UVs and texture, and the strokes drawn in the scene."""

from __future__ import annotations

import numpy as np


class GatherError(Exception):
    """Input the add-on cannot remesh; the message is one line for the user."""


def _foreach(coll, attr, n, dtype, width=1):
    a = np.empty(n * width, dtype=dtype)
    coll.foreach_get(attr, a)
    return a.reshape(n, width) if width > 1 else a


def object_frame(obj) -> np.ndarray:
    """4x4 rigid transform from the object's frame to world space: the rotation of the polar
    decomposition of ``matrix_world`` (a proper rotation, also under a negative scale) and its
    translation. In this frame the mesh has its world shape and the object's axes."""
    M = np.array(obj.matrix_world, dtype=np.float64)
    U, _, Vt = np.linalg.svd(M[:3, :3])
    R = U @ Vt
    if np.linalg.det(R) < 0:
        R = U @ np.diag([1.0, 1.0, -1.0]) @ Vt
    out = np.eye(4)
    out[:3, :3], out[:3, 3] = R, M[:3, 3]
    return out


def to_frame(frame: np.ndarray, P: np.ndarray) -> np.ndarray:
    """World points ``P`` (k, 3) in the frame of :func:`object_frame`."""
    return (np.asarray(P, np.float64) - frame[:3, 3]) @ frame[:3, :3]


def mesh_arrays(obj, depsgraph, use_marked_edges: bool = True, want_texture: bool = False,
                density_attribute: str = "") -> dict:
    """The triangles of ``obj`` with its modifiers applied (the original is not changed), in the
    object's frame (:func:`object_frame`).

    Returns a dict with ``V`` (n, 3), ``F`` (m, 3) (wound outwards in world space: reversed under
    a negative scale), ``material`` (m,), ``features`` (k, 2) (edges marked sharp or as seams),
    ``uv`` (m, 3, 2) of the active UV map, ``vertex_colors`` (n, 3) of the active colour
    attribute, ``density_colors`` (n, 3) of ``density_attribute``, ``smooth`` (share of smooth
    faces), ``flipped`` and, with ``want_texture``, ``texture``."""
    ev = obj.evaluated_get(depsgraph)
    me = ev.to_mesh()
    try:
        me.calc_loop_triangles()
        nv, nt = len(me.vertices), len(me.loop_triangles)
        if nt == 0:
            raise GatherError(f"'{obj.name}' has no faces; CrossLift remeshes surfaces (add faces or pick "
                              "another object)")
        co = _foreach(me.vertices, "co", nv, np.float64, 3)
        M = np.array(obj.matrix_world, dtype=np.float64)
        frame = object_frame(obj)
        flipped = bool(np.linalg.det(M[:3, :3]) < 0)
        F = _foreach(me.loop_triangles, "vertices", nt, np.int64, 3)
        loops = _foreach(me.loop_triangles, "loops", nt, np.int64, 3)
        if flipped:  # a mirror image: the world's outside is the other winding
            F, loops = F[:, ::-1].copy(), loops[:, ::-1].copy()
        out = {"V": to_frame(frame, co @ M[:3, :3].T + M[:3, 3]), "F": F,
               "material": _foreach(me.loop_triangles, "material_index", nt, np.int64),
               "frame": frame, "flipped": flipped}
        if use_marked_edges and len(me.edges):
            out["features"] = marked_edges(me)
        out.update(surface_attributes(me, loops, density_attribute))
        if want_texture:
            tex = image_texture(obj)
            if tex is not None and "uv" in out:
                out["texture"] = tex
        return out
    finally:
        ev.to_mesh_clear()


def marked_edges(me) -> np.ndarray:
    """(k, 2) vertex pairs of the edges marked sharp or as seams."""
    ne = len(me.edges)
    ev_ = _foreach(me.edges, "vertices", ne, np.int64, 2)
    mark = _foreach(me.edges, "use_seam", ne, bool)
    sharp = me.attributes.get("sharp_edge")
    if sharp is not None and sharp.domain == "EDGE":
        s = np.empty(ne, bool)
        sharp.data.foreach_get("value", s)
        mark |= s
    return ev_[mark]


def point_colors(me, attr) -> np.ndarray | None:
    """(n, 3) linear RGB of a colour attribute at the vertices (a corner attribute averaged)."""
    if attr is None or attr.domain not in ("POINT", "CORNER"):
        return None
    k = len(attr.data)
    rgba = _foreach(attr.data, "color", k, np.float64, 4)
    if attr.domain == "POINT":
        return rgba[:, :3]
    vi = _foreach(me.loops, "vertex_index", len(me.loops), np.int64)
    out = np.zeros((len(me.vertices), 3))
    np.add.at(out, vi, rgba[:, :3])
    count = np.bincount(vi, minlength=len(me.vertices))[:, None]
    return out / np.maximum(count, 1)


def surface_attributes(me, loops: np.ndarray, density_attribute: str = "") -> dict:
    """UVs of the active UV map per triangle corner, the active colour attribute, the density's
    colour attribute and the share of smooth-shaded faces, as :func:`mesh_arrays` returns them."""
    out = {}
    uvl = me.uv_layers.active
    if uvl is not None:
        out["uv"] = _foreach(uvl.data, "uv", len(me.loops), np.float64, 2)[loops]
    colors = getattr(me, "color_attributes", None)
    if colors is not None and len(colors):
        c = point_colors(me, colors.active_color if colors.active_color is not None else colors[0])
        if c is not None:
            out["vertex_colors"] = c
    if density_attribute:
        attr = colors.get(density_attribute) if colors is not None else None
        c = point_colors(me, attr)
        if c is None:
            raise GatherError(f"the Density attribute '{density_attribute}' is not a colour attribute of the "
                              "mesh; paint one (Vertex Paint) or clear the field")
        out["density_colors"] = c
    n = len(me.polygons)
    if n:
        out["smooth"] = float(_foreach(me.polygons, "use_smooth", n, bool).mean())
    return out


def image_texture(obj):
    """The first image of an Image Texture node in the object's materials (preferring one that
    feeds a Base Color) as (h, w, 3) uint8, row 0 at the top; None when there is none."""
    found = []
    for slot in obj.material_slots:
        mat = slot.material
        if mat is None or not mat.use_nodes or mat.node_tree is None:
            continue
        for node in mat.node_tree.nodes:
            if node.type == "TEX_IMAGE" and node.image is not None:
                linked = any(k.to_socket.name == "Base Color" for o in node.outputs for k in o.links)
                found.append((not linked, node.image))
    if not found:
        return None
    img = sorted(found, key=lambda t: t[0])[0][1]
    w, h = img.size
    if w == 0 or h == 0:
        return None
    px = np.empty(w * h * img.channels, np.float32)
    img.pixels.foreach_get(px)
    px = px.reshape(h, w, img.channels)[::-1, :, :3]  # Blender stores the bottom row first
    if px.shape[2] == 1:
        px = np.repeat(px, 3, axis=2)
    return np.clip(px * 255.0 + 0.5, 0, 255).astype(np.uint8)


def _current_frame(layer, frame_current: int):
    """The layer's frame shown at ``frame_current`` (``active_frame`` is None until the scene has
    been drawn or its frame set, as in a script or headless)."""
    if layer.active_frame is not None:
        return layer.active_frame
    shown = [f for f in layer.frames if f.frame_number <= frame_current]
    return max(shown, key=lambda f: f.frame_number) if shown else None


def _legacy_strokes(gp, M=None, frame_current: int = 1) -> list:
    """Strokes of a legacy grease pencil datablock (annotations in 4.x; GP objects in 4.2)."""
    out = []
    for layer in gp.layers:
        if getattr(layer, "annotation_hide", False) or getattr(layer, "hide", False):
            continue
        frame = _current_frame(layer, frame_current)
        if frame is None:
            continue
        for st in frame.strokes:
            # screen-space annotations (2D) have no place on the object
            if getattr(st, "display_mode", "3DSPACE") != "3DSPACE" or len(st.points) < 2:
                continue
            P = _foreach(st.points, "co", len(st.points), np.float64, 3)
            out.append(P if M is None else P @ M[:3, :3].T + M[:3, 3])
    return out


def strokes(context) -> list:
    """World-space polylines (k, 3) of the scene's annotations and visible Grease Pencil objects
    (their current frame)."""
    out = []
    scene = context.scene
    for attr in ("grease_pencil", "annotation"):  # 4.x, 5.x
        data = getattr(scene, attr, None)
        if data is not None and hasattr(data, "layers"):
            out += _legacy_strokes(data, frame_current=scene.frame_current)
            break
    for ob in scene.objects:
        if ob.type not in ("GREASEPENCIL", "GPENCIL") or not ob.visible_get():
            continue
        M = np.array(ob.matrix_world, dtype=np.float64)
        if ob.type == "GPENCIL":
            out += _legacy_strokes(ob.data, M, scene.frame_current)
            continue
        for layer in ob.data.layers:
            if layer.hide:
                continue
            frame = layer.current_frame()
            if frame is None or frame.drawing is None:
                continue
            for st in frame.drawing.strokes:
                pts = st.points
                if len(pts) < 2:
                    continue
                P = np.array([p.position for p in pts], dtype=np.float64)
                out.append(P @ M[:3, :3].T + M[:3, 3])
    return out
