"""Checks of the Blender extension inside headless Blender (the ``bpy`` wheel).

Run by tests/blender/test_blender_extension.py with the bpy virtual environment's Python:
``python bpy_checks.py ZIP OUT.json``. Installs the extension zip into a temporary user
resource folder (``BLENDER_USER_RESOURCES`` must point there), runs the operator on scenes built
here and writes the measurements to OUT.json; the pytest side asserts on them. Each check records
its own result, so one failure does not hide the others.
"""

import json
import math
import os
import sys
import time
import traceback
import types

import bpy
import numpy as np
from mathutils import Vector
from mathutils.bvhtree import BVHTree

ZIP, OUT = sys.argv[1], sys.argv[2]
results = {}


def check(name):
    def deco(fn):
        t0 = time.time()
        try:
            results[name] = fn() or {}
        except Exception as exc:  # noqa: BLE001 - recorded for the pytest side
            results[name] = {"exception": f"{type(exc).__name__}: {exc}", "traceback": traceback.format_exc()}
        results[name]["seconds"] = round(time.time() - t0, 2)
        return fn
    return deco


def clear_scene():
    for ob in list(bpy.data.objects):
        bpy.data.objects.remove(ob, do_unlink=True)
    for attr in ("grease_pencil", "annotation"):  # the scene's annotation (4.x, 5.x)
        if getattr(bpy.context.scene, attr, None) is not None:
            setattr(bpy.context.scene, attr, None)
    gps = grease_pencils()
    for gp in list(gps or ()):
        gps.remove(gp)


def grease_pencils():
    """The Grease Pencil (v3) datablocks: ``grease_pencils_v3`` in 4.3 to 4.5, ``grease_pencils``
    in 5.0; None in 4.2 (legacy Grease Pencil only)."""
    if hasattr(bpy.data, "grease_pencils_v3"):
        return bpy.data.grease_pencils_v3
    return bpy.data.grease_pencils if bpy.app.version >= (5, 0, 0) else None


def world_mesh(ob):
    dg = bpy.context.evaluated_depsgraph_get()
    ev = ob.evaluated_get(dg)
    me = ev.to_mesh()
    M = np.array(ob.matrix_world)
    co = np.array([v.co for v in me.vertices])
    V = co @ M[:3, :3].T + M[:3, 3]
    polys = [list(p.vertices) for p in me.polygons]
    ev.to_mesh_clear()
    return V, polys


def run_op(**kw):
    """The operator; returns None on success or the error text Blender raised."""
    try:
        res = bpy.ops.object.crosslift_remesh(**kw)
    except RuntimeError as exc:
        return str(exc)
    return None if res == {"FINISHED"} else f"returned {res}"


@check("install")
def _install():
    t0 = time.time()
    bpy.ops.extensions.package_install_files(filepath=ZIP, repo="user_default", enable_on_install=True)
    enabled = "bl_ext.user_default.crosslift" in bpy.context.preferences.addons
    out = {"enabled": enabled, "install_s": round(time.time() - t0, 1),
           "has_operator": hasattr(bpy.types, "OBJECT_OT_crosslift_remesh"),
           "panel": hasattr(bpy.types, "VIEW3D_PT_crosslift")}
    if enabled:
        prefs = bpy.context.preferences.addons["bl_ext.user_default.crosslift"].preferences
        out["key_subtypes"] = [prefs.bl_rna.properties[k].subtype for k in ("gemini_api_key", "openai_api_key")]
        settings = bpy.types.Scene.bl_rna.properties["crosslift"].fixed_type
        # nothing key-like may live on the scene (it would be saved into the .blend)
        out["scene_key_props"] = [p.identifier for p in settings.properties if "key" in p.identifier]
        # the bundled wheels import in the worker's interpreter, next to Blender's numpy
        import importlib
        import subprocess

        job = importlib.import_module("bl_ext.user_default.crosslift.job")
        code = ("import numpy, scipy, cv2, igl, embreex, cholespy, trimesh, PIL, openai, google.genai, "
                "crosslift, os, importlib.util as u; from crosslift.core.linsolve import resolve_backend; "
                "print(numpy.__version__, os.path.dirname(crosslift.__file__), u.find_spec('cvxopt') is None, "
                "resolve_backend('auto'))")
        r = subprocess.run([job.python_executable(), "-c", code], env=job.worker_environment(), capture_output=True,
                           text=True, cwd=job.HERE)
        out["imports"] = (r.stdout.strip() or r.stderr.strip()[-500:])
        out["ext_dir"] = job.HERE
    return out


def suzanne():
    clear_scene()
    bpy.ops.mesh.primitive_monkey_add()
    ob = bpy.context.active_object
    mod = ob.modifiers.new("sub", "SUBSURF")
    mod.levels = 1
    bpy.ops.object.modifier_apply(modifier=mod.name)
    mod = ob.modifiers.new("tri", "TRIANGULATE")
    bpy.ops.object.modifier_apply(modifier=mod.name)
    bpy.ops.object.shade_smooth()
    for name in ("Skin", "Eyes"):
        ob.data.materials.append(bpy.data.materials.new(name))
    idx = np.array([1 if p.center.x > 0 else 0 for p in ob.data.polygons], np.int32)
    ob.data.polygons.foreach_set("material_index", idx)
    ob.scale = (1.5, 1.0, 0.8)
    ob.rotation_euler = (math.radians(30), math.radians(-20), math.radians(50))
    ob.location = (3.0, -2.0, 1.5)
    bpy.context.view_layer.update()
    return ob


@check("suzanne")
def _suzanne():
    ob = suzanne()
    before = np.array([v.co for v in ob.data.vertices])
    M0 = np.array(ob.matrix_world)
    t0 = time.time()
    err = run_op(quads=1500)  # the defaults: the geometry prior, automatic sharp features
    out = {"error": err, "op_s": round(time.time() - t0, 1)}
    q = bpy.data.objects.get("Suzanne_quads")
    out["exists"] = q is not None
    if q is None:
        return out
    Vq, Pq = world_mesh(q)
    Vs, Ps = world_mesh(ob)
    diag = float(np.linalg.norm(Vs.max(0) - Vs.min(0)))
    tris = BVHTree.FromPolygons([tuple(v) for v in Vs], Ps)
    d_q = [(tris.find_nearest(Vector(p))[3]) for p in Vq]
    quads = BVHTree.FromPolygons([tuple(v) for v in Vq], Pq)
    d_s = [(quads.find_nearest(Vector(p))[3]) for p in Vs]
    out.update(
        sides=sorted({len(p) for p in Pq}), faces=len(Pq),
        bbox_err=float(np.abs(np.concatenate([Vq.min(0) - Vs.min(0), Vq.max(0) - Vs.max(0)])).max() / diag),
        max_dist_to_input=float(max(d_q) / diag), max_dist_from_input=float(max(d_s) / diag),
        materials=[m.name for m in q.data.materials],
        material_indices=sorted({p.material_index for p in q.data.polygons}),
        same_matrix=bool(np.allclose(np.array(q.matrix_world), M0)),
        original_untouched=bool(np.array_equal(before, np.array([v.co for v in ob.data.vertices]))
                                and np.allclose(np.array(ob.matrix_world), M0)),
        undo_flag="UNDO" in bpy.types.OBJECT_OT_crosslift_remesh.bl_options,
        source_active=bpy.context.view_layer.objects.active == ob and ob.select_get() and not q.select_get(),
        uv_layers=[u.name for u in q.data.uv_layers], smooth=all(p.use_smooth for p in q.data.polygons),
        in_collections=[c.name for c in q.users_collection] == [c.name for c in ob.users_collection])
    return out


def sphere_with_strokes(angle_deg):
    """A UV sphere of radius 1 at the origin and Grease Pencil strokes on its front (-Y) half:
    parallel lines at ``angle_deg`` from the X axis in the X-Z plane, placed on the surface by ray
    casts along +Y (as drawing with 'Surface' placement does)."""
    clear_scene()
    bpy.ops.mesh.primitive_uv_sphere_add(segments=48, ring_count=24, radius=1.0)
    ob = bpy.context.active_object
    bpy.context.view_layer.update()
    dg = bpy.context.evaluated_depsgraph_get()
    a = math.radians(angle_deg)
    d = np.array([math.cos(a), 0.0, math.sin(a)])
    n = np.array([-math.sin(a), 0.0, math.cos(a)])
    lines = []
    for off in np.linspace(-0.6, 0.6, 7):
        pts = []
        for t in np.linspace(-0.75, 0.75, 40):
            p = off * n + t * d
            hit, loc, *_ = bpy.context.scene.ray_cast(dg, Vector((p[0], -3.0, p[2])), Vector((0, 1, 0)))
            if hit:
                pts.append(tuple(loc))
        lines.append(pts)
    if grease_pencils() is not None:
        grease_pencil_object(lines)
    else:  # 4.2: an annotation (the legacy grease pencil data)
        annotation(lines)
    for o in bpy.context.selected_objects:
        o.select_set(False)
    ob.select_set(True)
    bpy.context.view_layer.objects.active = ob
    return ob


def grease_pencil_object(lines):
    """A Grease Pencil (v3, Blender 4.3+) object with the polylines as strokes."""
    gp = grease_pencils().new("Strokes")
    layer = gp.layers.new("Lines")
    drawing = layer.frames.new(bpy.context.scene.frame_current).drawing
    drawing.add_strokes([len(p) for p in lines])
    for st, pts in zip(drawing.strokes, lines):
        for pt, co in zip(st.points, pts):
            pt.position = co
    bpy.context.scene.collection.objects.link(bpy.data.objects.new("Strokes", gp))


def annotation(lines):
    """The scene's annotation with the polylines as 3D strokes (Blender 4.2)."""
    scene = bpy.context.scene
    gp = scene.grease_pencil or bpy.data.grease_pencils.new("Annotations")
    scene.grease_pencil = gp
    for layer in list(gp.layers):
        gp.layers.remove(layer)
    frame = gp.layers.new("Lines").frames.new(scene.frame_current)
    for pts in lines:
        st = frame.strokes.new()
        st.display_mode = "3DSPACE"
        st.points.add(len(pts))
        for pt, co in zip(st.points, pts):
            pt.co = co


def front_edge_deviation(q, angle_deg, cap=-0.8):
    """Mean 4-RoSy angle (degrees) between the quad edges on the front (centre y < ``cap``) and
    the direction ``angle_deg`` in the X-Z plane (the front's tangent plane)."""
    V, P = world_mesh(q)
    dev = []
    for poly in P:
        c = V[poly].mean(0)
        if c[1] > cap:
            continue
        for i in range(len(poly)):
            e = V[poly[(i + 1) % len(poly)]] - V[poly[i]]
            t = math.degrees(math.atan2(e[2], e[0]))
            r = (t - angle_deg) % 90.0
            dev.append(min(r, 90.0 - r))
    return float(np.mean(dev)) if dev else None, len(dev)


@check("strokes")
def _strokes():
    out = {}
    for ang in (0.0, 30.0):
        ob = sphere_with_strokes(ang)
        err = run_op(prior="SMOOTH", quads=800, sharp_mode="OFF", resolution=256, use_strokes=True)
        q = bpy.data.objects.get("Sphere_quads")
        if err or q is None:
            out[f"error_{ang:g}"] = err or "no Sphere_quads"
            continue
        mine, n = front_edge_deviation(q, ang)
        other, _ = front_edge_deviation(q, 30.0 - ang)
        out[f"dev_{ang:g}"] = mine
        out[f"dev_other_{ang:g}"] = other
        out[f"edges_{ang:g}"] = n
        out[f"sides_{ang:g}"] = sorted({len(p.vertices) for p in q.data.polygons})
        bpy.data.objects.remove(ob, do_unlink=True)
    return out


@check("texture")
def _texture():
    """TEXTURE prior: a cube (subdivided, with Blender's default cube UVs: one square per side)
    whose image texture has diagonal stripes gives quads at 45 degrees to the cube's edges."""
    clear_scene()
    bpy.ops.mesh.primitive_cube_add(size=2.0)
    ob = bpy.context.active_object
    mod = ob.modifiers.new("sub", "SUBSURF")
    mod.subdivision_type = "SIMPLE"
    mod.levels = 3
    img = bpy.data.images.new("stripes", 256, 256)
    jj, ii = np.meshgrid(np.arange(256), np.arange(256))
    px = np.where(((jj + ii) // 6) % 2, 0.1, 0.9)
    rgba = np.stack([px, px, px, np.ones_like(px)], axis=2).astype(np.float32)
    img.pixels.foreach_set(rgba.ravel())
    mat = bpy.data.materials.new("Striped")
    mat.use_nodes = True
    tex = mat.node_tree.nodes.new("ShaderNodeTexImage")
    tex.image = img
    bsdf = mat.node_tree.nodes["Principled BSDF"]
    mat.node_tree.links.new(tex.outputs["Color"], bsdf.inputs["Base Color"])
    ob.data.materials.append(mat)
    err = run_op(prior="TEXTURE", quads=800, sharp_mode="OFF", use_marked_edges=False, resolution=256,
                 use_strokes=False)
    q = bpy.data.objects.get("Cube_quads")
    if err or q is None:
        return {"error": err or "no Cube_quads"}
    dev, n = front_edge_deviation(q, 45.0, cap=-0.99)
    other, _ = front_edge_deviation(q, 0.0, cap=-0.99)
    return {"error": None, "dev": dev, "dev_other": other, "edges": n,
            "sides": sorted({len(p.vertices) for p in q.data.polygons}),
            "materials": [m.name for m in q.data.materials]}


@check("errors")
def _errors():
    clear_scene()
    out = {"no_selection": run_op(prior="CURVATURE", quads=500)}
    me = bpy.data.meshes.new("Wire")
    me.from_pydata([(0, 0, 0), (1, 0, 0), (1, 1, 0)], [(0, 1), (1, 2)], [])
    ob = bpy.data.objects.new("Wire", me)
    bpy.context.scene.collection.objects.link(ob)
    bpy.context.view_layer.objects.active = ob
    ob.select_set(True)
    out["no_faces"] = run_op(prior="CURVATURE", quads=500)
    out["flux_unconfigured"] = run_op(prior="FLUX", quads=500)
    out["objects_after"] = sorted(o.name for o in bpy.data.objects)
    return out


@check("cancel")
def _cancel():
    import importlib

    ob = suzanne()
    pkg = "bl_ext.user_default.crosslift"
    gather = importlib.import_module(pkg + ".gather")
    job_mod = importlib.import_module(pkg + ".job")
    op_mod = importlib.import_module(pkg + ".remesh_op")
    arrays = gather.mesh_arrays(ob, bpy.context.evaluated_depsgraph_get())
    for k in ("frame", "flipped", "smooth"):
        arrays.pop(k, None)
    job = job_mod.RemeshJob(arrays, dict(prior="geometry", quads=40000, resolution=256))
    t0 = time.time()
    while job.stage == "starting" and time.time() - t0 < 60 and not job.poll():
        time.sleep(0.05)
    started = job.stage
    # Esc through the operator's modal handler (no event loop in background mode: call it directly)
    reports = []
    fake = types.SimpleNamespace(_job=job, _timer=None, report=lambda kind, msg: reports.append(msg))
    cls = op_mod.OBJECT_OT_crosslift_remesh
    fake._stop_ui = lambda ctx: None
    fake.cancel_job = lambda ctx: cls.cancel_job(fake, ctx)
    t1 = time.time()
    ret = cls.modal(fake, bpy.context, types.SimpleNamespace(type="ESC", value="PRESS"))
    return {"started_stage": started, "returned": sorted(ret), "reports": reports,
            "exit_code": job.proc.returncode, "stop_s": round(time.time() - t1, 2),
            "dir_removed": not os.path.exists(job.dir),
            "no_new_object": bpy.data.objects.get("Suzanne_quads") is None}


@check("marked_edges")
def _marked_edges():
    """Edges marked sharp or as seams reach the worker as feature edges (vertex pairs)."""
    import importlib

    gather = importlib.import_module("bl_ext.user_default.crosslift.gather")
    ob = suzanne()
    me = ob.data
    sharp = me.attributes.get("sharp_edge") or me.attributes.new("sharp_edge", "BOOLEAN", "EDGE")
    flags = np.zeros(len(me.edges), bool)
    flags[[0, 1, 2]] = True
    sharp.data.foreach_set("value", flags)
    for i in (10, 11):
        me.edges[i].use_seam = True
    want = sorted(tuple(sorted(me.edges[i].vertices)) for i in (0, 1, 2, 10, 11))
    arrays = gather.mesh_arrays(ob, bpy.context.evaluated_depsgraph_get(), use_marked_edges=True)
    got = sorted(tuple(sorted(map(int, e))) for e in arrays["features"])
    off = gather.mesh_arrays(ob, bpy.context.evaluated_depsgraph_get(), use_marked_edges=False)
    err = run_op(prior="SMOOTH", quads=800, sharp_mode="OFF", resolution=256, use_strokes=False)
    return {"same": got == want, "count": len(got), "off": "features" in off, "error": err}


@check("keys")
def _keys():
    """A key entered in the preferences must not end up in a saved .blend."""
    prefs = bpy.context.preferences.addons["bl_ext.user_default.crosslift"].preferences
    secret = "sk-crosslift-test-7f3a9b"
    prefs.openai_api_key = secret
    path = os.path.join(os.path.dirname(OUT), "keys.blend")
    bpy.ops.wm.save_as_mainfile(filepath=path, compress=False)
    with open(path, "rb") as fh:
        data = fh.read()
    prefs.openai_api_key = ""
    return {"saved_bytes": len(data), "key_in_blend": secret.encode() in data}


class FakeLayout:
    """Records what a panel draws (headless Blender has no UI to draw into)."""

    def __init__(self):
        self.props = []

    def column(self):
        return self

    def prop(self, data, name, **kw):
        getattr(data, name)
        self.props.append(name)

    def prop_search(self, data, name, search_data, search_name, **kw):
        getattr(data, name), getattr(search_data, search_name)
        self.props.append(name)

    def label(self, **kw):
        pass

    def operator(self, idname, **kw):
        return types.SimpleNamespace()


def draw_panel():
    """The panel's fields, drawn for the active mesh."""
    clear_scene()
    bpy.ops.mesh.primitive_monkey_add()
    layout = FakeLayout()
    panel = types.SimpleNamespace(layout=layout)
    bpy.types.VIEW3D_PT_crosslift.draw(panel, bpy.context)
    return layout.props


@check("defaults")
def _defaults():
    """The operator's defaults are the command line's, and the default UV sphere gives quads."""
    props = bpy.ops.object.crosslift_remesh.get_rna_type().properties
    out = {name: props[name].default for name in ("prior", "sharp_mode", "symmetry", "adaptive", "time_limit",
                                                  "replace_mesh")}
    out["priors"] = [i.identifier for i in props["prior"].enum_items]
    import importlib

    op_mod = importlib.import_module("bl_ext.user_default.crosslift.remesh_op")
    scene_settings = bpy.context.scene.crosslift
    out["settings_missing"] = [n for n in op_mod.SETTINGS if n not in props or not hasattr(scene_settings, n)]
    out["panel_drawn"] = draw_panel()
    clear_scene()
    bpy.ops.mesh.primitive_uv_sphere_add()
    t0 = time.time()
    out["sphere_error"] = run_op(quads=1000)
    q = bpy.data.objects.get("Sphere_quads")
    out["sphere_quads"] = len(q.data.polygons) if q else 0
    out["sphere_s"] = round(time.time() - t0, 1)
    return out


@check("placement")
def _placement():
    """Parent, negative scale, Edit Mode, UVs, colours and smooth shading carried to the result;
    Replace Mesh puts the quads into the object and Undo-able (a new mesh datablock)."""
    clear_scene()
    bpy.ops.object.empty_add(location=(1.0, 2.0, 0.0))
    parent = bpy.context.active_object
    bpy.ops.mesh.primitive_ico_sphere_add(subdivisions=4, radius=1.0)
    ob = bpy.context.active_object
    ob.parent = parent
    ob.scale = (-1.0, 1.0, 1.0)
    ob.rotation_euler = (0.0, 0.0, math.radians(30))
    bpy.ops.object.shade_smooth()
    me = ob.data
    me.uv_layers.active = me.uv_layers.new(name="Paint")
    col = me.color_attributes.new("Tint", "FLOAT_COLOR", "POINT")
    rgba = np.array([[0.5 + 0.5 * v.co.x, 0.2, 0.5 - 0.5 * v.co.x, 1.0] for v in me.vertices], np.float32)
    col.data.foreach_set("color", rgba.ravel())
    bpy.ops.object.mode_set(mode="EDIT")
    err = run_op(quads=400, density_attribute="Tint", time_limit=120.0)
    q = bpy.data.objects.get("Icosphere_quads")
    out = {"error": err, "exists": q is not None, "source_mode": ob.mode}
    if q is None:
        return out
    Vq, _ = world_mesh(q)
    # the painted density: red (local +x) 4x the quads per area of blue (local -x)
    area = np.array([p.area for p in q.data.polygons])
    cx = np.array([p.center.x for p in q.data.polygons])
    out["area_ratio"] = float(area[cx < -0.5].mean() / area[cx > 0.5].mean())
    # wound outwards in the object's own coordinates, as the source (a negative scale flips both)
    normals_out = np.mean([p.normal.dot(p.center) > 0 for p in q.data.polygons])
    colors = np.array([c.color[:] for c in q.data.color_attributes["Tint"].data]) if "Tint" in \
        q.data.color_attributes else np.zeros((0, 4))
    out.update(parent=q.parent.name if q.parent else None, scale=list(q.scale),
               same_matrix=bool(np.allclose(np.array(q.matrix_world), np.array(ob.matrix_world))),
               radius_err=float(np.abs(np.linalg.norm(Vq - np.array(ob.matrix_world.translation), axis=1) - 1).max()),
               outward=float(normals_out), uv_layers=[u.name for u in q.data.uv_layers],
               color_range=[float(colors[:, 0].min()), float(colors[:, 0].max())] if len(colors) else None,
               smooth=all(p.use_smooth for p in q.data.polygons), active=bpy.context.view_layer.objects.active.name)
    mesh_before = ob.data.name
    out["replace_error"] = run_op(quads=300, replace_mesh=True)
    out["replaced"] = dict(objects=sorted(o.name for o in bpy.data.objects), sides=sorted(
        {len(p.vertices) for p in ob.data.polygons}), faces=len(ob.data.polygons), mesh=ob.data.name,
        mesh_before=mesh_before)
    return out


@check("mirror")
def _mirror():
    """Half of Suzanne under a Mirror and a Subsurf modifier, remeshed with Symmetry X: a closed,
    manifold, mirror-symmetric result."""
    clear_scene()
    bpy.ops.mesh.primitive_monkey_add()
    ob = bpy.context.active_object
    bpy.ops.object.mode_set(mode="EDIT")
    bpy.ops.mesh.select_all(action="DESELECT")
    bpy.ops.object.mode_set(mode="OBJECT")
    for v in ob.data.vertices:
        v.select = v.co.x < -1e-6
    bpy.ops.object.mode_set(mode="EDIT")
    bpy.ops.mesh.delete(type="VERT")
    bpy.ops.object.mode_set(mode="OBJECT")
    ob.modifiers.new("mirror", "MIRROR").use_clip = True
    ob.modifiers.new("sub", "SUBSURF").levels = 1
    err = run_op(quads=1200, symmetry="X")
    q = bpy.data.objects.get("Suzanne_quads")
    if q is None:
        return {"error": err}
    import bmesh

    bm = bmesh.new()
    bm.from_mesh(q.data)
    nonmanifold = sum(1 for e in bm.edges if not e.is_manifold and not e.is_boundary)
    V = np.array([v.co for v in bm.verts])
    bm.free()
    d = np.linalg.norm(V[:, None, :] - (V * [-1, 1, 1])[None, :, :], axis=2)
    mirror_err = float(d.min(1).max())
    return {"error": err, "nonmanifold": nonmanifold, "mirror_err": mirror_err, "faces": len(q.data.polygons),
            "sides": sorted({len(p.vertices) for p in q.data.polygons})}


with open(OUT, "w") as fh:
    json.dump(results, fh, indent=1, default=str)
