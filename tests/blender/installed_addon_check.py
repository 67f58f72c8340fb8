"""Run in a fresh Python whose Blender user folders point into a temporary directory:
install the extension zip, enable it, run the operators from the installed copy and print
what the packaging test checks, as JSON on the last line.

    python installed_addon_check.py EXTENSION_ZIP PROBE
"""

import json
import os
import sys

import bpy

zip_path, probe_path = sys.argv[1:3]
bpy.ops.extensions.package_install_files(filepath=zip_path, repo="user_default", enable_on_install=True)
module_name = "bl_ext.user_default.median_cut_lights"
module = sys.modules.get(module_name)
bpy.ops.wm.read_homefile(use_empty=True, use_factory_startup=True)
scene = bpy.context.scene
world = bpy.data.worlds.new("World")
if world.node_tree is None:
    world.use_nodes = True
scene.world = world
texture = world.node_tree.nodes.new("ShaderNodeTexEnvironment")
texture.image = bpy.data.images.load(probe_path)
world.node_tree.links.new(texture.outputs["Color"], world.node_tree.nodes["Background"].inputs["Color"])
result = bpy.ops.world.median_cut_lights(count=16)
exports = {name: sorted(bpy.ops.world.median_cut_lights_export(filepath=os.path.join(os.path.dirname(zip_path), name)))
           for name in ("lights.gltf", "lights.usda")}
site_packages = [root for root, folders, _ in os.walk(bpy.utils.user_resource("EXTENSIONS"))
                 if "OpenEXR" in folders or any(f.lower().startswith("openexr") for f in folders)]
print(json.dumps({
    "enabled": module_name in bpy.context.preferences.addons,
    "module_file": getattr(module, "__file__", None),
    "operator_module": bpy.types.WORLD_OT_median_cut_lights.__module__,
    "result": sorted(result),
    "lamps": sum(1 for obj in bpy.data.objects if obj.type == "LIGHT"),
    "exports": exports,
    "wheel_folders": site_packages,
}))
