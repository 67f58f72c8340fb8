"""world.median_cut_lights_export: write the current constellation's light list as JSON, USD or glTF."""

import bpy
from bpy.props import EnumProperty, StringProperty
from bpy_extras.io_utils import ExportHelper

from ...core import light_formats
from ...core.output_file import require_writable
from ...core.probe import ProbeError
from ..rig import light_list_now

# Blender 5 warns about a "//" path in a property not marked as understanding it; 4.2 has no such mark
PATH_OPTIONS = {"PATH_SUPPORTS_BLEND_RELATIVE"} if "is_path_supports_blend_relative" in \
    bpy.types.Property.bl_rna.properties else set()
FORMAT_KEYS = {"JSON": "json", "USD": "usd", "GLTF": "gltf"}  # the format option -> light_formats key
_format_items = []  # Blender needs the dynamic items' strings kept alive


def format_items(_operator, _context):
    """The format choices; a format this Python cannot write says why in its tooltip."""
    _format_items[:] = []
    for number, (identifier, key) in enumerate(FORMAT_KEYS.items()):
        light_format = light_formats.FORMATS[key]
        reason = light_formats.unavailable_reason(key)
        _format_items.append((identifier, light_format.label,
                              f"Unavailable: {reason}" if reason else light_format.description, number))
    return _format_items


def format_glob(identifier):
    return ";".join(f"*{suffix}" for suffix in light_formats.FORMATS[FORMAT_KEYS[identifier]].suffixes)


def _format_changed(operator, context):
    """In the file browser: the file name's suffix and the filter follow the chosen format."""
    operator.filter_glob = format_glob(operator.format)
    browser = context.space_data
    if isinstance(browser, bpy.types.SpaceFileBrowser) and browser.params is not None:
        browser.params.filename = light_formats.with_format_suffix(browser.params.filename,
                                                                   FORMAT_KEYS[operator.format])
        browser.params.filter_glob = operator.filter_glob


class WORLD_OT_median_cut_lights_export(bpy.types.Operator, ExportHelper):
    """Write this scene's Median Cut Lights to filepath as the light-list JSON, USD
    (UsdLuxDistantLight) or glTF 2.0 (KHR_lights_punctual), all or nothing. Without format, the
    file name's suffix picks it (.json, .usda/.usd/.usdc, .gltf/.glb). A path starting with //
    is relative to the saved .blend file"""

    bl_idname = "world.median_cut_lights_export"
    bl_label = "Export Light List"

    filename_ext = ".json"
    filepath: StringProperty(name="File Path", maxlen=1024, subtype="FILE_PATH", options=PATH_OPTIONS,
                             description="File to write; a path starting with // is relative to the .blend file")
    filter_glob: StringProperty(default=format_glob("JSON"), options={"HIDDEN"})
    format: EnumProperty(name="Format", items=format_items, update=_format_changed,
                         description="File format; USD and glTF store the same irradiance in their own units")

    @classmethod
    def poll(cls, context):
        return context.scene is not None

    def draw(self, _context):
        column = self.layout.column(align=True)
        column.label(text="Format")
        for identifier, key in FORMAT_KEYS.items():
            row = column.row()
            row.enabled = light_formats.unavailable_reason(key) is None
            row.prop_enum(self, "format", identifier)

    def check(self, _context):
        """In the file browser the chosen format wins: the name gets one of its suffixes."""
        fixed = light_formats.with_format_suffix(self.filepath, FORMAT_KEYS[self.format])
        changed = fixed != self.filepath
        self.filepath = fixed
        return changed

    def execute(self, context):
        document = light_list_now(context.scene, context.evaluated_depsgraph_get())
        if document is None:
            self.report({"ERROR"}, "This scene has no Median Cut Lights to export: create them first")
            return {"CANCELLED"}
        if not document["lights"]:
            self.report({"ERROR"}, "Every lamp of this scene's Median Cut Lights was deleted, so there is nothing "
                                   "to export: click Update Lights (or Create Lights) to make them again")
            return {"CANCELLED"}
        if self.filepath.startswith("//") and not bpy.data.filepath:
            self.report({"ERROR"}, f"{self.filepath} is relative to the .blend file, which is not saved yet: "
                                   "save it first or give an absolute path")
            return {"CANCELLED"}
        path = bpy.path.abspath(self.filepath)
        key = FORMAT_KEYS[self.format] if self.properties.is_property_set("format") else None
        try:
            require_writable(path, "Export")
            light_formats.write_light_list(path, document, key)
        except ProbeError as error:
            self.report({"ERROR"}, str(error))
            return {"CANCELLED"}
        except OSError as error:
            self.report({"ERROR"}, f"Cannot write {path}: {error.strerror or error}")
            return {"CANCELLED"}
        self.report({"INFO"}, f"Wrote {document['count']} lights to {path}")
        return {"FINISHED"}
