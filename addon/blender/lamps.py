"""The constellation: one sun lamp per light in a "Median Cut Lights" collection of the scene.

The collection and lamps carry ID properties so that a re-run or Clear removes exactly
what was made here (and their light data, so nothing is left orphaned) and never a user's
own lights. The collection also keeps the light-list document for exporting.
"""

import json

import bpy
from mathutils import Vector

from ..core.light_list import light_list_document
from ..core.lights import sun_angle

COLLECTION_NAME = "Median Cut Lights"
LAMP_NAME = "Median Cut Light"  # followed by the light's index
DOCUMENT_KEY = "median_cut_lights_document"  # on the collection: the light-list JSON it was made from
LAMP_KEY = "median_cut_lights_index"  # on each lamp object: its light's index


def create_constellation(scene, light_set, sun_angle_rule="hard", angle_scale=1.0, document=None,
                         in_reflections=True):
    """Replace the scene's constellation with one sun per light of ``light_set``.

    Each sun's strength is its light's irradiance, its colour the light's colour and its
    -Z axis points along -direction (light travels from the light's direction). Its angle is
    core.lights.sun_angle under ``sun_angle_rule`` ("hard", "region" or "spread") times ``angle_scale``.
    ``document`` is the light-list dict kept for export (built without a source if omitted).
    ``in_reflections`` False makes the suns invisible to glossy rays (Cycles), for when the
    world itself still lights reflections: the light is then not counted twice.
    """
    collection = find_constellation(scene)
    if collection is None:
        collection = bpy.data.collections.new(COLLECTION_NAME)
        scene.collection.children.link(collection)
    else:
        _remove_lamps(collection)
    digits = len(str(max(len(light_set.lights) - 1, 0)))
    for index, light in enumerate(light_set.lights):
        name = f"{LAMP_NAME} {index:0{digits}d}"
        sun = bpy.data.lights.new(name, "SUN")
        sun.energy = light.strength
        sun.color = light.color
        sun.angle = sun_angle(light, sun_angle_rule, angle_scale)
        lamp = bpy.data.objects.new(name, sun)
        lamp.rotation_mode = "QUATERNION"
        lamp.rotation_quaternion = Vector(light.direction).to_track_quat("Z", "Y")
        lamp.visible_glossy = in_reflections
        lamp[LAMP_KEY] = index
        collection.objects.link(lamp)
    if document is None:
        document = light_list_document(light_set, "", "")
    collection[DOCUMENT_KEY] = json.dumps(document)
    return collection


def remove_constellation(scene):
    """Remove the scene's constellation lamps, their light data and (when nothing else is in
    it) the collection. Returns the number of lamps removed."""
    collection = find_constellation(scene)
    if collection is None:
        return 0
    removed = _remove_lamps(collection)
    if collection.objects or collection.children:
        del collection[DOCUMENT_KEY]  # the user keeps their own things in it
    else:
        bpy.data.collections.remove(collection)
    return removed


def find_constellation(scene):
    """The scene's constellation collection, or None."""
    return next((c for c in scene.collection.children_recursive if DOCUMENT_KEY in c), None)


def constellation_document(scene):
    """The light-list dict the scene's constellation was made from, or None."""
    collection = find_constellation(scene)
    return None if collection is None else json.loads(collection[DOCUMENT_KEY])


def constellation_world(scene):
    """The world the scene's constellation was made from (its lighting may be hidden), or None."""
    document = constellation_document(scene)
    name = document.get("blender", {}).get("world") if document else None
    return bpy.data.worlds.get(name) if name else None


def _remove_lamps(collection):
    lamps = [obj for obj in collection.objects if LAMP_KEY in obj]
    for lamp in lamps:
        data = lamp.data
        bpy.data.objects.remove(lamp)
        if data is not None and data.users == 0:
            bpy.data.lights.remove(data)
    return len(lamps)
