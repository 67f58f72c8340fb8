"""Building world node trees for the tests, on both bpy 4.2 (worlds start without nodes) and 5.x."""

import bpy
import numpy as np


def new_world(scene, name="World"):
    """A world with the default Background -> World Output tree, made the scene's world."""
    world = bpy.data.worlds.new(name)
    if world.node_tree is None:  # bpy 4.x; in 5.x worlds always have nodes and use_nodes is deprecated
        world.use_nodes = True
    scene.world = world
    return world


def environment_world(scene, image, strength=1.0):
    """A world lit by ``image`` (an Image or a path): Environment Texture -> Background."""
    world = new_world(scene)
    tree = world.node_tree
    texture = tree.nodes.new("ShaderNodeTexEnvironment")
    texture.image = bpy.data.images.load(image) if isinstance(image, str) else image
    background = tree.nodes["Background"]
    background.inputs["Strength"].default_value = strength
    tree.links.new(texture.outputs["Color"], background.inputs["Color"])
    return world, texture, background


def add_environment_background(world, image, strength=1.0):
    """Another Environment Texture -> Background pair in ``world``'s tree, connected to nothing."""
    tree = world.node_tree
    texture = tree.nodes.new("ShaderNodeTexEnvironment")
    texture.image = bpy.data.images.load(image) if isinstance(image, str) else image
    background = tree.nodes.new("ShaderNodeBackground")
    background.inputs["Strength"].default_value = strength
    tree.links.new(texture.outputs["Color"], background.inputs["Color"])
    return texture, background


def join_shaders(world, first, second, node_type="ShaderNodeMixShader", factor=0.5):
    """A Mix (with ``factor``) or Add Shader of two shader nodes, made the World Output's surface."""
    tree = world.node_tree
    join = tree.nodes.new(node_type)
    shaders = [socket for socket in join.inputs if socket.type == "SHADER"]
    if node_type == "ShaderNodeMixShader":
        join.inputs["Fac"].default_value = factor
    tree.links.new(first.outputs[0], shaders[0])
    tree.links.new(second.outputs[0], shaders[1])
    tree.links.new(join.outputs[0], tree.nodes["World Output"].inputs["Surface"])
    return join


def add_mapping(world, texture, rotation=(0.0, 0.0, 0.0), scale=(1.0, 1.0, 1.0), vector_type="POINT"):
    """Texture Coordinate (Generated) -> Mapping -> the texture's Vector."""
    tree = world.node_tree
    coordinates = tree.nodes.new("ShaderNodeTexCoord")
    mapping = tree.nodes.new("ShaderNodeMapping")
    mapping.vector_type = vector_type
    mapping.inputs["Rotation"].default_value = rotation
    mapping.inputs["Scale"].default_value = scale
    tree.links.new(coordinates.outputs["Generated"], mapping.inputs["Vector"])
    tree.links.new(mapping.outputs["Vector"], texture.inputs["Vector"])
    return mapping


def generated_image(name, rgb):
    """A float image in bpy.data holding ``rgb`` (H x W x 3, row 0 at the top)."""
    height, width = rgb.shape[:2]
    image = bpy.data.images.new(name, width, height, alpha=True, float_buffer=True)
    rgba = np.concatenate([rgb, np.ones((height, width, 1))], axis=2)[::-1]
    image.pixels.foreach_set(np.ascontiguousarray(rgba, np.float32).ravel())
    return image


def world_tree_snapshot(world):
    """Everything about a world that Median Cut Lights may touch, for exact comparison."""
    tree = world.node_tree
    nodes = {node.name: (node.bl_idname, tuple(node.location),
                         tuple(_socket_value(s) for s in node.inputs)) for node in tree.nodes}
    links = sorted((link.from_node.name, link.from_socket.identifier, link.to_node.name, link.to_socket.identifier,
                    link.is_muted) for link in tree.links)
    visibility = {flag: getattr(world.cycles_visibility, flag)  # read first: bpy 4.2 creates it as an ID property
                  for flag in ("camera", "diffuse", "glossy", "transmission", "scatter")}
    visibility["sampling_method"] = world.cycles.sampling_method  # as cycles_visibility: 4.2 creates the group
    properties = {key: world[key].to_dict() if hasattr(world[key], "to_dict") else world[key] for key in world.keys()}
    return {"nodes": nodes, "links": links, "id_properties": properties, "visibility": visibility,
            "color": tuple(world.color)}


def _socket_value(socket):
    value = getattr(socket, "default_value", None)
    values = tuple(value) if hasattr(value, "__len__") else (value,)
    values = tuple("nan" if isinstance(v, float) and v != v else v for v in values)  # NaN equals itself here
    return values if hasattr(value, "__len__") else values[0]
