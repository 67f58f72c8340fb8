"""Scene render settings a constellation needs, changed under a record so that Clear (and a
re-run) put back exactly what the user had.

The settings are named by their path from the scene ("eevee.shadow_pool_size"); the record
on the scene holds each one's value from before the first change. Settings a Blender version
lacks are skipped, so one list serves 4.2 and 5.x.

EEVEE: every sun's shadow needs pages of the scene's shadow pool, and tens of suns overflow
the default one ("Shadow buffer full": most suns then lose their shadows). The pool size, the
shadow resolution scale and which suns cast shadows follow core.eevee_shadows' budget.

Cycles: the light tree (on by default) weighs every sun and the world by power and orientation;
off, every light is picked as often, and the time per sample no longer grows with the number of
suns. Which pays is core.light_sampling's (docs/comparisons.md, "Cycles' light sampling").
"""

import json

from ..core.eevee_shadows import shadow_budget
from ..core.light_sampling import light_tree_pays

RECORD_KEY = "median_cut_lights_render_settings"  # on the scene: JSON {path: the user's value, None if unset}


def apply_render_settings(scene, values):
    """Set every ``{path: value}`` on ``scene``, recording the user's values first."""
    restore_render_settings(scene)
    record = set_recorded(scene, values)
    if record:
        scene[RECORD_KEY] = json.dumps(record)


def set_recorded(root, values):
    """Set each dotted path of ``values`` under ``root`` (a scene, a world) that this Blender has;
    returns {path: its value before, or None where it had never been set}, for restore_recorded.
    Cycles' settings are ID properties in Blender 4.2, stored only once set: one that had never
    been set is unset again on restoring, so that nothing is left behind."""
    record = {}
    for path, value in values.items():
        owner, name = owner_of(root, path)
        if owner is None:
            continue
        record[path] = _plain(getattr(owner, name)) if owner.is_property_set(name) else None
        setattr(owner, name, value)
    return record


def restore_recorded(root, record):
    """Put back what set_recorded changed under ``root``, from its record."""
    for path, value in record.items():
        owner, name = owner_of(root, path)
        if owner is None:
            continue
        if value is None:
            owner.property_unset(name)
        else:
            setattr(owner, name, value)


def restore_render_settings(scene):
    """Put back what apply_render_settings changed; returns whether there was a record."""
    if scene is None or RECORD_KEY not in scene:
        return False
    restore_recorded(scene, json.loads(scene[RECORD_KEY]))
    del scene[RECORD_KEY]
    return True


def uses_light_tree(light_sampling, light_set, world_lights):
    """Whether Cycles' light tree is on under the operator's ``light_sampling``; AUTOMATIC follows
    core.light_sampling (``world_lights``: the world still lights reflections)."""
    if light_sampling == "AUTOMATIC":
        return light_tree_pays(light_set, world_lights)
    return light_sampling == "LIGHT_TREE"


def set_constellation_render_settings(scene, lamps, energies, cycles_light_tree):
    """Size EEVEE's shadow pool and resolution scale for ``lamps`` (suns carrying ``energies``) from
    the user's own settings, switch off the shadows of the suns beyond that budget, and set Cycles'
    light tree on or off; returns the core ShadowBudget."""
    restore_render_settings(scene)
    eevee = scene.eevee
    budget = shadow_budget(energies, int(eevee.shadow_pool_size), eevee.shadow_resolution_scale)
    apply_render_settings(scene, {"eevee.shadow_pool_size": str(budget.pool_mb),
                                  "eevee.shadow_resolution_scale": budget.resolution_scale,
                                  "cycles.use_light_tree": cycles_light_tree})
    for lamp, shadowed in zip(lamps, budget.shadowed):
        lamp.data.use_shadow = shadowed
    return budget


def owner_of(root, path):
    """The object holding the last name of the dotted ``path`` from ``root`` (a scene, a world) and
    that name, or (None, name) where this Blender lacks it."""
    *parents, name = path.split(".")
    owner = root
    for parent in parents:
        owner = getattr(owner, parent, None)
        if owner is None:
            return None, name
    return (owner, name) if hasattr(owner, name) else (None, name)


def _plain(value):
    """A JSON-ready copy of an RNA value (enums are strings, vectors become lists)."""
    return list(value) if hasattr(value, "__len__") and not isinstance(value, str) else value
