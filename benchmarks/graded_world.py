"""An HDRI through a Hue/Saturation/Value node (issue #22), by measurement, in two parts.

1. Choose: the node evaluated on the image's pixels (core/color_nodes.py, what Create Lights does)
   against the world baked through a Cycles panoramic equirectangular camera (1024 x 512, 16 samples,
   film filter 0.01 px, image centre at +X): how far apart they are, and how long each takes.
2. Measure: Cycles renders of a diffuse scene (a grey Lambertian plane, spheres and cubes) lit by the
   world itself and by 64 lamps from Create Lights: the mean over the surfaces and the per-pixel L1
   of the luminance relative to the world render's mean, for the graded HDRI and for the same HDRI
   ungraded (the issue asks the graded L1 to stay within 1.5x of the ungraded one's). Beside them, the
   L1 between two world renders of different seeds: the render noise in those figures.

    .venv/bin/python benchmarks/graded_world.py
    .venv/bin/python benchmarks/graded_world.py --probe ../shared/hdri/polyhaven_1k/kloppenheim_05_1k.hdr --samples 256

Prints a Markdown report with the machine and its load (benchmarks/machine.py).
"""

import argparse
import math
import os
import sys
import tempfile
import time

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, REPO)
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

import bpy  # noqa: E402
import numpy as np  # noqa: E402
from machine import load_average, machine_report  # noqa: E402

import addon  # noqa: E402
from addon.blender.scene_render import configure_render, make_materials_diffuse, read_image_file  # noqa: E402
from addon.blender.world_probe import find_world_probe, read_world_image  # noqa: E402
from addon.core.color import luminance  # noqa: E402
from addon.core.color_nodes import graded_radiance  # noqa: E402
from addon.core.sphere import row_solid_angles  # noqa: E402

DEFAULT_PROBE = os.path.join(os.path.dirname(REPO), "shared", "hdri", "polyhaven_1k", "noon_grass_1k.hdr")
GRADE = {"Hue": 0.55, "Saturation": 1.4, "Value": 1.3, "Fac": 1.0}  # warmer, more saturated, brighter
BAKE_SIZE, BAKE_SAMPLES = (1024, 512), 16
PANORAMA_ROTATION = (math.pi / 2, 0.0, -math.pi / 2)  # the camera looks along +X, +Z up
LAMPS = 64


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--probe", default=DEFAULT_PROBE, help="an equirectangular HDRI (default: noon_grass 1k)")
    parser.add_argument("--samples", type=int, default=256, help="Cycles samples of the world-lit renders")
    parser.add_argument("--lamp-samples", type=int, default=128, help="Cycles samples of the lamp-lit renders")
    parser.add_argument("--resolution", type=int, nargs=2, default=[160, 120], metavar=("W", "H"))
    arguments = parser.parse_args()
    addon.register()
    loads = [load_average()]
    folder = tempfile.mkdtemp(prefix="graded-world-")
    print(f"# An HDRI through Hue/Saturation/Value {GRADE}\n\n"
          f"Probe: {arguments.probe}; Blender {bpy.app.version_string}\n")
    print(choose(arguments.probe, folder))
    loads.append(load_average())
    print(measure(arguments, folder))
    loads.append(load_average())
    print(machine_report(loads))


def new_scene():
    bpy.ops.wm.read_homefile(use_empty=True, use_factory_startup=True)
    return bpy.context.scene


def set_world(scene, probe, graded):
    """Environment Texture (-> Hue/Saturation/Value) -> Background."""
    world = bpy.data.worlds.new("Graded" if graded else "Plain")
    if world.node_tree is None:
        world.use_nodes = True
    scene.world = world
    tree = world.node_tree
    texture = tree.nodes.new("ShaderNodeTexEnvironment")
    texture.image = bpy.data.images.load(probe)
    colour = texture.outputs["Color"]
    if graded:
        hsv = tree.nodes.new("ShaderNodeHueSaturation")
        for name, value in GRADE.items():
            hsv.inputs[name].default_value = value
        tree.links.new(colour, hsv.inputs["Color"])
        colour = hsv.outputs["Color"]
    tree.links.new(colour, tree.nodes["Background"].inputs["Color"])
    return world


def bake(scene, path):
    """The world as camera rays see it, through a panoramic equirectangular camera; (pixels, seconds)."""
    configure_render(scene, "CYCLES", BAKE_SAMPLES, 100)
    scene.render.resolution_x, scene.render.resolution_y = BAKE_SIZE
    scene.cycles.filter_width = 0.01
    scene.view_settings.view_transform = "Standard"
    scene.world.cycles.sampling_method = "NONE"  # camera rays only: no light map to build
    camera = bpy.data.objects.new("Bake", bpy.data.cameras.new("Bake"))
    camera.data.type = "PANO"
    camera.data.panorama_type = "EQUIRECTANGULAR"
    camera.rotation_euler = PANORAMA_ROTATION
    scene.collection.objects.link(camera)
    scene.camera = camera
    scene.render.filepath = path
    started = time.perf_counter()
    bpy.ops.render.render(write_still=True)
    seconds = time.perf_counter() - started
    return read_image_file(path)[:, :, :3], seconds


def energy(radiance):
    """sum of L dw per channel."""
    return (radiance * row_solid_angles(*radiance.shape[:2])[:, None, None]).sum(axis=(0, 1))


def choose(probe, folder):
    scene = new_scene()
    world = set_world(scene, probe, graded=True)
    times = []
    for _ in range(3):
        started = time.perf_counter()
        hdri, = find_world_probe(world).hdris
        pixels = read_world_image(hdri.image)
        graded = graded_radiance(pixels.radiance, hdri.grading, "probe")
        times.append(time.perf_counter() - started)
    grading_only = min(_timed(lambda: graded_radiance(pixels.radiance, hdri.grading, "probe")) for _ in range(3))
    large = np.repeat(np.repeat(pixels.radiance, 4, axis=0), 4, axis=1)  # the same light on a 4096 x 2048 grid
    grading_large = min(_timed(lambda: graded_radiance(large, hdri.grading, "probe")) for _ in range(2))
    baked, bake_seconds = bake(scene, os.path.join(folder, "bake.exr"))
    if baked.shape != graded.shape:
        raise SystemExit(f"the bake is {baked.shape}, the image {graded.shape}: "
                         f"use a {BAKE_SIZE[0]}x{BAKE_SIZE[1]} probe")
    relative = np.abs(baked - graded).max(axis=2) / np.maximum(graded.max(axis=2), 1e-30)  # of the brightest channel
    ratio = energy(baked) / energy(graded)
    return ("## 1. Nodes on the pixels or a world bake\n\n"
            "| | time | against the other |\n|---|---|---|\n"
            f"| nodes on the pixels (find the world, read the image, grade) | {min(times) * 1e3:.0f} ms "
            f"(the grading alone {grading_only * 1e3:.0f} ms; on the image repeated to 4096x2048 "
            f"{grading_large:.2f} s) | |\n"
            f"| Cycles bake {BAKE_SIZE[0]}x{BAKE_SIZE[1]}, {BAKE_SAMPLES} samples | {bake_seconds:.2f} s | "
            f"per pixel: median {np.median(relative):.2e}, 99th percentile {np.percentile(relative, 99):.2e}, "
            f"max {relative.max():.2e} of its brightest channel; "
            f"energy x {', '.join(f'{r:.6f}' for r in ratio)} (R, G, B) |\n")


def _timed(function):
    started = time.perf_counter()
    function()
    return time.perf_counter() - started


def diffuse_scene(scene, resolution):
    """A grey Lambertian plane with spheres and cubes, seen from 40 degrees above the horizon: the
    plane fills the frame (its far edge is 19 m beyond the top of the picture), so every pixel is a surface."""
    bpy.ops.mesh.primitive_plane_add(size=80.0)
    for x, y, radius in ((0.0, 0.0, 1.0), (2.6, 1.2, 0.6), (-2.4, 1.6, 0.8)):
        bpy.ops.mesh.primitive_uv_sphere_add(radius=radius, location=(x, y, radius), segments=48, ring_count=24)
        bpy.ops.object.shade_smooth()
    for x, y, size, turn in ((1.8, -1.8, 1.2, 0.4), (-2.0, -1.5, 0.9, 1.1)):
        bpy.ops.mesh.primitive_cube_add(size=size, location=(x, y, size / 2), rotation=(0.0, 0.0, turn))
    make_materials_diffuse(scene, 0.8)
    camera = bpy.data.objects.new("Camera", bpy.data.cameras.new("Camera"))
    scene.collection.objects.link(camera)
    camera.location = (0.0, -8.0, 7.0)
    camera.rotation_euler = (math.radians(50.0), 0.0, 0.0)
    scene.camera = camera
    scene.render.resolution_x, scene.render.resolution_y = resolution


def render(scene, samples, seed, path):
    configure_render(scene, "CYCLES", samples, 100, seed=seed)
    scene.cycles.max_bounces = scene.cycles.diffuse_bounces = 4
    scene.view_settings.view_transform = "Standard"
    scene.render.filepath = path
    started = time.perf_counter()
    bpy.ops.render.render(write_still=True)
    return read_image_file(path), time.perf_counter() - started


def measure(arguments, folder):
    rows = []
    for graded in (True, False):
        scene = new_scene()
        set_world(scene, arguments.probe, graded)
        diffuse_scene(scene, arguments.resolution)
        name = "graded" if graded else "plain"
        world, world_seconds = render(scene, arguments.samples, 0, os.path.join(folder, f"{name}-world.exr"))
        again, _ = render(scene, arguments.samples, 1, os.path.join(folder, f"{name}-world-seed1.exr"))
        bpy.ops.world.median_cut_lights(count=LAMPS)
        lamps, lamp_seconds = render(scene, arguments.lamp_samples, 0, os.path.join(folder, f"{name}-lamps.exr"))
        reference, lit, noise = (luminance(np.ascontiguousarray(image[:, :, :3])) for image in (world, lamps, again))
        mean = reference.mean()
        rows.append(f"| {'through Hue/Saturation/Value' if graded else 'ungraded'} | {mean:.4f} | {lit.mean():.4f} | "
                    f"{lit.mean() / mean - 1:+.2%} | {np.abs(lit - reference).mean() / mean:.2%} | "
                    f"{np.abs(noise - reference).mean() / mean:.2%} | {world_seconds:.0f} s, {lamp_seconds:.0f} s |")
    return (f"## 2. Lamps against the world, Cycles, {arguments.resolution[0]}x{arguments.resolution[1]}, world "
            f"{arguments.samples} samples, {LAMPS} lamps (median cut, hard) {arguments.lamp_samples} samples\n\n"
            "| HDRI | world mean | lamps mean | mean error | per-pixel L1 / mean | L1 of two world renders "
            "(noise) | render time world, lamps |\n|---|---|---|---|---|---|---|\n" + "\n".join(rows) + "\n")


if __name__ == "__main__":
    main()
