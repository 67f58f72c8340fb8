"""world.median_cut_lights_clear: remove the constellation and give the world its lighting back."""

import bpy

from ..lamps import constellation_world, find_constellation, remove_constellation
from ..render_settings import restore_render_settings
from ..rig import remove_rig, remove_rotation_offset
from ..world_visibility import restore_world_lighting


class WORLD_OT_median_cut_lights_clear(bpy.types.Operator):
    """Remove the Median Cut Lights lamps and rig of this scene and restore the world's own lighting exactly"""

    bl_idname = "world.median_cut_lights_clear"
    bl_label = "Clear Lights"
    bl_options = {"REGISTER", "UNDO"}

    @classmethod
    def poll(cls, context):
        return context.scene is not None

    def execute(self, context):
        scene = context.scene
        worlds = {world for world in (scene.world, constellation_world(scene)) if world is not None}
        collection = find_constellation(scene)
        if collection is not None:
            remove_rig(collection)
        removed = remove_constellation(scene)
        restored = sum(restore_world_lighting(world) + remove_rotation_offset(world) for world in worlds)
        restored += restore_render_settings(scene)
        if not removed and not restored:
            self.report({"INFO"}, "No Median Cut Lights to clear")
        else:
            self.report({"INFO"}, f"Removed {removed} lights" + ("; world lighting and render settings restored"
                                                                  if restored else ""))
        return {"FINISHED"}
