"""The independent oracle for a world's radiance: a world-only Cycles render through a panoramic
equirectangular camera, in the pixel convention of a probe (row 0 at the top, u = 0.5 - atan2(y, x) / 2 pi).

With a film filter far below a pixel every sample of a pixel looks along its centre, so a world of
an image with Closest interpolation at the bake's own size comes back texel for texel, without noise."""

import math
import os

import bpy

from .render_scene import configure_cycles, read_pixels

PANORAMA_ROTATION = (math.pi / 2, 0.0, -math.pi / 2)  # the camera looks along +X with +Z up


def bake_world(scene, folder, width, height, samples=4, name="world_bake"):
    """H x W x 3 radiance of ``scene``'s world as Cycles renders it for camera rays, top row first (the
    world's light map, which camera rays never use, is left off)."""
    configure_cycles(scene, samples)
    scene.world.cycles.sampling_method = "NONE"  # camera rays only: no light map of the world to build
    scene.render.resolution_x, scene.render.resolution_y = width, height
    scene.cycles.filter_width = 0.01
    scene.view_settings.view_transform = "Standard"
    camera_data = bpy.data.cameras.new("World Bake")
    camera_data.type = "PANO"
    camera_data.panorama_type = "EQUIRECTANGULAR"
    camera = bpy.data.objects.new("World Bake", camera_data)
    scene.collection.objects.link(camera)
    camera.rotation_euler = PANORAMA_ROTATION
    scene.camera = camera
    try:
        scene.render.filepath = os.path.join(folder, name + ".exr")
        bpy.ops.render.render(write_still=True)
        return read_pixels(scene.render.filepath)
    finally:
        bpy.data.objects.remove(camera)
        bpy.data.cameras.remove(camera_data)
