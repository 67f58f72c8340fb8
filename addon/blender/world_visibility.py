"""Keeping the world visible to the camera while the lamps take over its lighting.

A Mix Shader goes between the world's shader and each active World Output: its factor is
Light Path "Is Camera Ray" (or the maximum with "Is Glossy Ray" when reflections keep the
world), its first shader is left empty (no light) and its second is the user's shader.
Cycles and EEVEE both honour it (EEVEE in Blender 4.2 captures the world once, as a glossy
ray sees it, for its diffuse and its glossy light alike, so there keeping glossy keeps both).

EEVEE also extracts a sun from the world's brightest texels (world.sun_threshold): from the
glossy capture, that would add a second, extracted sun on top of the lamps, so it is switched
off (threshold 0) while the world's lighting is hidden.

The added nodes, the link they replaced and the settings changed are recorded on the world, so
restoring puts back exactly the user's world.
"""

import json

RECORD_KEY = "median_cut_lights_world"  # on the world: JSON of what hide_world_lighting changed
NODE_PREFIX = "Median Cut Lights"
HIDDEN_WORLD_SETTINGS = {"sun_threshold": 0.0}  # EEVEE: no sun extracted from the world


def hide_world_lighting(world, keep_glossy=False):
    """Stop ``world`` lighting diffuse surfaces (and glossy ones unless ``keep_glossy``)."""
    restore_world_lighting(world)
    tree = world.node_tree
    outputs = {node.name: node for node in (tree.get_output_node("CYCLES"), tree.get_output_node("EEVEE")) if node}
    record = {"nodes": [], "links": [], "settings": {}}
    for name, value in HIDDEN_WORLD_SETTINGS.items():
        if hasattr(world, name):
            record["settings"][name] = getattr(world, name)
            setattr(world, name, value)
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
            maximum = _add(tree, "ShaderNodeMath", f"{NODE_PREFIX} Camera or Glossy {index}", record,
                           output.location.x - 200, output.location.y - 250)
            maximum.operation = "MAXIMUM"
            tree.links.new(factor, maximum.inputs[0])
            tree.links.new(light_path.outputs["Is Glossy Ray"], maximum.inputs[1])
            factor = maximum.outputs[0]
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
    for name, value in record.get("settings", {}).items():
        setattr(world, name, value)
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
