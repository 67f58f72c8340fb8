"""The Blender side of Median Cut Lights: registration of its classes and scene settings."""

import bpy

from . import operators, panels, world_cache
from .properties import MedianCutLightsSettings

CLASSES = (MedianCutLightsSettings, *operators.CLASSES, *panels.CLASSES)


def register():
    for cls in CLASSES:
        bpy.utils.register_class(cls)
    bpy.types.Scene.median_cut_lights = bpy.props.PointerProperty(type=MedianCutLightsSettings)
    bpy.app.handlers.load_post.append(world_cache.release_on_load)


def unregister():
    if world_cache.release_on_load in bpy.app.handlers.load_post:
        bpy.app.handlers.load_post.remove(world_cache.release_on_load)
    world_cache.release_kept_world()
    del bpy.types.Scene.median_cut_lights
    for cls in reversed(CLASSES):
        bpy.utils.unregister_class(cls)
