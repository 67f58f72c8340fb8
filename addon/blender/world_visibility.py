"""Keeping the world visible to the camera while the lamps take over its lighting.

A Mix Shader goes between the world's shader and each active World Output: its first shader
is left empty (no light), its second is the user's shader, and its factor says which rays see
the world:

- hidden: Light Path "Is Camera Ray". Cycles evaluates a world for its light sampling (and
  the importance map behind it) with no ray flag set, so there it is black too: the world
  lights nothing, by either strategy.
- kept in reflections (keep_glossy): 1 - "Is Diffuse Ray", with the world's Cycles ray
  visibility for diffuse and volume-scatter rays switched off. Cycles then still samples the
  world as a light for glossy surfaces (a factor of 1 with no flag set) while the visibility
  keeps it from every diffuse closure and volume, so reflections of a bright sun get multiple
  importance sampling instead of fireflies; EEVEE from Blender 5 captures the world twice, as
  a diffuse and as a glossy ray sees it, and lights each from its own capture. EEVEE in 4.2
  captures it once, as a glossy ray, for diffuse and glossy light alike: there the world keeps
  its diffuse light too.

While the world lights nothing (World in Reflections off), Cycles' world importance sampling is
switched off too (world.cycles.sampling_method NONE): a sampled world that is black off camera
only wastes light samples, and for a Sky Texture with its sun disc Cycles aims them at the sun
from the node's settings. Measured (a sky with its sun at 20 degrees, 64 lamps, 128 samples,
100 x 75, benchmarks/any_world.py's scene): with the world sampled, the lamp render's mean was
1.8 % low and its per-pixel L1 4.5 % against the same lamps with it off, and it took 8.4 s against
5.3 s; for a plain HDRI L1 1.6 %, 9.9 s against 5.6 s.

EEVEE also extracts a sun from the world's brightest texels (world.sun_threshold): from the
glossy capture, that would add a second, extracted sun on top of the lamps, so it is switched
off (threshold 0) while the world's lighting is hidden.

The added nodes, the link they replaced and the settings changed are recorded on the world, so
restoring puts back exactly the user's world.
"""

import json

from .render_settings import restore_recorded, set_recorded

RECORD_KEY = "median_cut_lights_world"  # on the world: JSON of what hide_world_lighting changed
NODE_PREFIX = "Median Cut Lights"
HIDDEN_WORLD_SETTINGS = {"sun_threshold": 0.0}  # EEVEE: no sun extracted from the world
REFLECTING_WORLD_SETTINGS = {"cycles_visibility.diffuse": False, "cycles_visibility.scatter": False}
UNSAMPLED_WORLD_SETTINGS = {"cycles.sampling_method": "NONE"}  # Cycles: no light samples for a black world


def hide_world_lighting(world, keep_glossy=False):
    """Stop ``world`` lighting diffuse surfaces (and glossy ones unless ``keep_glossy``)."""
    restore_world_lighting(world)
    tree = world.node_tree
    outputs = {node.name: node for node in (tree.get_output_node("CYCLES"), tree.get_output_node("EEVEE")) if node}
    record = {"nodes": [], "links": [], "settings": {}}
    settings = {**HIDDEN_WORLD_SETTINGS, **(REFLECTING_WORLD_SETTINGS if keep_glossy else UNSAMPLED_WORLD_SETTINGS)}
    record["settings"] = set_recorded(world, settings)
    for index, output in enumerate(outputs.values()):
        surface = output.inputs["Surface"]
        original = surface.links[0].from_socket if surface.is_linked else None
        record["links"].append({"output": output.name,
                                "node": original.node.name if original else "",
                                "socket": original.identifier if original else ""})
        light_path = _add(tree, "ShaderNodeLightPath", f"{NODE_PREFIX} Light Path {index}", record,
                          output.location.x - 400, output.location.y - 250)
        mix = _add(tree, "ShaderNodeMixShader", f"{NODE_PREFIX} Hide World {index}", record,
                   output.location.x, output.location.y - 250)
        factor = light_path.outputs["Is Camera Ray"]
        if keep_glossy:
            not_diffuse = _add(tree, "ShaderNodeMath", f"{NODE_PREFIX} Not Diffuse {index}", record,
                               output.location.x - 200, output.location.y - 250)
            not_diffuse.operation = "SUBTRACT"
            not_diffuse.inputs[0].default_value = 1.0
            tree.links.new(light_path.outputs["Is Diffuse Ray"], not_diffuse.inputs[1])
            factor = not_diffuse.outputs[0]
        tree.links.new(factor, mix.inputs["Fac"])
        if original is not None:
            tree.links.new(original, mix.inputs[2])
        tree.links.new(mix.outputs[0], surface)
    world[RECORD_KEY] = json.dumps(record)


def restore_world_lighting(world):
    """Undo hide_world_lighting on ``world``; returns whether there was anything to undo."""
    if world is None or RECORD_KEY not in world:
        return False
    record = json.loads(world[RECORD_KEY])
    restore_recorded(world, record.get("settings", {}))
    tree = world.node_tree
    for name in record["nodes"]:
        node = tree.nodes.get(name)
        if node is not None:
            tree.nodes.remove(node)
    for link in record["links"]:
        output, source = tree.nodes.get(link["output"]), tree.nodes.get(link["node"])
        if output is not None and source is not None:
            socket = next(s for s in source.outputs if s.identifier == link["socket"])
            tree.links.new(socket, output.inputs["Surface"])
    del world[RECORD_KEY]
    return True


def added_node_names(world):
    """Names of the nodes hide_world_lighting put into ``world``'s tree (none while it is not hidden)."""
    return set(json.loads(world[RECORD_KEY])["nodes"]) if is_world_lighting_hidden(world) else set()


def is_world_lighting_hidden(world):
    return world is not None and RECORD_KEY in world


def _add(tree, node_type, name, record, x, y):
    node = tree.nodes.new(node_type)
    node.name = node.label = name
    node.location = (x, y)
    record["nodes"].append(node.name)
    return node
