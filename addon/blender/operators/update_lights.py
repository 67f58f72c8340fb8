"""world.median_cut_lights_update: make the constellation again, with the settings it was made with."""

import bpy

from ..lamps import constellation_document
from ..properties import LIGHT_OPTION_NAMES


class WORLD_OT_median_cut_lights_update(bpy.types.Operator):
    """Make the Median Cut Lights again from the scene's world with the settings they were made
    with, for when the rig cannot follow a change (a new image, another world, other nodes)"""

    bl_idname = "world.median_cut_lights_update"
    bl_label = "Update Lights"
    bl_options = {"REGISTER", "UNDO"}

    @classmethod
    def poll(cls, context):
        return context.scene is not None and constellation_document(context.scene) is not None

    def execute(self, context):
        made_with = constellation_document(context.scene).get("blender", {}).get("options", {})
        options = {name: value for name, value in made_with.items() if name in LIGHT_OPTION_NAMES}
        try:
            result = bpy.ops.world.median_cut_lights(**options)
        except RuntimeError as error:  # Create Lights reported the error ("Error: ..."); say it here too
            self.report({"ERROR"}, str(error).strip().removeprefix("Error: "))
            return {"CANCELLED"}
        return {"FINISHED"} if "FINISHED" in result else {"CANCELLED"}
