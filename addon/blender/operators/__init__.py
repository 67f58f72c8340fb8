"""One operator per file; this module only lists them for registration."""

from .bake_rig import WORLD_OT_median_cut_lights_bake
from .clear_lights import WORLD_OT_median_cut_lights_clear
from .create_lights import WORLD_OT_median_cut_lights
from .export_lights import WORLD_OT_median_cut_lights_export
from .update_lights import WORLD_OT_median_cut_lights_update

__all__ = ("WORLD_OT_median_cut_lights", "WORLD_OT_median_cut_lights_clear", "WORLD_OT_median_cut_lights_export",
           "WORLD_OT_median_cut_lights_update", "WORLD_OT_median_cut_lights_bake")

CLASSES = (WORLD_OT_median_cut_lights, WORLD_OT_median_cut_lights_clear, WORLD_OT_median_cut_lights_export,
           WORLD_OT_median_cut_lights_update, WORLD_OT_median_cut_lights_bake)
