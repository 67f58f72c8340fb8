"""Run in a fresh Python that never imports the add-on: open a saved file with script
auto-execution off, step through frames and print, as JSON on the last line, what the
rig test checks (each frame's Mapping rotation, Background strength, lamp directions and
energies, found by the lamps' own index marker, and whether every driver is a valid simple
expression).

    python reload_check.py FILE MAPPING_NODE FRAME...
"""

import json
import sys

import bpy
from mathutils import Vector

path, mapping_name, *frames = sys.argv[1:]
bpy.context.preferences.filepaths.use_scripts_auto_execute = False
bpy.ops.wm.open_mainfile(filepath=path, use_scripts=False)
scene = bpy.context.scene
tree = scene.world.node_tree
lamps = sorted((obj for obj in bpy.data.objects if "median_cut_lights_index" in obj),
               key=lambda obj: obj["median_cut_lights_index"])
seen = {}
for frame in map(int, frames):
    scene.frame_set(frame)
    seen[frame] = {
        "rotation": list(tree.nodes[mapping_name].inputs["Rotation"].default_value),
        "strength": tree.nodes["Background"].inputs["Strength"].default_value,
        "directions": [list((lamp.matrix_world.to_3x3() @ Vector((0.0, 0.0, 1.0))).normalized()) for lamp in lamps],
        "energies": [lamp.data.energy for lamp in lamps],
    }
owners = [*bpy.data.objects, *bpy.data.lights, tree]
drivers = [fcurve.driver for owner in owners if owner.animation_data for fcurve in owner.animation_data.drivers]
print(json.dumps({"frames": seen, "drivers": [[driver.is_simple_expression, driver.is_valid] for driver in drivers],
                  "addon_imported": any(name == "addon" or name.startswith("addon.") for name in sys.modules)}))
