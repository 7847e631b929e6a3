"""``bpy.ops.object.crosslift_remesh``: remesh the active mesh object into ``<name>_quads``.

The work runs in a background process (:mod:`job`); invoked from the UI the operator is modal,
polls the process from a timer, shows a progress bar and the stage in the status bar, and Esc
cancels it. Called from a script (``execute``) it waits for the process. Every failure reaches
the user as one line through ``self.report``.
"""

from __future__ import annotations

import os

import bpy
import numpy as np
from bpy.props import BoolProperty, EnumProperty, FloatProperty, IntProperty, StringProperty

from . import gather
from .job import JobError, RemeshJob

PRIORS = [
    ("GEOMETRY", "Geometry", "The command line's default: principal directions where the curvature is clear, "
                             "the smoothest field elsewhere (no images)"),
    ("CURVATURE", "Curvature", "Principal curvature directions (no images)"),
    ("SMOOTH", "Smooth", "The smoothest field (no images)"),
    ("TEXTURE", "Texture", "Follow the edges of the object's image texture"),
    ("IMAGES", "Images", "Your own guidance images: a folder of VIEW_guidance.png"),
    ("GEMINI", "Gemini", "Gemini image API (key in the add-on preferences)"),
    ("OPENAI", "OpenAI", "OpenAI image API (key in the add-on preferences)"),
    ("FLUX", "Flux", "Flux with a depth ControlNet (needs a configured torch environment)"),
    ("SD", "Stable Diffusion", "Stable Diffusion with a depth ControlNet (needs a configured torch environment)"),
]
SHARP_MODES = [
    ("AUTO", "Auto", "Long, steady chains of sharp edges (rims and creases), as the command line does; "
                     "noise on scans is left alone"),
    ("OFF", "Off", "No sharp edges (marked edges still count)"),
    ("ANGLE", "Angle", "Every edge above the Sharp Angle"),
]
SYMMETRY = [
    ("NONE", "None", "No mirror symmetry"),
    ("X", "X", "Mirror about the object's X axis (the plane's offset fitted)"),
    ("Y", "Y", "Mirror about the object's Y axis"),
    ("Z", "Z", "Mirror about the object's Z axis"),
    ("AUTO", "Auto", "The best mirror plane, refused when none fits"),
]
# the settings the panel hands to the operator (and the job's options, by the same names)
SETTINGS = ("prior", "quads", "sharp_mode", "sharp_angle", "use_marked_edges", "use_strokes", "images_dir",
            "resolution", "time_limit", "symmetry", "adaptive", "density_attribute", "replace_mesh")
DIFFUSION = ("FLUX", "SD")
API = ("GEMINI", "OPENAI")


def addon_prefs(context):
    addon = context.preferences.addons.get(__package__)
    return addon.preferences if addon is not None else None


def diffusion_ready(prefs) -> bool:
    """True when the configured site-packages holds torch and diffusers."""
    path = getattr(prefs, "site_packages", "") if prefs is not None else ""
    path = bpy.path.abspath(path) if path else ""
    return bool(path) and all(os.path.isdir(os.path.join(path, m)) for m in ("torch", "diffusers"))


def one_line(text: str) -> str:
    lines = [ln.strip() for ln in str(text).splitlines() if ln.strip()]
    return lines[0] if lines else "unknown error"


class OBJECT_OT_crosslift_remesh(bpy.types.Operator):
    """Remesh the active mesh into quads that follow a cross field (curvature, texture, images or
    an image model) and the strokes drawn over it"""

    bl_idname = "object.crosslift_remesh"
    bl_label = "CrossLift Remesh"
    bl_options = {"REGISTER", "UNDO"}

    prior: EnumProperty(name="Prior", items=PRIORS, default="GEOMETRY",
                        description="What the cross field follows")
    quads: IntProperty(name="Quads", default=5000, min=10, max=2_000_000, description="Target number of quads")
    sharp_mode: EnumProperty(name="Sharp Features", items=SHARP_MODES, default="AUTO",
                             description="Which sharp edges become feature lines")
    sharp_angle: FloatProperty(name="Sharp Angle", default=35.0, min=0.0, max=180.0,
                               description="With Sharp Features 'Angle': edges with a dihedral angle above this "
                                           "(degrees) become feature lines")
    use_marked_edges: BoolProperty(name="Marked Edges", default=True,
                                   description="Edges marked sharp or as seams become feature lines")
    use_strokes: BoolProperty(name="Strokes", default=True,
                              description="Annotation and Grease Pencil strokes on the object guide the quads")
    images_dir: StringProperty(name="Images Folder", subtype="DIR_PATH", default="",
                               description="Folder of VIEW_guidance.png images (IMAGES prior)")
    resolution: IntProperty(name="Resolution", default=512, min=64, max=4096,
                            description="Pixels of each rendered view (image priors and strokes)")
    time_limit: FloatProperty(name="Time Limit", default=600.0, min=1.0, max=86400.0, subtype="TIME_ABSOLUTE",
                              description="Seconds for the quad stage before it gives up")
    symmetry: EnumProperty(name="Symmetry", items=SYMMETRY, default="NONE",
                           description="Mirror symmetric quads, with quad edges on the mirror plane")
    adaptive: FloatProperty(name="Adaptive Size", default=0.0, min=0.0, max=1.0, subtype="FACTOR",
                            description="Smaller quads where the curvature is high (0: uniform); the count "
                                        "still follows Quads")
    density_attribute: StringProperty(name="Density", default="",
                                      description="Colour attribute painting the quad density: red 4x the quads "
                                                  "per area, blue a quarter, white, grey and black as they are")
    replace_mesh: BoolProperty(name="Replace Mesh", default=False,
                               description="Put the quads into the object itself (its modifiers applied), as "
                                           "QuadriFlow does, instead of a new object <name>_quads; Undo "
                                           "brings the mesh back")
    stroke_distance: FloatProperty(name="Stroke Distance", default=0.05, min=0.0, max=1.0,
                                   description="Stroke points farther from the surface than this share of the "
                                               "object's size are ignored")

    _job = None
    _timer = None
    _source = None
    _placement = None

    @classmethod
    def poll(cls, context):
        # errors (no mesh, no faces) are reported by execute, in words, rather than a greyed button
        return context.scene is not None

    # ----------------------------------------------------------------- start

    def _start(self, context):
        """Gather the inputs and start the background job; returns an error line or None."""
        obj = context.active_object
        if obj is None or obj.type != "MESH":
            what = "nothing is active" if obj is None else f"'{obj.name}' is a {obj.type.lower()}"
            return f"select a mesh object first ({what})"
        prefs = addon_prefs(context)
        prior = self.prior
        if prior in DIFFUSION and not diffusion_ready(prefs):
            return (f"{prior} needs torch and diffusers: set Preferences > Add-ons > CrossLift > Python "
                    "site-packages to an environment with pip install 'crosslift[diffusion]' (Python 3.11)")
        keys = {}
        if prior in API:
            name = prior.lower()
            keys[name] = getattr(prefs, f"{name}_api_key", "") if prefs else ""
            env = "GEMINI_API_KEY" if name == "gemini" else "OPENAI_API_KEY"
            if not keys[name] and not os.environ.get(env):
                return f"{prior} needs an API key: enter it in Preferences > Add-ons > CrossLift"
            if not bpy.app.online_access:
                return f"{prior} calls a web API: allow online access in Preferences > System > Network"
        if prior == "IMAGES" and not (self.images_dir and os.path.isdir(bpy.path.abspath(self.images_dir))):
            return "the IMAGES prior needs a folder of VIEW_guidance.png files; set 'Images Folder'"
        arrays = self._gather(context, obj)
        if isinstance(arrays, str):
            return arrays
        options = {name: getattr(self, name) for name in SETTINGS if name not in ("replace_mesh",)}
        options.update(prior=prior.lower(), stroke_distance=self.stroke_distance,
                       images_dir=bpy.path.abspath(self.images_dir) if self.images_dir else "")
        extra = [bpy.path.abspath(prefs.site_packages)] if prefs is not None and prefs.site_packages else []
        try:
            self._job = RemeshJob(arrays, options, extra_paths=extra, keys=keys)
        except OSError as exc:
            return f"cannot start the background remesher: {exc}"
        self._source = obj.name
        return None

    def _gather(self, context, obj):
        """The job's arrays (the object's mesh, strokes), or an error line. Leaves Edit Mode first:
        its edits are then in the mesh, and the source ends in Object Mode as the result is."""
        if obj.mode == "EDIT":
            bpy.ops.object.mode_set(mode="OBJECT")
        try:
            arrays = gather.mesh_arrays(obj, context.evaluated_depsgraph_get(), self.use_marked_edges,
                                        want_texture=self.prior == "TEXTURE",
                                        density_attribute=self.density_attribute)
        except gather.GatherError as exc:
            return str(exc)
        if self.prior == "TEXTURE" and "texture" not in arrays:
            return (f"the TEXTURE prior needs a UV map and an Image Texture node in '{obj.name}''s material; "
                    "add them or choose another prior")
        self._placement = {k: arrays.pop(k) for k in ("frame", "flipped", "smooth")}
        if self.use_strokes:
            lines = gather.strokes(context)
            if lines:
                frame = self._placement["frame"]
                arrays["stroke_points"] = gather.to_frame(frame, np.concatenate(lines))
                arrays["stroke_sizes"] = np.array([len(p) for p in lines], np.int64)
        return arrays

    # ----------------------------------------------------------------- finish

    def _finish(self, context):
        job, self._job = self._job, None
        try:
            res = job.result()
        except JobError as exc:
            job.cleanup()
            self.report({"ERROR"}, "CrossLift: " + one_line(exc))
            return {"CANCELLED"}
        summary = job.summary or {}
        job.cleanup()
        src = bpy.data.objects.get(self._source)
        if src is None:
            self.report({"ERROR"}, "CrossLift: the object was deleted while it was remeshed")
            return {"CANCELLED"}
        ob = build_object(context, src, res, self._placement, replace=self.replace_mesh)
        self.report({"INFO"}, f"CrossLift: {ob.name} with {len(res['Q'])} quads"
                              + (f", mean scaled Jacobian {summary['sj_mean']:.3f}" if "sj_mean" in summary else ""))
        return {"FINISHED"}

    # ----------------------------------------------------------------- entry points

    def execute(self, context):
        err = self._start(context)
        if err:
            self.report({"ERROR"}, "CrossLift: " + one_line(err))
            return {"CANCELLED"}
        wm = context.window_manager
        wm.progress_begin(0, 100)
        try:
            self._job.wait(callback=lambda j: wm.progress_update(int(j.percent)))
        finally:
            wm.progress_end()
        return self._finish(context)

    def invoke(self, context, event):
        if context.window is None:  # background mode: no event loop to poll from
            return self.execute(context)
        err = self._start(context)
        if err:
            self.report({"ERROR"}, "CrossLift: " + one_line(err))
            return {"CANCELLED"}
        wm = context.window_manager
        self._timer = wm.event_timer_add(0.1, window=context.window)
        wm.modal_handler_add(self)
        wm.progress_begin(0, 100)
        self._status(context, "starting")
        return {"RUNNING_MODAL"}

    def _status(self, context, text):
        ws = getattr(context, "workspace", None)
        if ws is not None:
            ws.status_text_set(f"CrossLift: {text} (Esc cancels)" if text else None)

    def _stop_ui(self, context):
        wm = context.window_manager
        if self._timer is not None:
            wm.event_timer_remove(self._timer)
            self._timer = None
        wm.progress_end()
        self._status(context, None)

    def modal(self, context, event):
        if event.type == "ESC" and event.value == "PRESS":
            return self.cancel_job(context)
        if event.type == "TIMER" and self._job is not None:
            if self._job.poll():
                self._stop_ui(context)
                return self._finish(context)
            context.window_manager.progress_update(int(self._job.percent))
            self._status(context, f"{self._job.stage} {self._job.percent:.0f} %")
        return {"PASS_THROUGH"}

    def cancel_job(self, context):
        """Esc: end the background process, leave the scene as it was."""
        if self._job is not None:
            self._job.cancel()
            self._job = None
        self._stop_ui(context)
        self.report({"WARNING"}, "CrossLift: cancelled")
        return {"CANCELLED"}

    def cancel(self, context):  # Blender calls this when the window closes mid-job
        if self._job is not None:
            self._job.cancel()
            self._job = None


def quad_mesh(name, src, res, placement):
    """A new mesh of the quads in ``src``'s local coordinates, with its materials, UV map, colour
    attribute and shading."""
    frame = np.asarray(placement["frame"], np.float64)
    world = np.asarray(res["Vq"], np.float64) @ frame[:3, :3].T + frame[:3, 3]
    Q = np.asarray(res["Q"], np.int64)
    uv = res.get("corner_uv")
    if placement["flipped"]:  # back to the local winding (see gather.mesh_arrays)
        Q = Q[:, ::-1]
        uv = uv[:, ::-1] if uv is not None else None
    M = np.array(src.matrix_world, dtype=np.float64)
    flat = abs(np.linalg.det(M[:3, :3])) <= 1e-12
    local = world if flat else world @ np.linalg.inv(M)[:3, :3].T + np.linalg.inv(M)[:3, 3]
    me = bpy.data.meshes.new(name)
    me.from_pydata(local.tolist(), [], Q.tolist())
    for mat in src.data.materials:
        me.materials.append(mat)
    if len(src.data.materials):
        mats = np.asarray(res.get("material", np.zeros(len(Q))), np.int64)
        me.polygons.foreach_set("material_index", np.clip(mats, 0, len(src.data.materials) - 1).astype(np.int32))
    if uv is not None:
        active = src.data.uv_layers.active
        layer = me.uv_layers.new(name=active.name if active is not None else "UVMap")
        layer.data.foreach_set("uv", np.asarray(uv, np.float32).ravel())
    if res.get("vertex_colors") is not None:
        write_colors(me, src, np.asarray(res["vertex_colors"], np.float32))
    me.polygons.foreach_set("use_smooth", np.full(len(Q), placement.get("smooth", 0.0) >= 0.5))
    me.update(calc_edges=True)
    return me, flat


def write_colors(me, src, rgb):
    """The quads' colours as a point colour attribute named as the source's active one."""
    colors = src.data.color_attributes
    active = colors.active_color if len(colors) else None
    attr = me.color_attributes.new(active.name if active is not None else "Color", "FLOAT_COLOR", "POINT")
    rgba = np.concatenate([rgb, np.ones((len(rgb), 1), np.float32)], axis=1)
    attr.data.foreach_set("color", rgba.ravel())
    me.color_attributes.active_color = attr


def copy_placement(ob, src):
    """``src``'s parent and transform channels on ``ob`` (not its matrix: a negative scale stays a
    scale, a parent stays the parent)."""
    ob.parent = src.parent
    ob.parent_type = src.parent_type
    ob.parent_bone = src.parent_bone
    ob.matrix_parent_inverse = src.matrix_parent_inverse.copy()
    ob.rotation_mode = src.rotation_mode
    for attr in ("location", "rotation_euler", "rotation_quaternion", "rotation_axis_angle", "scale",
                 "delta_location", "delta_rotation_euler", "delta_rotation_quaternion", "delta_scale"):
        setattr(ob, attr, getattr(src, attr))


def build_object(context, src, res, placement, replace: bool = False):
    """The quads as a new object ``<src>_quads`` in ``src``'s collections, placed and shaded as it
    (``src`` stays selected and active, for the next click), or, with ``replace``, as ``src``'s
    own mesh (its modifiers, already applied into the quads, removed)."""
    name = src.data.name if replace else f"{src.name}_quads"
    me, flat = quad_mesh(name, src, res, placement)
    if replace:
        old = src.data
        src.data = me
        src.modifiers.clear()
        if old.users == 0:
            bpy.data.meshes.remove(old)
        me.name = name
        return src
    ob = bpy.data.objects.new(name, me)
    for coll in src.users_collection or [context.scene.collection]:
        coll.objects.link(ob)
    if flat:  # a flattened object: world coordinates under an identity transform
        import mathutils

        ob.matrix_world = mathutils.Matrix.Identity(4)
    else:
        copy_placement(ob, src)
    ob.select_set(False)
    src.select_set(True)
    context.view_layer.objects.active = src
    return ob
