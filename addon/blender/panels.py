"""The Median Cut Lights panel, in World Properties and in the 3D Viewport sidebar ("Lights" tab)."""

import textwrap

import bpy

from ..core.color import luminance
from .lamps import constellation_document, constellation_lamps, find_constellation
from .properties import pass_settings
from .rig import INTENSITY, LAMPS_GONE, ROTATION_OFFSET, SOFTNESS, baked_world_problem, rig_status


def draw_panel(layout, context):
    settings = context.scene.median_cut_lights
    layout.use_property_split = True
    layout.use_property_decorate = False
    column = layout.column()
    column.prop(settings, "count")
    column.prop(settings, "method")
    column.prop(settings, "horizon_split")
    column.prop(settings, "shadow_softness")
    row = column.row()
    row.active = settings.shadow_softness != "hard"
    row.prop(settings, "angle_scale")
    column.prop(settings, "hide_world_lighting")
    row = column.row()
    row.active = settings.hide_world_lighting
    row.prop(settings, "keep_glossy")
    column.prop(settings, "light_sampling")
    column.prop(settings, "preview")
    pass_settings(layout.operator("world.median_cut_lights", icon="LIGHT_SUN"), settings)
    document = constellation_document(context.scene)
    if document is not None:
        layout.label(text=f"{document['count']} lights, {float(luminance(document['total_rgb'])):.4g} W/m²",
                     icon="INFO")
        error = document.get("irradiance_error")
        if error is not None:
            layout.label(text=f"Irradiance error: rms {error['rms']:.1%}, max {error['max']:.1%}",
                         icon="NONE")
        bake = document.get("blender", {}).get("bake")
        if bake is not None:
            layout.label(text=f"World baked ({bake['width']}x{bake['height']}): "
                              + ("reused, unchanged" if bake["cached"] else f"{bake['seconds']:.1f} s"), icon="WORLD")
        draw_rig(layout, context.scene, baked=bake is not None)
        row = layout.row(align=True)
        row.operator("world.median_cut_lights_clear", icon="X")
        row.operator("world.median_cut_lights_export", icon="EXPORT")


def draw_rig(layout, scene, baked=False):
    """Whether the lamps follow the world (or Update when they cannot), and the rig's controls; for lamps
    made from a bake of the world, whether it has changed since."""
    status = rig_status(scene)
    box = layout.box()
    problem = baked_world_problem(scene) if baked else ""
    if status is None and baked and constellation_lamps(find_constellation(scene)):
        if problem:
            _draw_problem(box, problem)
        else:
            box.label(text="Made from the world as it is now; Update Lights after changing it", icon="UNLINKED")
        return
    if status is None:
        if constellation_lamps(find_constellation(scene)):
            box.label(text="Plain lamps: they do not follow the world", icon="UNLINKED")
        else:
            _draw_problem(box, LAMPS_GONE)
        return
    if status.problem:
        _draw_problem(box, status.problem)
    else:
        box.label(text="Following the world's rotation and strength", icon="LINKED")
    for note in (status.note, status.sharing):
        if note:
            _wrapped_label(box.column(align=True), note, "INFO")
    column = box.column()
    column.prop(status.rig, f'["{INTENSITY}"]', text=INTENSITY)
    row = column.row()
    row.active = status.soft
    row.prop(status.rig, f'["{SOFTNESS}"]', text=SOFTNESS)
    if status.offset_rig is not None:  # another scene's rig holds it where the world is shared
        column.prop(status.offset_rig, f'["{ROTATION_OFFSET}"]', text=ROTATION_OFFSET)
    box.operator("world.median_cut_lights_bake", icon="OUTLINER_OB_LIGHT")


def _draw_problem(box, problem):
    """The problem in red, and the Update button that fixes it."""
    column = box.column(align=True)
    column.alert = True
    _wrapped_label(column, problem, "ERROR")
    box.operator("world.median_cut_lights_update", icon="FILE_REFRESH")


def _wrapped_label(layout, text, icon):
    for number, line in enumerate(textwrap.wrap(text, 44)):
        layout.label(text=line, icon=icon if number == 0 else "BLANK1")


class _MedianCutLightsPanel:
    """The same panel, drawn wherever a subclass places it."""

    bl_label = "Median Cut Lights"

    def draw(self, context):
        draw_panel(self.layout, context)


class WORLD_PT_median_cut_lights(_MedianCutLightsPanel, bpy.types.Panel):
    bl_space_type = "PROPERTIES"
    bl_region_type = "WINDOW"
    bl_context = "world"


class VIEW3D_PT_median_cut_lights(_MedianCutLightsPanel, bpy.types.Panel):
    bl_space_type = "VIEW_3D"
    bl_region_type = "UI"
    bl_category = "Lights"


CLASSES = (WORLD_PT_median_cut_lights, VIEW3D_PT_median_cut_lights)
