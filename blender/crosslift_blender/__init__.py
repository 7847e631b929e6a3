"""CrossLift Remesh for Blender (4.2+ extension).

View3D > Sidebar > CrossLift, or ``bpy.ops.object.crosslift_remesh(quads=5000)`` on the active mesh
object: the options and defaults of ``crosslift run`` (the geometry prior, automatic sharp
features, symmetry, adaptive size, a painted density, the time limit), and a new object
``<name>_quads`` with pure quads placed and shaded as the original (parent, transform, UV map,
colours, materials), the original untouched and still selected (or, with Replace Mesh, the
quads put into the object itself). Annotation and Grease Pencil strokes drawn on the object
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
    """The panel's settings (saved with the scene; no keys here), as the operator's properties."""

    prior: EnumProperty(name="Prior", items=PRIORS, default="GEOMETRY")
    quads: IntProperty(name="Quads", default=5000, min=10, max=2_000_000)
    sharp_mode: EnumProperty(name="Sharp Features", items=_operator.SHARP_MODES, default="AUTO")
    sharp_angle: FloatProperty(name="Sharp Angle", default=35.0, min=0.0, max=180.0,
                               description="Dihedral angle (degrees) above which edges are feature lines")
    use_marked_edges: BoolProperty(name="Marked Sharp / Seams", default=True)
    use_strokes: BoolProperty(name="Strokes as Guidance", default=True)
    images_dir: StringProperty(name="Images Folder", subtype="DIR_PATH", default="")
    resolution: IntProperty(name="Resolution", default=512, min=64, max=4096)
    time_limit: FloatProperty(name="Time Limit", default=600.0, min=1.0, max=86400.0, subtype="TIME_ABSOLUTE",
                              description="Seconds for the quad stage before it gives up")
    symmetry: EnumProperty(name="Symmetry", items=_operator.SYMMETRY, default="NONE")
    adaptive: FloatProperty(name="Adaptive Size", default=0.0, min=0.0, max=1.0, subtype="FACTOR",
                            description="Smaller quads where the curvature is high (0: uniform)")
    density_attribute: StringProperty(name="Density", default="",
                                      description="Colour attribute painting the quad density (red: 4x the "
                                                  "quads, blue: a quarter); empty: none")
    replace_mesh: BoolProperty(name="Replace Mesh", default=False,
                               description="Put the quads into the object itself, as QuadriFlow does (Undo "
                                           "brings the mesh back)")


class VIEW3D_PT_crosslift(bpy.types.Panel):
    bl_space_type = "VIEW_3D"
    bl_region_type = "UI"
    bl_category = "CrossLift"
    bl_label = "CrossLift Remesh"

    def draw(self, context):
        s = context.scene.crosslift
        obj = context.active_object
        col = self.layout.column()
        col.prop(s, "prior")
        if s.prior == "IMAGES":
            col.prop(s, "images_dir")
        if s.prior in _operator.DIFFUSION and not _operator.diffusion_ready(_operator.addon_prefs(context)):
            col.label(text="Set a torch environment in the preferences", icon="ERROR")
        col.prop(s, "quads")
        col.prop(s, "sharp_mode")
        if s.sharp_mode == "ANGLE":
            col.prop(s, "sharp_angle")
        col.prop(s, "use_marked_edges")
        col.prop(s, "use_strokes")
        col.prop(s, "symmetry")
        col.prop(s, "adaptive")
        if obj is not None and obj.type == "MESH":
            col.prop_search(s, "density_attribute", obj.data, "color_attributes", text="Density")
        else:
            col.prop(s, "density_attribute")
        col.prop(s, "time_limit")
        col.prop(s, "resolution")
        col.prop(s, "replace_mesh")
        op = col.operator(OBJECT_OT_crosslift_remesh.bl_idname, icon="MOD_REMESH")
        for name in _operator.SETTINGS:
            setattr(op, name, getattr(s, name))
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
