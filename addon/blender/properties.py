"""The constellation options: one definition shared by the Create Lights operator (the
scripting contract) and the scene settings that the panels show and pass to it. The method
and shadow names are the core's own (core.extract.METHODS, core.lights.SUN_ANGLE_RULES)."""

import bpy
from bpy.props import BoolProperty, EnumProperty, FloatProperty, IntProperty

from ..core.extract import METHODS
from ..core.fit_lights import MAX_FIT_LIGHTS
from ..core.lights import SUN_ANGLE_RULES


def _enum_items(table):
    """EnumProperty items of one of the core's tables of names: (name, label, description)."""
    return [(name, entry.label, entry.description) for name, entry in table.items()]


def light_options():
    """Fresh property definitions of every option, keyed by name."""
    return {
        "count": IntProperty(
            name="Lights", default=64, soft_min=1, soft_max=1024,
            description="Number of sun lamps, from 1 to the world image's pixel count "
                        f"(any integer; powers of two split the image most evenly; Fit: at most {MAX_FIT_LIGHTS})"),
        "method": EnumProperty(
            name="Method", default="median-cut", items=_enum_items(METHODS),
            description="How the HDRI is split into one region per lamp"),
        "horizon_split": BoolProperty(
            name="Split at Horizon", default=False,
            description="Cut the HDRI along the world's horizon first, so that no lamp stands for sky and ground "
                        "at once (a lamp straddling it shines from near or below the ground). Needs a Mapping "
                        "rotation about Z only; otherwise the lamps are made without the split and a warning says so"),
        "shadow_softness": EnumProperty(
            name="Shadows", default="hard", items=_enum_items(SUN_ANGLE_RULES),
            description="How soft the suns' shadows are"),
        "angle_scale": FloatProperty(
            name="Angle Scale", default=1.0, min=0.0, soft_max=2.0,
            description="Multiplies each sun's angle (Region Size and Energy Spread shadows)"),
        "light_sampling": EnumProperty(
            name="Cycles Light Sampling", default="AUTOMATIC",
            items=[("AUTOMATIC", "Automatic",
                    "Light Tree while the world still lights reflections or most of the light comes from below "
                    "the horizon, otherwise Uniform: what measured best for each (docs/comparisons.md)"),
                   ("LIGHT_TREE", "Light Tree",
                    "Cycles' light tree on (Blender's default): it weighs every sun and the world by power and "
                    "orientation, so a world that lights reflections gets its share of the light samples"),
                   ("UNIFORM", "Uniform",
                    "Cycles' light tree off: every light is picked as often, which suits suns of equal energy "
                    "and skips the tree's scan of all suns (measured 2 to 27 times less time per sample for "
                    "16 to 256 suns)")],
            description="How Cycles picks among the lights for each light sample (restored by Clear)"),
        "hide_world_lighting": BoolProperty(
            name="Hide World Lighting", default=True,
            description="Keep the world visible to the camera but stop it lighting the scene, so that the "
                        "lamps replace it instead of doubling it (undone by Clear)"),
        "keep_glossy": BoolProperty(
            name="World in Reflections", default=False,
            description="Glossy reflections keep seeing the world HDRI and the lamps light diffuse surfaces "
                        "only, so mirrors and clear coats are not black (Cycles, and EEVEE from Blender 5). "
                        "EEVEE in Blender 4.2 lights diffuse and glossy surfaces from one capture of the "
                        "world, so there this also brings back the world's diffuse light"),
        "preview": BoolProperty(
            name="Region Preview", default=False,
            description="Also make the image 'Median Cut Regions' (the probe with every region and light "
                        "centroid drawn on it) to look at in the Image Editor"),
    }


LIGHT_OPTION_NAMES = tuple(light_options())


class MedianCutLightsSettings(bpy.types.PropertyGroup):
    """The options the panels show, stored per scene."""

    __annotations__ = light_options()


def pass_settings(operator_properties, settings):
    """Copy the scene settings onto a panel button's operator properties."""
    for name in LIGHT_OPTION_NAMES:
        setattr(operator_properties, name, getattr(settings, name))
