"""world.median_cut_lights_export: write the light-list JSON of the current constellation."""

import bpy
from bpy.props import StringProperty
from bpy_extras.io_utils import ExportHelper

from ...core.light_list import write_json_atomically
from ..rig import light_list_now


class WORLD_OT_median_cut_lights_export(bpy.types.Operator, ExportHelper):
    """Write the light-list JSON (the product's interchange format) of this scene's Median Cut
    Lights to filepath, atomically: a failed write leaves no file behind"""

    bl_idname = "world.median_cut_lights_export"
    bl_label = "Export Light List"

    filename_ext = ".json"
    filter_glob: StringProperty(default="*.json", options={"HIDDEN"})

    @classmethod
    def poll(cls, context):
        return context.scene is not None

    def execute(self, context):
        document = light_list_now(context.scene, context.evaluated_depsgraph_get())
        if document is None:
            self.report({"ERROR"}, "This scene has no Median Cut Lights to export: create them first")
            return {"CANCELLED"}
        try:
            write_json_atomically(self.filepath, document)
        except OSError as error:
            self.report({"ERROR"}, f"Cannot write {self.filepath}: {error.strerror or error}")
            return {"CANCELLED"}
        self.report({"INFO"}, f"Wrote {document['count']} lights to {self.filepath}")
        return {"FINISHED"}
