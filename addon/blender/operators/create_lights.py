"""world.median_cut_lights: turn the world's HDRI into a constellation of sun lamps."""

import time

import bpy

from ...core.color import luminance
from ...core.extract import extract_lights
from ...core.irradiance import CoarseCells, cached_probe_irradiance, irradiance_error
from ...core.light_list import light_list_document
from ...core.mapping import rotation_euler_degrees, world_radiance
from ...core.probe import ProbeError
from ..lamps import constellation_world, create_constellation
from ..preview import show_region_preview
from ..properties import CORE_METHODS, light_options
from ..world_probe import find_world_probe, read_probe_pixels
from ..world_visibility import hide_world_lighting, restore_world_lighting


class WORLD_OT_median_cut_lights(bpy.types.Operator):
    """Replace the world's lighting by sun lamps placed with Debevec's median cut of its HDRI.

    Properties: count (number of lamps, 1 to the image's pixel count), method ('MEDIAN_CUT'
    or 'VARIANCE', the region split), shadow_softness
    ('HARD': angle 0; 'REGION': each region's angular diameter times angle_scale),
    hide_world_lighting (world stays visible to the camera only), keep_glossy (the world also
    lights glossy reflections and the lamps then light diffuse only), preview (make the 'Median Cut Regions' image). Re-running replaces the
    previous lamps; on any error the scene is left as it was
    """

    bl_idname = "world.median_cut_lights"
    bl_label = "Create Lights"
    bl_description = "Replace the world's lighting by sun lamps placed with Debevec's median cut of its HDRI"
    bl_options = {"REGISTER", "UNDO"}

    __annotations__ = light_options()

    @classmethod
    def poll(cls, context):
        return context.scene is not None

    def execute(self, context):
        started = time.perf_counter()
        scene = context.scene
        progress = _Progress(context)
        try:
            probe = find_world_probe(scene.world)
            progress.update(0.05)
            pixels = read_probe_pixels(probe.image)
            progress.update(0.5)
            radiance = world_radiance(pixels.radiance, probe.lookup_matrix)
            cells = CoarseCells(*radiance.shape[:2])  # filled while the lights are summed
            light_set = _extract(probe, radiance, self.count, CORE_METHODS[self.method], cells)
            progress.update(0.9)
            probe_irradiance = cached_probe_irradiance(radiance, key=f"{pixels.sha256}:{radiance.shape}:"
                                                                      f"{probe.lookup_matrix.tobytes().hex()}",
                                                       cells=cells)
            quality = irradiance_error(probe_irradiance, light_set, lookup_matrix=probe.lookup_matrix)
        except ProbeError as error:
            self.report({"ERROR"}, str(error))
            return {"CANCELLED"}
        except MemoryError as error:  # NumPy's message says how much it needed
            self.report({"ERROR"}, f"Out of memory: {error or 'the world image needs more memory than is free'}")
            return {"CANCELLED"}
        finally:
            progress.end()
        document = light_list_document(light_set, pixels.source_path, pixels.sha256, extra={
            "irradiance_error": quality,
            "blender": {"world": probe.world.name, "image": probe.image.name, "reader": pixels.reader,
                        "lookup_matrix": probe.lookup_matrix.tolist(), "shadow_softness": self.shadow_softness,
                        "angle_scale": self.angle_scale}})
        previous_world = constellation_world(scene)
        if previous_world is not None and previous_world != probe.world:
            restore_world_lighting(previous_world)  # the scene's world was swapped since the last run
        world_in_reflections = self.hide_world_lighting and self.keep_glossy
        create_constellation(scene, light_set, self.shadow_softness, self.angle_scale, document,
                             in_reflections=not world_in_reflections)
        if self.hide_world_lighting:
            hide_world_lighting(probe.world, keep_glossy=self.keep_glossy)
        else:
            restore_world_lighting(probe.world)
        if self.preview:
            show_region_preview(pixels.radiance, light_set)
        irradiance = float(luminance(light_set.total_rgb))
        self.report({"INFO"}, f"Created {len(light_set.lights)} lights from '{probe.image.name}' in "
                              f"{time.perf_counter() - started:.2f} s; total irradiance {irradiance:.4g} W/m²; "
                              f"irradiance error rms {quality['rms']:.2%}, max {quality['max']:.2%}")
        return {"FINISHED"}


def _extract(probe, radiance, count, method, irradiance_cells):
    """The LightSet of a world probe (``radiance``: its pixels as the world sees them),
    refusing a world that gives no light."""
    if probe.strength <= 0.0:
        raise ProbeError(f"Background '{probe.background.name}' has Strength {probe.strength:g}: "
                         "the world gives no light to turn into lamps")
    return extract_lights(radiance, count, method=method,
                          rotation_euler_deg=rotation_euler_degrees(probe.lookup_matrix),
                          lookup_matrix=probe.lookup_matrix, strength_scale=probe.strength,
                          irradiance_cells=irradiance_cells)


class _Progress:
    """The window manager's progress indicator, where there is a window to show it in."""

    def __init__(self, context):
        self.window_manager = context.window_manager if context.window is not None else None
        if self.window_manager is not None:
            self.window_manager.progress_begin(0.0, 1.0)

    def update(self, fraction):
        if self.window_manager is not None:
            self.window_manager.progress_update(fraction)

    def end(self):
        if self.window_manager is not None:
            self.window_manager.progress_end()
            self.window_manager = None
