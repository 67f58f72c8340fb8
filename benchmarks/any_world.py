"""How close the lamps of a baked world come to the world itself, in Cycles, on a diffuse scene.

    .venv/bin/python benchmarks/any_world.py                       # sky (sun at 20 degrees), gradient, graded
    .venv/bin/python benchmarks/any_world.py --samples 512 --size 240 180 --count 64
    .venv/bin/python benchmarks/any_world.py --engine EEVEE --samples 64

For each world, Cycles (or EEVEE) renders a diffuse scene built here (a ground plane, a cube, a sphere and a
thin pole for long shadows; albedo 0.8, direct and indirect light) lit by the world itself and by
Create Lights' lamps (Hide World Lighting on). Against the world's render it prints, over the pixels
that see a surface: the lamp render's mean relative to the world's, and the per-pixel L1 relative to
the world's mean (what shows a misplaced sun's shadows). The worlds: a Sky Texture, a gradient, and
forest.exr through a Hue/Saturation/Value node (which Create Lights grades on the image's pixels).
Each world's bake (the map with its sun added) is then put into an Environment Texture as a plain
HDRI of the same content and measured the same way, and so is a second render of the world with
another seed: the noise floor of the L1.
"""

import argparse
import math
import os
import sys
import tempfile
import time

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, REPO)

import bpy  # noqa: E402
import numpy as np  # noqa: E402

import addon  # noqa: E402
from addon.blender import world_bake  # noqa: E402
from addon.blender.scene_render import configure_render, make_materials_diffuse  # noqa: E402
from addon.core.color import luminance  # noqa: E402
from addon.core.sun_disc import add_point_light  # noqa: E402


def parse():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--samples", type=int, default=256, help="Cycles samples of every render")
    parser.add_argument("--size", type=int, nargs=2, default=(200, 150), metavar=("WIDTH", "HEIGHT"))
    parser.add_argument("--count", type=int, default=64, help="lamps")
    parser.add_argument("--elevation", type=float, default=20.0, help="the Sky Texture's sun elevation, degrees")
    parser.add_argument("--engine", choices=("CYCLES", "EEVEE"), default="CYCLES")
    return parser.parse_args()


def new_world(name):
    world = bpy.data.worlds.new(name)
    if world.node_tree is None:
        world.use_nodes = True
    return world


def sky_world(elevation):
    world = new_world("Sky")
    tree = world.node_tree
    sky = tree.nodes.new("ShaderNodeTexSky")
    sky.sun_elevation, sky.sun_rotation = math.radians(elevation), math.radians(60.0)
    tree.links.new(sky.outputs["Color"], tree.nodes["Background"].inputs["Color"])
    return world


def gradient_world():
    """A Color Ramp over the view direction's height: a blue zenith, a bright horizon, a dark ground."""
    world = new_world("Gradient")
    tree = world.node_tree
    coordinates, separate = tree.nodes.new("ShaderNodeTexCoord"), tree.nodes.new("ShaderNodeSeparateXYZ")
    ramp = tree.nodes.new("ShaderNodeValToRGB")
    elements = ramp.color_ramp.elements
    elements[0].position, elements[0].color = 0.45, (0.05, 0.04, 0.03, 1.0)
    elements[1].position, elements[1].color = 1.0, (0.2, 0.4, 1.0, 1.0)
    horizon = elements.new(0.52)
    horizon.color = (1.5, 1.3, 1.0, 1.0)
    half = tree.nodes.new("ShaderNodeMath")
    half.operation = "MULTIPLY_ADD"
    half.inputs[1].default_value = half.inputs[2].default_value = 0.5
    tree.links.new(coordinates.outputs["Generated"], separate.inputs[0])
    tree.links.new(separate.outputs["Z"], half.inputs[0])
    tree.links.new(half.outputs[0], ramp.inputs["Fac"])
    tree.links.new(ramp.outputs["Color"], tree.nodes["Background"].inputs["Color"])
    return world


def graded_world():
    """Blender's bundled forest.exr through a Hue/Saturation/Value node (saturation 1.4, value 1.3)."""
    world = new_world("Graded")
    tree = world.node_tree
    texture = tree.nodes.new("ShaderNodeTexEnvironment")
    texture.image = bpy.data.images.load(os.path.join(
        bpy.utils.system_resource("DATAFILES", path="studiolights/world"), "forest.exr"))
    grade = tree.nodes.new("ShaderNodeHueSaturation")
    grade.inputs["Saturation"].default_value, grade.inputs["Value"].default_value = 1.4, 1.3
    tree.links.new(texture.outputs["Color"], grade.inputs["Color"])
    tree.links.new(grade.outputs["Color"], tree.nodes["Background"].inputs["Color"])
    return world


def hdri_world(name, radiance):
    """A plain Environment Texture world of ``radiance`` (H x W x 3, row 0 at the top)."""
    height, width = radiance.shape[:2]
    image = bpy.data.images.new(name, width, height, float_buffer=True, alpha=True)
    pixels = np.ones((height, width, 4), np.float32)
    pixels[:, :, :3] = radiance
    image.pixels.foreach_set(pixels[::-1].ravel())
    world = new_world(name)
    texture = world.node_tree.nodes.new("ShaderNodeTexEnvironment")
    texture.image = image
    world.node_tree.links.new(texture.outputs["Color"], world.node_tree.nodes["Background"].inputs["Color"])
    return world


def build_scene(size, samples, engine):
    bpy.ops.wm.read_homefile(use_empty=True, use_factory_startup=True)
    scene = bpy.context.scene
    bpy.ops.mesh.primitive_plane_add(size=30.0)
    bpy.ops.mesh.primitive_cube_add(size=1.5, location=(0.0, 0.0, 0.75))
    bpy.ops.mesh.primitive_uv_sphere_add(radius=0.7, location=(2.0, 1.2, 0.7))
    bpy.ops.mesh.primitive_cube_add(size=1.0, location=(-1.8, 1.5, 1.5), scale=(0.08, 0.08, 1.5))
    make_materials_diffuse(scene, 0.8)
    camera = bpy.data.objects.new("Camera", bpy.data.cameras.new("Camera"))
    camera.location = (7.0, -7.0, 5.0)
    camera.rotation_euler = (math.radians(62.0), 0.0, math.radians(45.0))
    scene.collection.objects.link(camera)
    scene.camera = camera
    configure_render(scene, engine, samples, 100)
    scene.render.resolution_x, scene.render.resolution_y = size
    scene.render.film_transparent = True  # alpha marks the pixels that see a surface
    scene.render.image_settings.color_mode = "RGBA"
    scene.view_settings.view_transform = "Standard"
    return scene


def render(scene, folder, name, seed=0):
    scene.cycles.seed = seed
    scene.render.filepath = os.path.join(folder, f"{name}.exr")
    started = time.perf_counter()
    bpy.ops.render.render(write_still=True)
    seconds = time.perf_counter() - started
    image = bpy.data.images.load(scene.render.filepath)
    pixels = np.empty(image.size[0] * image.size[1] * 4, np.float32)
    image.pixels.foreach_get(pixels)
    bpy.data.images.remove(image)
    return pixels.reshape(scene.render.resolution_y, scene.render.resolution_x, 4), seconds


def compare(reference, lamps):
    """(mean of the lamp render relative to the reference's, per-pixel L1 relative to the reference's mean),
    in luminance over the pixels that see a surface."""
    mask = reference[:, :, 3] > 0.999
    world, lit = luminance(reference[:, :, :3])[mask], luminance(lamps[:, :, :3])[mask]
    return float(lit.mean() / world.mean() - 1.0), float(np.abs(lit - world).mean() / world.mean())


def measure(scene, world, count, folder, label, tag):
    scene.world = world
    reference, seconds = render(scene, folder, f"{tag}-world")
    again, _ = render(scene, folder, f"{tag}-world-seed1", seed=1)
    started = time.perf_counter()
    assert bpy.ops.world.median_cut_lights(count=count) == {"FINISHED"}
    create = time.perf_counter() - started
    lamps, _ = render(scene, folder, f"{tag}-lamps")
    bpy.ops.world.median_cut_lights_clear()
    mean, l1 = compare(reference, lamps)
    _, noise = compare(reference, again)
    print(f"{label:24s} mean {mean:+.2%}  L1 {l1:.2%}  (noise floor L1 {noise:.2%}; world render {seconds:.0f} s, "
          f"Create Lights {create:.1f} s)", flush=True)


def main():
    options = parse()
    addon.register()
    print(f"Blender {bpy.app.version_string}, {options.engine}, {options.size[0]}x{options.size[1]}, "
          f"{options.samples} samples, {options.count} lamps, load {os.getloadavg()[0]:.1f}", flush=True)
    with tempfile.TemporaryDirectory(prefix="any_world_") as folder:  # the renders, gone afterwards
        worlds = (("sky", f"sky, sun at {options.elevation:g} deg", lambda: sky_world(options.elevation)),
                  ("gradient", "gradient (Color Ramp)", gradient_world),
                  ("graded", "forest.exr through HSV", graded_world))
        for tag, label, make in worlds:
            scene = build_scene(options.size, options.samples, options.engine)
            world = make()
            world_bake.clear_cache()
            started = time.perf_counter()
            baked = world_bake.bake_world(world)
            print(f"{label}: default bake {time.perf_counter() - started:.2f} s", flush=True)
            measure(scene, world, options.count, folder, label, tag)
            radiance = baked.radiance
            for direction, irradiance in baked.point_lights:
                radiance = add_point_light(radiance, direction, irradiance)
            measure(scene, hdri_world(f"{world.name} as HDRI", radiance), options.count, folder,
                    "  the same as a plain HDRI", f"{tag}-hdri")
    print(f"load after {os.getloadavg()[0]:.1f}")


if __name__ == "__main__":
    main()
