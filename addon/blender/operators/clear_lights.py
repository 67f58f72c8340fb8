"""world.median_cut_lights_clear: remove the constellation and give the world its lighting back."""

import bpy

from ..lamps import constellation_world, find_constellation, remove_constellation
from ..render_settings import restore_render_settings
from ..rig import remove_rig, scenes_named
from ..shared_world import release_world


class WORLD_OT_median_cut_lights_clear(bpy.types.Operator):
    """Remove the Median Cut Lights lamps and rig of this scene and restore the world's own lighting
    exactly, as far as no other scene's Median Cut Lights made from the same world rely on it"""

    bl_idname = "world.median_cut_lights_clear"
    bl_label = "Clear Lights"
    bl_options = {"REGISTER", "UNDO"}

    @classmethod
    def poll(cls, context):
        return context.scene is not None

    def execute(self, context):
        scene = context.scene
        worlds = {world for world in (scene.world, constellation_world(scene)) if world is not None}
        released = [(world, *release_world(world, scene)) for world in worlds]  # while the rig can hand on its offset
        collection = find_constellation(scene)
        if collection is not None:
            remove_rig(collection)
        removed = remove_constellation(scene)
        done = ["world lighting restored"] if any(restored for _, restored, _ in released) else []
        done += ["render settings restored"] if restore_render_settings(scene) else []
        done += [f"world '{world.name}' stays hidden for {scenes_named(hiding)}" for world, _, hiding in released
                 if hiding]
        if not removed and not done:
            self.report({"INFO"}, "No Median Cut Lights to clear")
        else:
            self.report({"INFO"}, "; ".join([f"Removed {removed} lights", *done]))
        return {"FINISHED"}
