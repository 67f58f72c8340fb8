"""The constellation: one sun lamp per light in a "Median Cut Lights" collection of the scene.

The collection and lamps carry ID properties so that a re-run or Clear removes exactly
what was made here (and their light data, so nothing is left orphaned) and never a user's
own lights. Every lamp points at its collection, so it is found wherever it has been moved;
the collection points at the world it was made from (a pointer survives renames) and keeps
the light-list document for exporting.
"""

import json

import bpy

from ..core.light_list import light_list_document
from ..core.lights import sun_angle, sun_strength
from ..core.sphere import aim_quaternion

COLLECTION_NAME = "Median Cut Lights"
LAMP_NAME = "Median Cut Light"  # followed by the light's index
DOCUMENT_KEY = "median_cut_lights_document"  # on the collection: the light-list JSON it was made from
LAMP_KEY = "median_cut_lights_index"  # on each lamp object: its light's index
OWNER_KEY = "median_cut_lights_constellation"  # on each lamp and rig object: its constellation's collection
WORLD_KEY = "median_cut_lights_source_world"  # on the collection: the world it was made from


def create_constellation(scene, light_set, sun_angle_rule="hard", angle_scale=1.0, document=None,
                         in_reflections=True, world=None):
    """Replace the scene's constellation with one sun per light of ``light_set``.

    Each sun's colour is its light's colour and its -Z axis points along -direction (light
    travels from the light's direction). Its angle is core.lights.sun_angle under
    ``sun_angle_rule`` ("hard", "region" or "spread") times ``angle_scale``, and its strength
    core.lights.sun_strength: the light's irradiance, times the cone's mean cosine when it has an angle.
    ``document`` is the light-list dict kept for export (built without a source if omitted).
    ``in_reflections`` False makes the suns invisible to glossy rays (Cycles), for when the
    world itself still lights reflections: the light is then not counted twice. ``world`` is
    the world the lights come from.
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
        sun.angle = sun_angle(light, sun_angle_rule, angle_scale)
        sun.energy = sun_strength(light.strength, sun.angle)
        sun.color = light.color
        lamp = bpy.data.objects.new(name, sun)
        lamp.rotation_mode = "QUATERNION"
        lamp.rotation_quaternion = aim_quaternion(light.direction)
        lamp.visible_glossy = in_reflections
        lamp[LAMP_KEY] = index
        lamp[OWNER_KEY] = collection
        collection.objects.link(lamp)
    if document is None:
        document = light_list_document(light_set, "", "")
    collection[DOCUMENT_KEY] = json.dumps(document)
    if world is not None:
        collection[WORLD_KEY] = world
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
        collection.pop(WORLD_KEY, None)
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
    collection = find_constellation(scene)
    return None if collection is None else collection.get(WORLD_KEY)


def world_constellations(world):
    """(scene, constellation collection) of every scene whose constellation was made from ``world``."""
    found = [(scene, find_constellation(scene)) for scene in bpy.data.scenes] if world is not None else []
    return [(scene, collection) for scene, collection in found
            if collection is not None and collection.get(WORLD_KEY) == world]


def constellation_lamps(collection):
    """The lamps of a constellation in light order, wherever they are linked."""
    return sorted(constellation_objects(collection, LAMP_KEY), key=lambda lamp: lamp[LAMP_KEY])


def constellation_objects(collection, key):
    """Objects marked with ``key`` that belong to ``collection``'s constellation."""
    return [obj for obj in bpy.data.objects if key in obj and obj.get(OWNER_KEY) == collection]


def _remove_lamps(collection):
    """Remove the lamps and the light data only they use, in one batch (removing IDs one by one
    rescans the whole file each time: seconds for a thousand lamps)."""
    lamps = constellation_objects(collection, LAMP_KEY)
    uses = {}
    for lamp in lamps:
        if lamp.data is not None:
            uses[lamp.data] = uses.get(lamp.data, 0) + 1
    bpy.data.batch_remove(lamps + [data for data, count in uses.items() if data.users == count])
    return len(lamps)
