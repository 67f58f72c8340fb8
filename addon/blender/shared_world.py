"""The world edits a constellation relies on, where the world is not the scene's alone.

Create Lights changes the world itself: the Hide World mix (world_visibility) and the rig's offset
node. A world that several scenes share has one set of these edits, and every scene's
constellation made from it relies on them: they must agree (one way of hiding the world's light;
one Rotation Offset, which the rig shares) and stay until the last of those constellations is
cleared. A world or node group linked from a library, or a library override of one, keeps none of
them when the file is saved (Blender reloads it from the library), so Create Lights refuses it
before changing anything rather than leave edits that are gone after a reopen. Making it local
is the user's call: it cuts the world's link to its library.
"""

import os

import bpy

from ..core.probe import ProbeError
from .lamps import constellation_document, world_constellations
from .rig import release_rotation_offset
from .world_visibility import restore_world_lighting


def check_world_edits(scene, probe, hide, keep_glossy, followed):
    """Raise ProbeError (nothing changed) where Create Lights in ``scene`` with these options would
    edit a world or node group that cannot keep the edits, or hide a world that another scene's
    constellation relies on in another way. ``followed`` is the HDRI a rig will follow, or None."""
    edited = [probe.world] if hide else []
    if followed is not None:  # the offset node goes where the world direction enters the lookup
        tree = followed.direction_input.id_data
        edited.append(probe.world if tree.is_embedded_data else tree)
    for data in edited:
        where = _library_of(data)
        if where:
            raise ProbeError(f"{where}, which keeps none of the nodes Create Lights adds when the file is saved: "
                             "make it local (Outliner: right-click it > Make Local) or create the lights in the "
                             "library's own file")
    wanted = _visibility(hide, keep_glossy)
    for other, _ in world_constellations(probe.world):
        options = _made_with(other)
        theirs = _visibility(options.get("hide_world_lighting", True), options.get("keep_glossy", False))
        if other != scene and theirs != wanted:
            raise ProbeError(f"World '{probe.world.name}' also lights scene '{other.name}', whose Median Cut Lights "
                             f"were made with {theirs}: make these with the same settings, or give this scene a "
                             "world of its own")


def release_world(world, scene):
    """Undo ``scene``'s edits of ``world`` (before its rig goes) as far as no other scene's
    constellation still relies on them. Returns (whether anything was restored, the names of the
    scenes whose lights keep the world's light hidden)."""
    if world is None:
        return False, []
    removed = release_rotation_offset(world, scene)
    hiding = [other.name for other, _ in world_constellations(world)
              if other != scene and _made_with(other).get("hide_world_lighting", True)]
    restored = restore_world_lighting(world) if not hiding else False
    return removed or restored, hiding


def _visibility(hide, keep_glossy):
    """How a world is hidden, in the panel's words."""
    if not hide:
        return "Hide World Lighting off"
    return f"Hide World Lighting on, World in Reflections {'on' if keep_glossy else 'off'}"


def _made_with(scene):
    """The Create Lights options ``scene``'s constellation was made with ({} where unknown)."""
    return (constellation_document(scene) or {}).get("blender", {}).get("options", {})


def _library_of(data):
    """"World 'Sky' is linked from library 'PATH'" (or a library override of one), or "" for local data."""
    kind = "World" if isinstance(data, bpy.types.World) else "Node group"
    if data.library is not None:
        return f"{kind} '{data.name}' is linked from library '{_path(data.library)}'"
    override = data.override_library
    if override is not None and override.reference is not None and override.reference.library is not None:
        return f"{kind} '{data.name}' is a library override of '{_path(override.reference.library)}'"
    return ""


def _path(library):
    return os.path.normpath(bpy.path.abspath(library.filepath))
