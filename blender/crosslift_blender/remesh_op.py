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
    ("CURVATURE", "Curvature", "Principal curvature directions (no images)"),
    ("SMOOTH", "Smooth", "The smoothest field (no images)"),
    ("TEXTURE", "Texture", "Follow the edges of the object's image texture"),
    ("IMAGES", "Images", "Your own guidance images: a folder of VIEW_guidance.png"),
    ("GEMINI", "Gemini", "Gemini image API (key in the add-on preferences)"),
    ("OPENAI", "OpenAI", "OpenAI image API (key in the add-on preferences)"),
    ("FLUX", "Flux", "Flux with a depth ControlNet (needs a configured torch environment)"),
    ("SD", "Stable Diffusion", "Stable Diffusion with a depth ControlNet (needs a configured torch environment)"),
]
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

    prior: EnumProperty(name="Prior", items=PRIORS, default="CURVATURE",
                        description="What the cross field follows")
    quads: IntProperty(name="Quads", default=5000, min=10, max=2_000_000, description="Target number of quads")
    sharp_angle: FloatProperty(name="Sharp Angle", default=35.0, min=0.0, max=180.0,
                               description="Edges with a dihedral angle above this (degrees) become feature "
                                           "lines; 0 turns it off")
    use_marked_edges: BoolProperty(name="Marked Edges", default=True,
                                   description="Edges marked sharp or as seams become feature lines")
    use_strokes: BoolProperty(name="Strokes", default=True,
                              description="Annotation and Grease Pencil strokes on the object guide the quads")
    images_dir: StringProperty(name="Images Folder", subtype="DIR_PATH", default="",
                               description="Folder of VIEW_guidance.png images (IMAGES prior)")
    resolution: IntProperty(name="Resolution", default=512, min=64, max=4096,
                            description="Pixels of each rendered view")
    time_limit: FloatProperty(name="Time Limit", default=600.0, min=1.0, description="Seconds for the quad stage")
    stroke_distance: FloatProperty(name="Stroke Distance", default=0.05, min=0.0, max=1.0,
                                   description="Stroke points farther from the surface than this share of the "
                                               "object's size are ignored")

    _job = None
    _timer = None
    _source = None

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
        if obj.mode == "EDIT":
            obj.update_from_editmode()
        try:
            arrays = gather.mesh_arrays(obj, context.evaluated_depsgraph_get(), self.use_marked_edges,
                                        want_texture=prior == "TEXTURE")
        except gather.GatherError as exc:
            return str(exc)
        if prior == "TEXTURE" and "texture" not in arrays:
            return (f"the TEXTURE prior needs a UV map and an Image Texture node in '{obj.name}''s material; "
                    "add them or choose another prior")
        if self.use_strokes:
            lines = gather.strokes(context)
            if lines:
                arrays["stroke_points"] = np.concatenate(lines)
                arrays["stroke_sizes"] = np.array([len(p) for p in lines], np.int64)
        options = dict(prior=prior.lower(), quads=self.quads, sharp_angle=self.sharp_angle,
                       resolution=self.resolution, time_limit=self.time_limit,
                       images_dir=bpy.path.abspath(self.images_dir) if self.images_dir else "",
                       stroke_distance=self.stroke_distance)
        extra = [bpy.path.abspath(prefs.site_packages)] if prefs is not None and prefs.site_packages else []
        try:
            self._job = RemeshJob(arrays, options, extra_paths=extra, keys=keys)
        except OSError as exc:
            return f"cannot start the background remesher: {exc}"
        self._source = obj.name
        return None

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
        ob = build_object(context, src, res)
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


def build_object(context, src, res):
    """A new object ``<src>_quads`` in ``src``'s collections, with its transform and materials."""
    Vw = np.asarray(res["Vq"], np.float64)
    Q = np.asarray(res["Q"], np.int64)
    M = np.array(src.matrix_world, dtype=np.float64)
    matrix = src.matrix_world.copy()
    if abs(np.linalg.det(M[:3, :3])) > 1e-12:
        Minv = np.linalg.inv(M)
        local = Vw @ Minv[:3, :3].T + Minv[:3, 3]
    else:  # a flattened object: keep world coordinates under an identity transform
        import mathutils

        local, matrix = Vw, mathutils.Matrix.Identity(4)
    name = f"{src.name}_quads"
    me = bpy.data.meshes.new(name)
    me.from_pydata(local.tolist(), [], Q.tolist())
    for mat in src.data.materials:
        me.materials.append(mat)
    mats = np.asarray(res.get("material", np.zeros(len(Q))), np.int64)
    if len(src.data.materials):
        me.polygons.foreach_set("material_index", np.clip(mats, 0, len(src.data.materials) - 1).astype(np.int32))
    me.update(calc_edges=True)
    ob = bpy.data.objects.new(name, me)
    for coll in src.users_collection or [context.scene.collection]:
        coll.objects.link(ob)
    ob.matrix_world = matrix
    for o in context.selected_objects:
        o.select_set(False)
    ob.select_set(True)
    context.view_layer.objects.active = ob
    return ob
