"""world.median_cut_lights_bake: turn the rigged constellation into plain lamps."""

import bpy

from ..lamps import find_constellation
from ..rig import bake_rig, find_rig


class WORLD_OT_median_cut_lights_bake(bpy.types.Operator):
    """Turn the Median Cut Lights into plain sun lamps as they are at this frame: no rig and no
    drivers, for exporting to other tools. They no longer follow the world"""

    bl_idname = "world.median_cut_lights_bake"
    bl_label = "Bake Lights"
    bl_options = {"REGISTER", "UNDO"}

    @classmethod
    def poll(cls, context):
        return context.scene is not None and find_rig(find_constellation(context.scene)) is not None

    def execute(self, context):
        baked = bake_rig(context.scene, context.evaluated_depsgraph_get())
        self.report({"INFO"}, f"Baked {baked} lights into plain lamps")
        return {"FINISHED"}
