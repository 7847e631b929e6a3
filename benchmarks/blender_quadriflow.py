"""CrossLift's Blender operator against Blender's QuadriFlow on the same meshes and quad counts.

Run with the Python of a ``bpy`` environment and a temporary user folder::

    BLENDER_USER_RESOURCES=$(mktemp -d) .venv-bpy/bin/python benchmarks/blender_quadriflow.py \\
        dist/crosslift-VERSION.zip OUT_DIR [--images docs/images]

Installs the extension zip, then for every case remeshes a copy of the mesh with
``bpy.ops.object.crosslift_remesh(quads=N)`` (its defaults: the geometry prior, automatic sharp
features) and another with ``bpy.ops.object.quadriflow_remesh(target_faces=N)`` (its defaults),
times both, counts faces, non-quads and irregular vertices, and renders each result with
Workbench (grey faces, dark wireframe) into ``--images``. Writes OUT_DIR/blender_quadriflow.json
and prints the Markdown table of docs/tutorials/blender.md.
"""

import argparse
import json
import os
import sys
import time

import bpy
import numpy as np

MESHES = {"spot": "/work/shared/meshes/spot/spot_triangulated.obj",
          # noisy like a scan, on a cube: every bump is above a 35 degree sharp angle
          "bumpy_cube": "/work/shared/meshes/bumpy-cube.obj"}
# (case, mesh, quad counts)
CASES = (("suzanne", "suzanne", (2000,)), ("uv_sphere", "uv_sphere", (1000, 5000)), ("spot", "spot", (2000, 5000)),
         ("bumpy_cube", "bumpy_cube", (2000,)))


def clear_scene():
    for ob in list(bpy.data.objects):
        bpy.data.objects.remove(ob, do_unlink=True)
    for me in list(bpy.data.meshes):
        bpy.data.meshes.remove(me)


def make_mesh(kind):
    """The input object: Suzanne subdivided twice (smooth), Blender's default UV sphere, or a mesh
    file of :data:`MESHES`."""
    if kind == "suzanne":
        bpy.ops.mesh.primitive_monkey_add()
        ob = bpy.context.active_object
        ob.modifiers.new("sub", "SUBSURF").levels = 2
        bpy.ops.object.modifier_apply(modifier="sub")
    elif kind == "uv_sphere":
        bpy.ops.mesh.primitive_uv_sphere_add()
        ob = bpy.context.active_object
    else:
        bpy.ops.wm.obj_import(filepath=MESHES[kind])
        ob = bpy.context.selected_objects[0]
    bpy.ops.object.shade_smooth()
    ob.name = kind
    return ob


def select_only(ob):
    for o in bpy.context.view_layer.objects:
        o.select_set(False)
    ob.select_set(True)
    bpy.context.view_layer.objects.active = ob


def duplicate(ob, name):
    cp = ob.copy()
    cp.data = ob.data.copy()
    cp.name = name
    bpy.context.scene.collection.objects.link(cp)
    return cp


def stats(ob):
    """Faces, non-quads and interior vertices of valence other than 4."""
    me = ob.data
    sides = np.array([len(p.vertices) for p in me.polygons])
    ev = np.array([e.vertices[:] for e in me.edges], np.int64).reshape(-1, 2)
    valence = np.bincount(ev.ravel(), minlength=len(me.vertices))
    faces_per_edge = {}
    for p in me.polygons:
        for k in p.edge_keys:
            faces_per_edge[k] = faces_per_edge.get(k, 0) + 1
    boundary = np.zeros(len(me.vertices), bool)
    for (a, b), n in faces_per_edge.items():
        if n == 1:
            boundary[[a, b]] = True
    irregular = int(((valence != 4) & ~boundary).sum())
    return {"faces": int(len(sides)), "non_quads": int((sides != 4).sum()), "irregular": irregular,
            "nonmanifold_edges": int(sum(1 for n in faces_per_edge.values() if n > 2))}


def run_method(src, method, n):
    """Remesh a copy of ``src``; returns (object or None, seconds, error)."""
    work = duplicate(src, f"{src.name}_{method}_{n}")
    select_only(work)
    t0 = time.perf_counter()
    try:
        if method == "crosslift":
            bpy.ops.object.crosslift_remesh(quads=n, use_strokes=False, replace_mesh=True)
        else:
            bpy.ops.object.quadriflow_remesh(target_faces=n)
        err = None
    except RuntimeError as exc:
        err = str(exc).strip().splitlines()[-1]
    dt = time.perf_counter() - t0
    if err is None and len(work.data.polygons) == len(src.data.polygons):
        err = "no change"
    return work, dt, err


def render(ob, path, size=360):
    """Workbench picture of ``ob`` (greyscale PNG): grey faces, a dark wireframe, an orthographic
    three-quarter view."""
    scene = bpy.context.scene
    cp = duplicate(ob, ob.name + "_render")
    cp.data.materials.clear()
    for name, rgba in (("face", (0.8, 0.8, 0.8, 1)), ("wire", (0.05, 0.05, 0.05, 1))):
        mat = bpy.data.materials.get("cl_" + name) or bpy.data.materials.new("cl_" + name)
        mat.diffuse_color = rgba
        cp.data.materials.append(mat)
    for p in cp.data.polygons:
        p.material_index = 0
    V = np.array([cp.matrix_world @ v.co for v in cp.data.vertices])
    lo, hi = V.min(0), V.max(0)
    diag = float(np.linalg.norm(hi - lo))
    wire = cp.modifiers.new("wire", "WIREFRAME")
    wire.thickness, wire.use_replace, wire.material_offset, wire.use_even_offset = 0.0025 * diag, False, 1, True
    for o in scene.objects:
        o.hide_render = o is not cp
    cam_data = bpy.data.cameras.new("cam")
    cam_data.type, cam_data.ortho_scale = "ORTHO", 1.05 * float((hi - lo).max()) * 1.15
    cam = bpy.data.objects.new("cam", cam_data)
    scene.collection.objects.link(cam)
    centre = (lo + hi) / 2
    # Suzanne and the sphere face -Y; Spot faces +X
    d = np.array([1.2, 1.0, 0.6]) if ob.name.startswith("spot") else np.array([0.9, -1.4, 0.7])
    cam.location = tuple(centre + 2.0 * diag * d / np.linalg.norm(d))
    from mathutils import Vector

    cam.rotation_euler = (Vector(tuple(centre)) - cam.location).to_track_quat("-Z", "Y").to_euler()
    scene.camera = cam
    scene.render.engine = "BLENDER_WORKBENCH"
    scene.display.shading.light = "STUDIO"
    scene.display.shading.color_type = "MATERIAL"
    scene.render.resolution_x = scene.render.resolution_y = size
    scene.render.resolution_percentage = 100
    scene.render.image_settings.file_format = "PNG"
    scene.render.image_settings.color_mode = "BW"  # grey pictures: a third of the bytes
    scene.render.image_settings.compression = 100
    scene.render.filepath = path
    bpy.ops.render.render(write_still=True)
    bpy.data.objects.remove(cam, do_unlink=True)
    bpy.data.objects.remove(cp, do_unlink=True)
    for o in scene.objects:
        o.hide_render = False


def run_case(case, kind, counts, images):
    rows = []
    for n in counts:
        clear_scene()
        src = make_mesh(kind)
        tris = sum(len(p.vertices) - 2 for p in src.data.polygons)
        for method in ("crosslift", "quadriflow"):
            ob, dt, err = run_method(src, method, n)
            row = {"case": case, "input_triangles": int(tris), "asked": n, "method": method,
                   "seconds": round(dt, 1), "error": err}
            if err is None:
                row.update(stats(ob))
                if images:
                    name = f"blender_{case}_{n}_{method}.png"
                    render(ob, os.path.join(images, name))
                    row["picture"] = name
            rows.append(row)
            print(json.dumps(row), flush=True)
    return rows


def install(zip_path):
    bpy.ops.extensions.package_install_files(filepath=zip_path, repo="user_default", enable_on_install=True)
    if not hasattr(bpy.types, "OBJECT_OT_crosslift_remesh"):
        sys.exit("the extension did not register")


def table(rows):
    lines = ["| mesh (triangles) | quads asked | method | seconds | faces | non-quads | irregular vertices |",
             "|---|---|---|---|---|---|---|"]
    for r in rows:
        if r["error"]:
            lines.append(f"| {r['case']} ({r['input_triangles']}) | {r['asked']} | {r['method']} | {r['seconds']} | "
                         f"failed: {r['error']} | | |")
        else:
            lines.append(f"| {r['case']} ({r['input_triangles']}) | {r['asked']} | {r['method']} | {r['seconds']} | "
                         f"{r['faces']} | {r['non_quads']} | {r['irregular']} |")
    return "\n".join(lines)


def main():
    argv = sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else sys.argv[1:]
    p = argparse.ArgumentParser()
    p.add_argument("zip")
    p.add_argument("out")
    p.add_argument("--images", default=None)
    p.add_argument("--cases", default=",".join(c[0] for c in CASES))
    args = p.parse_args(argv)
    os.makedirs(args.out, exist_ok=True)
    if args.images:
        os.makedirs(args.images, exist_ok=True)
    install(os.path.abspath(args.zip))
    rows = []
    for case, kind, counts in CASES:
        if case in args.cases.split(","):
            rows += run_case(case, kind, counts, args.images)
    with open(os.path.join(args.out, "blender_quadriflow.json"), "w") as fh:
        json.dump({"blender": bpy.app.version_string, "rows": rows}, fh, indent=1)
    print(table(rows))


if __name__ == "__main__":
    main()
