"""A tiny diffuse test scene and a Cycles CPU or EEVEE render of it, read back as linear pixels."""

import os

import bpy
import numpy as np
import OpenEXR
from bpy_extras.object_utils import world_to_camera_view
from mathutils import Vector

RESOLUTION = 48


def build_diffuse_scene(scene):
    """A grey sphere on a large grey ground, seen from above by a camera that sees no sky."""
    bpy.ops.mesh.primitive_plane_add(size=60.0, location=(0.0, 0.0, 0.0))
    bpy.ops.mesh.primitive_uv_sphere_add(radius=1.0, location=(0.0, 0.0, 1.0), segments=32, ring_count=16)
    bpy.ops.object.shade_smooth()
    camera_data = bpy.data.cameras.new("Camera")
    camera = bpy.data.objects.new("Camera", camera_data)
    scene.collection.objects.link(camera)
    camera.location = (0.0, -6.0, 6.0)
    camera.rotation_euler = (Vector((0.0, 0.0, 0.5)) - camera.location).to_track_quat("-Z", "Y").to_euler()
    scene.camera = camera
    bpy.context.view_layer.update()  # matrix_world of the new camera


def configure_eevee(scene, samples):
    """EEVEE (its engine id in this Blender) at ``samples`` render samples, 48 x 48, float EXR output."""
    from addon.blender.scene_render import eevee_engine_id

    scene.render.engine = eevee_engine_id()
    scene.eevee.taa_render_samples = samples
    scene.render.resolution_x = scene.render.resolution_y = RESOLUTION
    scene.render.resolution_percentage = 100
    settings = scene.render.image_settings
    settings.file_format = "OPEN_EXR"
    settings.color_depth = "32"


def configure_cycles(scene, samples):
    scene.render.engine = "CYCLES"
    cycles = scene.cycles
    cycles.device = "CPU"
    cycles.samples = samples
    cycles.use_adaptive_sampling = False
    cycles.use_denoising = False
    cycles.seed = 0
    cycles.max_bounces = 2
    scene.render.resolution_x = scene.render.resolution_y = RESOLUTION
    scene.render.resolution_percentage = 100
    scene.render.threads_mode = "FIXED"
    scene.render.threads = 2
    settings = scene.render.image_settings
    settings.file_format = "OPEN_EXR"
    settings.color_depth = "32"


def render_pixels(scene, folder, name):
    """Render the scene to ``folder/name.exr`` and return its H x W x 3 linear pixels."""
    scene.render.filepath = os.path.join(folder, name + ".exr")
    bpy.ops.render.render(write_still=True)
    return read_pixels(scene.render.filepath)


def render_animation_pixels(scene, folder, name):
    """Render the scene's frame range as an animation to ``folder/name_####.exr``; the pixels of each frame."""
    scene.render.filepath = os.path.join(folder, name + "_####")
    bpy.ops.render.render(animation=True)
    return [read_pixels(os.path.join(folder, f"{name}_{frame:04d}.exr"))
            for frame in range(scene.frame_start, scene.frame_end + 1)]


def read_pixels(path):
    with OpenEXR.File(path) as exr:
        channels = exr.channels()
        return np.asarray(channels["RGBA"].pixels if "RGBA" in channels else channels["RGB"].pixels)[:, :, :3]


def ground_pixel(scene, x):
    """(row from the top, column) of the ground point (x, 0, 0) in the render."""
    u, v, _ = world_to_camera_view(scene, scene.camera, Vector((x, 0.0, 0.0)))
    return int(RESOLUTION * (1.0 - v)), int(RESOLUTION * u)
