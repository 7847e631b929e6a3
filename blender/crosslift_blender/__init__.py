"""CrossLift Remesh for Blender (4.2+ extension).

View3D > Sidebar > CrossLift, or ``bpy.ops.object.crosslift_remesh(prior='CURVATURE', quads=5000,
sharp_angle=35.0)`` on the active mesh object: a new object ``<name>_quads`` with pure quads at the
same world place, the original untouched. Annotation and Grease Pencil strokes drawn on the object
guide the quads; edges marked sharp or as seams become feature lines. The remeshing runs in a
background process (:mod:`.job`, :mod:`.worker`), so Blender stays responsive and Esc cancels.

API keys live in the add-on preferences (stored with Blender's preferences, never in a .blend)
and reach the background process only through its environment.
"""

import bpy
from bpy.props import BoolProperty, EnumProperty, FloatProperty, IntProperty, PointerProperty, StringProperty

from . import remesh_op as _operator
from .remesh_op import PRIORS, OBJECT_OT_crosslift_remesh


class CrossLiftPreferences(bpy.types.AddonPreferences):
    bl_idname = __package__

    gemini_api_key: StringProperty(name="Gemini API Key", subtype="PASSWORD", default="",
                                   description="Key of the GEMINI prior (kept in the preferences only)")
    openai_api_key: StringProperty(name="OpenAI API Key", subtype="PASSWORD", default="",
                                   description="Key of the OPENAI prior (kept in the preferences only)")
    site_packages: StringProperty(
        name="Python site-packages", subtype="DIR_PATH", default="",
        description="site-packages folder of a Python 3.11 environment with torch and diffusers "
                    "(pip install 'crosslift[diffusion]'), for the FLUX and SD priors")

    def draw(self, context):
        col = self.layout.column()
        col.prop(self, "gemini_api_key")
        col.prop(self, "openai_api_key")
        col.prop(self, "site_packages")
        ok = _operator.diffusion_ready(self)
        col.label(text="FLUX and SD: ready" if ok else "FLUX and SD: need torch and diffusers in that folder",
                  icon="CHECKMARK" if ok else "INFO")


class CrossLiftSettings(bpy.types.PropertyGroup):
    """The panel's settings (saved with the scene; no keys here)."""

    prior: EnumProperty(name="Prior", items=PRIORS, default="CURVATURE")
    quads: IntProperty(name="Quads", default=5000, min=10, max=2_000_000)
    sharp_angle: FloatProperty(name="Sharp Angle", default=35.0, min=0.0, max=180.0,
                               description="Dihedral angle (degrees) above which edges are feature lines; 0: off")
    use_marked_edges: BoolProperty(name="Marked Sharp / Seams", default=True)
    use_strokes: BoolProperty(name="Strokes as Guidance", default=True)
    images_dir: StringProperty(name="Images Folder", subtype="DIR_PATH", default="")
    resolution: IntProperty(name="Resolution", default=512, min=64, max=4096)


class VIEW3D_PT_crosslift(bpy.types.Panel):
    bl_space_type = "VIEW_3D"
    bl_region_type = "UI"
    bl_category = "CrossLift"
    bl_label = "CrossLift Remesh"

    def draw(self, context):
        s = context.scene.crosslift
        col = self.layout.column()
        col.prop(s, "prior")
        if s.prior == "IMAGES":
            col.prop(s, "images_dir")
        if s.prior in _operator.DIFFUSION and not _operator.diffusion_ready(_operator.addon_prefs(context)):
            col.label(text="Set a torch environment in the preferences", icon="ERROR")
        col.prop(s, "quads")
        col.prop(s, "sharp_angle")
        col.prop(s, "use_marked_edges")
        col.prop(s, "use_strokes")
        col.prop(s, "resolution")
        op = col.operator(OBJECT_OT_crosslift_remesh.bl_idname, icon="MOD_REMESH")
        for name in ("prior", "quads", "sharp_angle", "use_marked_edges", "use_strokes", "images_dir",
                     "resolution"):
            setattr(op, name, getattr(s, name))
        obj = context.active_object
        if obj is None or obj.type != "MESH":
            col.label(text="Select a mesh object", icon="INFO")


CLASSES = (CrossLiftPreferences, CrossLiftSettings, OBJECT_OT_crosslift_remesh, VIEW3D_PT_crosslift)


def register():
    for cls in CLASSES:
        bpy.utils.register_class(cls)
    bpy.types.Scene.crosslift = PointerProperty(type=CrossLiftSettings)


def unregister():
    del bpy.types.Scene.crosslift
    for cls in reversed(CLASSES):
        bpy.utils.unregister_class(cls)
