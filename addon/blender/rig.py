"""The rig: the constellation's suns hang from Empties driven so that they follow the world's
rotation and strength at every frame, in the viewport and in (animation) renders.

The suns sit in the probe's own frame under a chain of Empties in the constellation's
collection. At the top, "Median Cut Lights Rig" turns about world Z by its Rotation Offset;
under it comes one Empty per lookup stage (Mapping nodes from the world side in, then the
Environment Texture's own mapping), each turning as the inverse of its stage
(core.mapping.following_turn), so that a lamp's world direction is R^-1 (image direction)
whatever the rotations are. The Rotation Offset also drives a Mapping node that the add-on
adds at the world side of the chain, so the background and the lights cannot drift apart.
Every sun's energy is driven by the Background strength (times the constant Mix weights) and
the rig's Intensity, every soft sun's angle by its Softness.

A world has one offset node, however many scenes it lights: the first rig made on it turns it
by its Rotation Offset, and the rigs of other scenes' constellations made from the same world
follow the node instead, so one Rotation Offset turns the background and every scene's lamps.
When the rig that turns it goes (Clear, Bake), one that follows takes over its control.

All drivers are simple expressions, which Blender evaluates without Python: they work in a
file opened without "Auto Run Python Scripts" and without the add-on. A stage with a
non-uniform scale changes solid angles, so no turn can follow it: it and everything inside it
stay as they were at creation, and the rig follows only the turns outside it.
"""

import json
import math
import os
from dataclasses import dataclass

import bpy
import numpy as np
from mathutils import Matrix

from ..core.color import luminance
from ..core.color_nodes import grading_key
from ..core.mapping import (following_turn, rig_local_direction, rig_lookup_matrix, rotation_euler_degrees,
                            same_direction_map)
from ..core.probe import ProbeError
from ..core.sphere import aim_quaternion, cone_mean_cosine, euler_matrix
from .lamps import (LAMP_KEY, OWNER_KEY, constellation_document, constellation_lamps, constellation_objects,
                    constellation_world, find_constellation, world_constellations)
from .world_bake import RIG_NODE_KEY, BakeSettings, followed_chain, world_state_key
from .world_probe import NotAnHdriChain, ValueHolder, find_world_probe

RIG_NAME = "Median Cut Lights Rig"
RIG_KEY = "median_cut_lights_rig"  # on the top Empty: JSON of what the rig was made to follow
IMAGE_KEY = "median_cut_lights_image"  # on the top Empty: the image the lamps were made from
STAGE_KEY = "median_cut_lights_stage"  # on the Empties under it: their place in the chain, outermost 0
OWNED_NODE_KEY = RIG_NODE_KEY  # on world nodes the rig added: "offset" or "coordinates"
MADE_ANIMATION_KEY = "median_cut_lights_made_animation_data"  # on the offset node: it gave its tree AnimData
OFFSET_NODE = "Median Cut Lights Rotation Offset"
LAMPS_GONE = ("Every lamp of these Median Cut Lights has been deleted: click Update Lights to make them again, "
              "or Clear Lights to remove the rest")
INTENSITY, SOFTNESS, ROTATION_OFFSET = "Intensity", "Softness", "Rotation Offset"
CONTROLS = {  # the artist's controls on the rig: custom properties (name -> their UI data)
    INTENSITY: {"default": 1.0, "min": 0.0, "soft_max": 4.0,
                "description": "Multiplies the strength of every lamp (which also follows the Background strength)"},
    SOFTNESS: {"default": 1.0, "min": 0.0, "soft_max": 4.0,
               "description": "Multiplies every sun's angle: softer or sharper shadows (no effect on hard, "
                              "angle 0 suns)"},
    ROTATION_OFFSET: {"default": 0.0, "subtype": "ANGLE",
                      "description": f"Turns the lamps and the world's HDRI together about the world Z axis "
                                     f"(through the Mapping node '{OFFSET_NODE}')"},
}


@dataclass(frozen=True)
class RigStatus:
    """What a rig follows now: ``problem`` says why it does not ("" when it does), ``note``
    what it cannot follow even then ("" when nothing); ``soft`` whether Softness has suns to soften;
    ``offset_rig`` the rig holding the Rotation Offset that turns it (another scene's where the world
    is shared; None where none does), ``sharing`` which other scenes that turns too ("" when none)."""

    rig: object
    problem: str
    note: str
    soft: bool
    offset_rig: object = None
    sharing: str = ""


@dataclass(frozen=True)
class _Plan:
    """How a rig follows a world probe."""

    offset_node: object  # the add-on's offset Mapping node at the world side of the chain, or None
    followed: tuple  # (LookupStage, FollowingTurn) the rig turns with, outermost first
    fixed: tuple  # LookupStages it cannot follow, innermost first
    fixed_matrix: np.ndarray  # their product (identity when there are none)


def build_rig(scene, collection, world, hdri, light_set):
    """Hang the lamps just made from ``light_set`` from a new rig that follows ``hdri`` (a
    world_probe.WorldHdri, the one HDRI lighting ``world``, or a world_bake.FollowedChain of a baked
    world, whose image is None); a previous rig is replaced and its controls are kept."""
    previous = find_rig(collection)
    controls = {name: float(previous[name]) if previous is not None and name in previous else spec["default"]
                for name, spec in CONTROLS.items() if name != ROTATION_OFFSET}
    plan = _plan(hdri)
    offset_node = plan.offset_node
    turning = _offset_rig(offset_node, _other_rigs(world, scene)) if offset_node is not None else None
    offset = _current_offset(offset_node) if offset_node is not None else 0.0
    remove_rig(collection)
    if offset_node is None:
        offset_node = _insert_offset_node(hdri.direction_input)
    rig = _new_empty(RIG_NAME, collection, "PLAIN_AXES", 1.0)
    for name, value in controls.items():
        _set_control(rig, name, value)
    if turning is None:
        _set_control(rig, ROTATION_OFFSET, offset)
        _turn_offset_node(rig, offset_node)
    else:  # another scene's rig turns this world's offset: follow the node
        rig.rotation_euler = (0.0, 0.0, offset)
        _drive(rig, "rotation_euler", 2, "-rotation", {"rotation": _offset_target(offset_node, world)})
    leaf = rig
    for place, (stage, turn) in enumerate(plan.followed):
        leaf = _stage_empty(stage, turn, place, leaf, collection, world)
    bg_strength = float(hdri.strength_holder.struct.default_value)
    strength = _target(hdri.strength_holder, world)
    for lamp, light in zip(constellation_lamps(collection), light_set.lights):
        lamp.parent = leaf
        lamp.rotation_quaternion = aim_quaternion(rig_local_direction(light.direction, hdri.lookup_matrix,
                                                                      plan.fixed_matrix))
        energy = f"strength * {light.strength / bg_strength!r} * intensity"
        if lamp.data.angle > 0.0:
            angle = f"min({lamp.data.angle!r} * softness, {math.pi!r})"
            _drive(lamp.data, "angle", None, angle, {"softness": _own(rig, SOFTNESS)})
            _drive(lamp.data, "energy", None, f"{energy} * (1 + cos({angle} / 2)) / 2",  # core.lights.sun_strength
                   {"strength": strength, "intensity": _own(rig, INTENSITY), "softness": _own(rig, SOFTNESS)})
        else:
            _drive(lamp.data, "energy", None, energy, {"strength": strength, "intensity": _own(rig, INTENSITY)})
    if hdri.image is not None:
        rig[IMAGE_KEY] = hdri.image
    rig[RIG_KEY] = json.dumps({"image": _image_signature(hdri.image) if hdri.image is not None else None,
                               "baked": hdri.image is None, "grading": grading_key(hdri.grading),
                               "weight": hdri.strength / bg_strength,
                               "turns": [_turn_record(turn) for _, turn in plan.followed],
                               "fixed_matrix": plan.fixed_matrix.tolist(),
                               "fixed_stages": [stage.node.name for stage in plan.fixed],
                               "followed_nodes": [_node_record(stage.node) for stage, _ in plan.followed],
                               "offset_node": _node_record(offset_node),
                               "soft": any(lamp.data.angle > 0.0 for lamp in constellation_lamps(collection))})
    return rig


def find_rig(collection):
    """The top Empty of a constellation's rig, or None."""
    return next(iter(constellation_objects(collection, RIG_KEY)), None) if collection is not None else None


def remove_rig(collection):
    """Remove the rig's Empties and the drivers it gave the lamps (which are left without a
    parent, to be removed or placed by the caller); returns whether there was a rig."""
    empties = constellation_objects(collection, RIG_KEY) + constellation_objects(collection, STAGE_KEY)
    lamps = constellation_lamps(collection)
    for lamp in lamps:
        _remove_drivers(lamp.data, ("energy", "angle"))
    for empty in empties:
        bpy.data.objects.remove(empty)
    return bool(empties)


def release_rotation_offset(world, scene, keep_nodes=False):
    """Let go of the rig nodes in ``world``'s node trees that only ``scene``'s constellation needs
    (call it while ``scene``'s rig is still there, so that its Rotation Offset can be handed on):
    an offset node that another scene's rig turns stays; one that another scene's rig follows
    stays and passes to that rig's control; the rest are taken out, relinking what they were
    inserted between, or with ``keep_nodes`` stay at their current turn without a driver.
    Returns whether any node was taken out."""
    others = _other_rigs(world, scene)
    removed = False
    for tree in _world_trees(world):
        kept = []
        for node in [node for node in tree.nodes if _is_offset_node(node)]:
            if _offset_rig(node, others) is None:
                offset = _current_offset(node)
                heir = next((rig for rig in others if _follows(rig, node, world)), None)
                if heir is not None:
                    _set_control(heir, ROTATION_OFFSET, offset)
                    _turn_offset_node(heir, node)
                elif keep_nodes:
                    _drop_offset_driver(node)
                    node.inputs["Rotation"].default_value[2] = -offset
                else:
                    _remove_offset_node(node)
                    removed = True
                    continue
            kept.append(node)
        feeding_kept = {link.from_node.name for node in kept for link in node.inputs["Vector"].links}
        for node in [node for node in tree.nodes if node.get(OWNED_NODE_KEY) == "coordinates"]:
            if node.name not in feeding_kept:
                tree.nodes.remove(node)
                removed = True
    return removed


def _remove_offset_node(node):
    """Take an offset node out of its tree, relinking what it was inserted between."""
    tree = node.id_data
    _drop_offset_driver(node)
    feeding = [link.from_socket for link in node.inputs["Vector"].links if OWNED_NODE_KEY not in link.from_node]
    targets = [link.to_socket for link in node.outputs["Vector"].links]
    tree.nodes.remove(node)
    for source in feeding:
        for target in targets:
            tree.links.new(source, target)


def bake_rig(scene, depsgraph):
    """Turn the scene's rigged constellation into plain lamps as they are now (no drivers, no
    rig); the offset node keeps its current turn. Returns the number of lamps baked."""
    collection = find_constellation(scene)
    lamps = constellation_lamps(collection) if collection is not None else []
    now = [(lamp, lamp.evaluated_get(depsgraph)) for lamp in lamps]
    now = [(lamp, _world_direction(evaluated), evaluated.data.energy, evaluated.data.angle) for lamp, evaluated in now]
    release_rotation_offset(constellation_world(scene), scene, keep_nodes=True)
    remove_rig(collection)
    for lamp, direction, energy, angle in now:
        lamp.data.energy, lamp.data.angle = energy, angle
        lamp.parent = None
        lamp.matrix_parent_inverse = Matrix.Identity(4)
        lamp.location, lamp.scale = (0.0, 0.0, 0.0), (1.0, 1.0, 1.0)
        lamp.rotation_quaternion = aim_quaternion(direction)
    return len(now)


def rig_status(scene):
    """The RigStatus of the scene's rig, or None when its constellation has no rig."""
    collection = find_constellation(scene)
    rig = find_rig(collection)
    if rig is None:
        return None
    record = json.loads(rig[RIG_KEY])
    note = (f"'{record['fixed_stages'][-1]}' has a non-uniform Scale: the lights follow only the turns outside it"
            if record["fixed_stages"] else "")
    world = constellation_world(scene)
    offset_rig = _offset_control(scene, rig, world)
    others = [other.name for other, _ in world_constellations(world) if other != scene]
    sharing = (f"World '{world.name}' also lights {scenes_named(others)}: the Rotation Offset turns "
               f"{'their' if len(others) > 1 else 'its'} lights too" if others and offset_rig is not None else "")
    problem = _world_problem(scene, rig, record) or _offset_problem(rig, offset_rig, world)
    return RigStatus(rig, problem, note, record["soft"], offset_rig, sharing)


def _world_problem(scene, rig, record):
    """Why the rig no longer follows its world ("" when it does)."""
    if not constellation_lamps(rig[OWNER_KEY]):
        return LAMPS_GONE
    world = constellation_world(scene)
    if world is None:
        return "The world these lights were made from is gone"
    if scene.world != world:
        now = f"'{scene.world.name}'" if scene.world is not None else "none"
        return f"The scene's world is now {now}; these lights follow '{world.name}'"
    gone = _gone_node_problem(world, record)
    if record.get("baked"):
        chain = followed_chain(world)
        if gone or chain is None:
            return gone or (f"World '{world.name}' no longer takes its direction through one chain of Mapping "
                            "nodes into one Background: click Update Lights")
        return _stage_problem(rig, record, world, chain, _plan(chain), constellation_lamps(rig[OWNER_KEY]))
    try:
        probe = find_world_probe(world)
    except NotAnHdriChain as error:
        return (f"World '{world.name}' is no longer an HDRI the rig can follow ({error.node.name}): click Update "
                "Lights to bake it into lamps")
    except ProbeError as error:
        return f"{gone}; {error}" if gone else str(error)
    if gone:
        return gone
    hdri = followable_hdri(probe)
    if hdri is None:
        return f"World '{world.name}' now mixes several HDRIs or colours; a rig follows one HDRI"
    return _stage_problem(rig, record, world, hdri, _plan(hdri), constellation_lamps(rig[OWNER_KEY]))


def baked_world_problem(scene):
    """Why the scene's lamps, made from a bake of its world, no longer match it ("" when they do or were
    not baked): a changed procedural input (sun elevation, a ramp) changes the lighting branch's state."""
    document = constellation_document(scene)
    bake = (document or {}).get("blender", {}).get("bake")
    if bake is None:
        return ""
    world = constellation_world(scene)
    if world is None or scene.world != world:
        return "The scene's world is no longer the one these lights were baked from: click Update Lights"
    settings = BakeSettings(width=bake["width"], height=bake["height"], samples=bake["samples"],
                            strips=bake["strips"])
    try:
        state = world_state_key(world, settings)
    except ProbeError as error:
        return str(error)
    if state != bake["state"]:
        return f"World '{world.name}' has changed since it was baked: click Update Lights to bake it again"
    return ""


def followed_source(probe):
    """What a rig follows in a world_probe.WorldProbe: its one HDRI (followable_hdri), or for a baked
    world (no HDRIs) its world_bake.FollowedChain; None where there is neither."""
    return followable_hdri(probe) if probe.hdris else followed_chain(probe.world)


def followable_hdri(probe):
    """The one HDRI a rig can follow in a world_probe.WorldProbe, or None where several HDRIs or a
    uniform colour light the world (their rotations and strengths cannot all move one rig)."""
    return probe.hdris[0] if len(probe.hdris) == 1 and not any(probe.constant_rgb) else None


def scenes_named(names):
    """"scene 'B'" or "scenes 'B', 'C'"."""
    return f"scene{'s' if len(names) > 1 else ''} {', '.join(repr(name) for name in names)}"


def light_list_now(scene, depsgraph):
    """The constellation's light-list document as its lamps are at the current frame: their
    directions, strengths and angles (a rig turns and dims them), and the lookup rotation and
    strength scale that go with them. None without a constellation. Lamps the user deleted
    are left out."""
    document = constellation_document(scene)
    if document is None:
        return None
    collection = find_constellation(scene)
    lamps = {lamp[LAMP_KEY]: lamp.evaluated_get(depsgraph) for lamp in constellation_lamps(collection)}
    lights = []
    for index, light in enumerate(document["lights"]):
        lamp = lamps.get(index)
        if lamp is not None:
            color = [float(c) for c in lamp.data.color]
            strength = lamp.data.energy / float(cone_mean_cosine(lamp.data.angle))  # undoes core.lights.sun_strength
            lights.append({**light, "direction": _world_direction(lamp).tolist(),
                           "rgb": [strength * c for c in color], "strength": strength, "color": color,
                           "sun_angle": lamp.data.angle, "sun_strength": lamp.data.energy})
    made_strength = sum(light["strength"] for light in document["lights"])
    total_rgb = np.sum([light["rgb"] for light in lights], axis=0) if lights else np.zeros(3)
    document.update(count=len(lights), lights=lights, total_rgb=[float(c) for c in total_rgb],
                    strength_scale=document["strength_scale"] * float(luminance(total_rgb)) / made_strength)
    rig = find_rig(collection)
    if rig is not None:
        made_lookup = np.asarray(document["blender"]["lookup_matrix"])
        lookup = rig_lookup_matrix(np.array(_innermost(rig).evaluated_get(depsgraph).matrix_world.to_3x3()),
                                   json.loads(rig[RIG_KEY])["fixed_matrix"])
        lookup *= np.cbrt(abs(np.linalg.det(made_lookup)) / abs(np.linalg.det(lookup)))
        document["rotation_euler_deg"] = list(rotation_euler_degrees(lookup))
        document["blender"]["lookup_matrix"] = lookup.tolist()
    return document


def _plan(hdri):
    """Which of ``hdri``'s stages a rig turns with and which it keeps fixed."""
    stages = list(hdri.stages)
    offset_node = None
    if _is_offset_node(stages[-1].node) and np.allclose(
            stages[-1].matrix, euler_matrix((0.0, 0.0, stages[-1].rotation[2])), atol=1e-7):
        offset_node = stages.pop().node
    turns = [following_turn(stage.vector_type, stage.scale, stage.axis_matrix) for stage in stages]
    first_followed = max((i + 1 for i, turn in enumerate(turns) if turn is None), default=0)
    fixed = tuple(stages[:first_followed])
    fixed_matrix = np.eye(3)
    for stage in fixed:
        fixed_matrix = fixed_matrix @ stage.matrix
    followed = tuple(reversed(list(zip(stages[first_followed:], turns[first_followed:]))))
    return _Plan(offset_node, followed, fixed, fixed_matrix)


def _stage_problem(rig, record, world, hdri, plan, lamps):
    """Why the rig no longer follows ``hdri`` of ``world`` as they are now ("" when it does); a baked
    world's other inputs are checked by baked_world_problem."""
    if hdri.image is not None and (hdri.image != rig.get(IMAGE_KEY) or _image_signature(hdri.image) != record["image"]):
        return f"Image '{hdri.image.name}' has changed since these lights were made"
    if grading_key(hdri.grading) != record.get("grading", grading_key(())):
        return (f"The colour nodes between Image '{hdri.image.name}' and its Background have changed since these "
                "lights were made")
    if plan.offset_node is None:
        return f"The Mapping node '{OFFSET_NODE}' (the Rotation Offset) is no longer at the world side of the HDRI"
    stage_empties = _stage_empties(rig)
    if ([_turn_record(turn) for _, turn in plan.followed] != record["turns"]
            or [stage.node.name for stage in plan.fixed] != record["fixed_stages"]
            or len(stage_empties) != len(plan.followed)
            or any(_driver_targets(empty, "rotation_euler") != [_target(h, world) for h in stage.rotation_holders]
                   for empty, (stage, _) in zip(stage_empties, plan.followed))):
        return "The world's Mapping nodes have changed since these lights were made"
    strength = _target(hdri.strength_holder, world)
    if (not math.isclose(hdri.strength, record["weight"] * float(hdri.strength_holder.struct.default_value),
                         rel_tol=1e-6)
            or (lamps and _driver_targets(lamps[0].data, "energy")[:1] != [strength])):  # all made alike
        return "The Background strength or the Mix factors on the way to it have changed"
    if lamps and _keyed_driver(lamps[0].data, "energy"):
        return ("These lights were made by an earlier Median Cut Lights, whose drivers switch dim lamps off: "
                "click Update Lights")
    leaf = _innermost(rig)
    stray = next((lamp for lamp in lamps if lamp.parent != leaf), None)
    if stray is not None:
        return f"'{stray.name}' no longer hangs from the rig"
    if not same_direction_map(np.array(leaf.matrix_world.to_3x3()),
                              np.linalg.inv(hdri.lookup_matrix) @ np.asarray(record["fixed_matrix"])):
        return "The lamps no longer match the world's rotation"
    return ""


def _gone_node_problem(world, record):
    """Which node the rig was made to follow is no longer in ``world``'s trees ("" when none is gone)."""
    missing = next((name for tree, name in record.get("followed_nodes", []) if _find_node(world, tree, name) is None),
                   None)
    if missing is not None:
        return (f"The world's Mapping nodes have changed since these lights were made: node '{missing}' is no "
                "longer there (deleted or renamed)")
    offset = record.get("offset_node")
    if offset is not None and _find_node(world, *offset) is None:
        return f"The Mapping node '{OFFSET_NODE}' (the Rotation Offset) has been deleted"
    return ""


def _offset_problem(rig, offset_rig, world):
    """Why the rig no longer turns with the world's Rotation Offset ("" when it does)."""
    if offset_rig is not None or world is None:
        return ""
    if ROTATION_OFFSET in rig:
        return (f"The Mapping node '{OFFSET_NODE}' is no longer turned by this rig's Rotation Offset: "
                "click Update Lights")
    return "The Rotation Offset belonged to another scene's Median Cut Lights, which are gone: click Update Lights"


def _offset_control(scene, rig, world):
    """The rig whose Rotation Offset turns ``rig`` and the world's offset node together: ``rig``
    itself, another scene's rig that ``rig`` follows through the node, or None (neither holds)."""
    for tree in _world_trees(world):
        for node in (node for node in tree.nodes if _is_offset_node(node)):
            if _driver_targets(rig, "rotation_euler") == [_own(rig, ROTATION_OFFSET)]:
                if _offset_rig(node, [rig]) is not None:
                    return rig
            elif _follows(rig, node, world):
                return _offset_rig(node, _other_rigs(world, scene))
    return None


def _other_rigs(world, scene):
    """The rigs of the other scenes' constellations made from ``world``."""
    rigs = (find_rig(collection) for other, collection in world_constellations(world) if other != scene)
    return [rig for rig in rigs if rig is not None]


def _offset_rig(node, rigs):
    """The one of ``rigs`` whose Rotation Offset drives the offset ``node``, or None."""
    return next((rig for rig in rigs if _offset_drivers(node) == [rig]), None)


def _offset_drivers(node):
    """The IDs the offset ``node``'s Rotation drivers read (a rig, or None where it was deleted)."""
    return [target[1] for target in _driver_targets(node.inputs["Rotation"], "default_value")]


def _follows(rig, node, world):
    """Whether ``rig`` turns with the offset ``node`` (rather than by its own Rotation Offset)."""
    return _driver_targets(rig, "rotation_euler") == [_offset_target(node, world)]


def _current_offset(node):
    """The Rotation Offset that turns ``node`` now: its driving rig's control (the node's own value
    is brought up to date only by the depsgraph of the window's scene), or the node's turn."""
    driving = _offset_drivers(node)
    if driving and driving[0] is not None and ROTATION_OFFSET in driving[0]:
        return float(driving[0][ROTATION_OFFSET])
    return -node.inputs["Rotation"].default_value[2]


def _offset_target(node, world):
    return _target(ValueHolder(node.inputs["Rotation"], "default_value", 2), world)


def _set_control(rig, name, value):
    rig[name] = value
    rig.id_properties_ui(name).update(**CONTROLS[name])


def _turn_offset_node(rig, node):
    """Make ``rig``'s Rotation Offset turn it and the offset ``node`` together."""
    rig.rotation_euler = (0.0, 0.0, rig[ROTATION_OFFSET])
    _drive(rig, "rotation_euler", 2, "offset", {"offset": _own(rig, ROTATION_OFFSET)})
    _drive(node.inputs["Rotation"], "default_value", 2, "-offset", {"offset": _own(rig, ROTATION_OFFSET)})


def _node_record(node):
    """(the node group's name, or "" for the world's own tree; the node's name), for _find_node."""
    tree = node.id_data
    return ["" if tree.is_embedded_data else tree.name, node.name]


def _find_node(world, tree_name, node_name):
    tree = world.node_tree if tree_name == "" else bpy.data.node_groups.get(tree_name)
    return tree.nodes.get(node_name) if tree is not None else None


def _keyed_driver(struct, prop):
    """Whether the driver on ``struct``'s ``prop`` maps its value through keys (as Blender 5's default does)."""
    animation = struct.id_data.animation_data
    path = struct.path_from_id(prop)
    return animation is not None and any(fcurve.data_path == path and len(fcurve.keyframe_points)
                                         for fcurve in animation.drivers)


def _stage_empties(rig):
    """The Empties under the rig, outermost first."""
    return sorted(constellation_objects(rig[OWNER_KEY], STAGE_KEY), key=lambda empty: empty[STAGE_KEY])


def _innermost(rig):
    stages = _stage_empties(rig)
    return stages[-1] if stages else rig


def _stage_empty(stage, turn, place, parent, collection, world):
    """The Empty that turns as the inverse of ``stage``, under ``parent``."""
    label = f"{stage.node.name} texture mapping" if stage.node.type == "TEX_ENVIRONMENT" else stage.node.name
    empty = _new_empty(f"{RIG_NAME}: {label}", collection, "ARROWS", 0.5)
    empty[STAGE_KEY] = place
    empty.parent = parent
    empty.matrix_parent_inverse = Matrix(turn.before).to_4x4()
    empty.scale = turn.scale
    empty.rotation_mode = turn.rotation_mode
    empty.rotation_euler = [turn.sign * angle for angle in stage.rotation]
    for axis, holder in enumerate(stage.rotation_holders):
        _drive(empty, "rotation_euler", axis, "rotation" if turn.sign > 0 else "-rotation",
               {"rotation": _target(holder, world)})
    return empty


def _new_empty(name, collection, display, size):
    empty = bpy.data.objects.new(name, None)
    empty.empty_display_type, empty.empty_display_size = display, size
    empty[OWNER_KEY] = collection
    collection.objects.link(empty)
    return empty


def _insert_offset_node(direction_input):
    """A POINT Mapping node (turned by the rig's Rotation Offset) just before the socket where
    the world direction enters the lookup; a Texture Coordinate node feeds it where nothing did."""
    tree, consumer = direction_input.id_data, direction_input.node
    feeding = [link for link in direction_input.links if link.is_valid and not link.is_muted]
    if feeding:
        source = feeding[0].from_socket
    else:
        coordinates = tree.nodes.new("ShaderNodeTexCoord")
        coordinates.location = (consumer.location.x - 450, consumer.location.y)
        coordinates[OWNED_NODE_KEY] = "coordinates"
        source = coordinates.outputs["Generated"]
    node = tree.nodes.new("ShaderNodeMapping")
    node.name = node.label = OFFSET_NODE
    node.vector_type = "POINT"
    node.location = (consumer.location.x - 220, consumer.location.y - 60)
    node[OWNED_NODE_KEY] = "offset"
    if tree.animation_data is None:
        tree.animation_data_create()
        node[MADE_ANIMATION_KEY] = True
    tree.links.new(source, node.inputs["Vector"])
    tree.links.new(node.outputs["Vector"], direction_input)
    return node


def _drop_offset_driver(node):
    tree = node.id_data
    node.inputs["Rotation"].driver_remove("default_value", 2)
    if node.get(MADE_ANIMATION_KEY) and tree.animation_data is not None and _is_empty(tree.animation_data):
        tree.animation_data_clear()
    node.pop(MADE_ANIMATION_KEY, None)


def _is_offset_node(node):
    return node.get(OWNED_NODE_KEY) == "offset"


def _world_trees(world):
    """The world's node tree and every node group inside it."""
    trees, pending = [], [world.node_tree] if world is not None and world.node_tree is not None else []
    while pending:
        tree = pending.pop()
        if tree not in trees:
            trees.append(tree)
            pending.extend(node.node_tree for node in tree.nodes if node.type == "GROUP" and node.node_tree)
    return trees


def _drive(struct, prop, index, expression, variables):
    """A simple-expression driver on ``struct``'s ``prop`` (component ``index``) reading
    ``variables``: name -> (id_type, ID, data path), whose value is the property's at any size.
    It replaces any driver already there (the offset node keeps its place across re-runs, its
    driver is made anew).

    Blender 5 gives a new driver's F-Curve two keys, (0, 0) and (1, 1), and maps the driver's value
    through them: a value within 1e-4 of a key's 0 or 1 becomes that key's value (a dim lamp's energy
    0), and one between them comes out of a Bezier segment. Blender 4.2 adds an identity Generator
    instead. Without keys and modifiers the driver's value is the property's value."""
    where = (prop,) if index is None else (prop, index)
    struct.driver_remove(*where)
    fcurve = struct.driver_add(*where)
    fcurve.keyframe_points.clear()
    for modifier in list(fcurve.modifiers):
        fcurve.modifiers.remove(modifier)
    driver = fcurve.driver
    driver.type = "SCRIPTED"
    for name, (id_type, owner, path) in variables.items():
        variable = driver.variables.new()
        variable.name, variable.type = name, "SINGLE_PROP"
        target = variable.targets[0]
        target.id_type, target.id, target.data_path = id_type, owner, path
    driver.expression = expression


def _own(rig, name):
    return "OBJECT", rig, f'["{name}"]'


def _target(holder, world):
    """(id_type, ID, data path) of a world_probe ValueHolder, for a driver variable."""
    path = f"{holder.struct.path_from_id()}.{holder.path}" + ("" if holder.index is None else f"[{holder.index}]")
    tree = holder.struct.id_data
    if tree.is_embedded_data:  # the world's own tree cannot be a driver target: go through the world
        return "WORLD", world, f"node_tree.{path}"
    return "NODETREE", tree, path


def _driver_targets(struct, prop):
    """(id_type, ID, data path) of the first variable of each driver on ``struct``'s ``prop``."""
    animation = struct.id_data.animation_data
    if animation is None:
        return []
    path = struct.path_from_id(prop)
    targets = []
    for fcurve in sorted(animation.drivers, key=lambda fcurve: fcurve.array_index):
        if fcurve.data_path == path and fcurve.driver.variables:
            target = fcurve.driver.variables[0].targets[0]
            targets.append((target.id_type, target.id, target.data_path))
    return targets


def _remove_drivers(struct, props):
    for prop in props:
        struct.driver_remove(prop)
    if struct.animation_data is not None and _is_empty(struct.animation_data):
        struct.animation_data_clear()


def _is_empty(animation_data):
    return animation_data.action is None and not animation_data.drivers and not animation_data.nla_tracks


def _turn_record(turn):
    return [turn.rotation_mode, turn.sign, [list(row) for row in turn.before], list(turn.scale)]


def _image_signature(image):
    """What tells a changed image apart without loading its pixels (image.size would, 1 s for an 8K EXR):
    its source and file, the file's size and time or the packed file's size, a generated image's size."""
    signature = [image.source, image.filepath, image.packed_file is not None]
    path = bpy.path.abspath(image.filepath, library=image.library)
    if image.packed_file is not None:
        signature.append(image.packed_file.size)
    elif image.source == "FILE" and os.path.isfile(path):
        stat = os.stat(path)
        signature += [stat.st_size, stat.st_mtime_ns]
    if image.source == "GENERATED":
        signature += [image.generated_width, image.generated_height]
    return signature


def _world_direction(lamp):
    """Where a sun lamp's light comes from: its +Z axis in world space, normalised in double precision."""
    axis = np.array(lamp.matrix_world.to_3x3(), np.float64)[:, 2]
    return axis / np.linalg.norm(axis)
