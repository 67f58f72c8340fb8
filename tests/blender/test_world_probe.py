"""Following a world's node tree to its HDRI, and reading the HDRI's pixels."""

import bpy
import numpy as np
import pytest
from mathutils import Euler

from addon.blender import world_probe
from addon.blender.world_probe import find_world_probe, read_probe_pixels
from addon.core.png import write_png
from addon.core.probe import ProbeError
from addon.core.srgb import srgb_to_linear

from tests.exr_files import write_exr

from .worlds import add_mapping, environment_world, generated_image, new_world

GRADIENT = np.linspace(0.0, 1.0, 16 * 32 * 3, dtype=np.float32).reshape(16, 32, 3)


def test_plain_environment_world(empty_file):
    world, texture, _ = environment_world(empty_file, generated_image("probe", GRADIENT), strength=2.5)
    probe = find_world_probe(world)
    assert probe.texture == texture and probe.image == texture.image
    assert probe.strength == pytest.approx(2.5)
    np.testing.assert_array_equal(probe.lookup_matrix, np.eye(3))


def test_follows_reroutes_node_groups_and_mix_shaders(empty_file):
    world, texture, background = environment_world(empty_file, generated_image("probe", GRADIENT), strength=2.0)
    tree = world.node_tree
    reroute = tree.nodes.new("NodeReroute")
    group = bpy.data.node_groups.new("Pass Color", "ShaderNodeTree")
    group.interface.new_socket("Color", in_out="INPUT", socket_type="NodeSocketColor")
    group.interface.new_socket("Color", in_out="OUTPUT", socket_type="NodeSocketColor")
    group_input, group_output = group.nodes.new("NodeGroupInput"), group.nodes.new("NodeGroupOutput")
    group.links.new(group_input.outputs[0], group_output.inputs[0])
    group_node = tree.nodes.new("ShaderNodeGroup")
    group_node.node_tree = group
    tree.links.new(texture.outputs["Color"], reroute.inputs[0])
    tree.links.new(reroute.outputs[0], group_node.inputs[0])
    tree.links.new(group_node.outputs[0], background.inputs["Color"])
    plain = tree.nodes.new("ShaderNodeBackground")  # a flat colour mixed in
    mix = tree.nodes.new("ShaderNodeMixShader")
    mix.inputs["Fac"].default_value = 0.25
    tree.links.new(plain.outputs[0], mix.inputs[1])
    tree.links.new(background.outputs[0], mix.inputs[2])
    tree.links.new(mix.outputs[0], tree.nodes["World Output"].inputs["Surface"])
    probe = find_world_probe(world)
    assert probe.texture == texture
    assert probe.strength == pytest.approx(2.0 * 0.25)  # the Mix factor weights the HDRI's branch
    light_path = tree.nodes.new("ShaderNodeLightPath")  # the "camera sees a plain colour" trick
    tree.links.new(light_path.outputs["Is Camera Ray"], mix.inputs["Fac"])
    assert find_world_probe(world).strength == pytest.approx(2.0)


def test_mapping_node_and_texture_mapping_compose_into_the_lookup(empty_file):
    world, texture, _ = environment_world(empty_file, generated_image("probe", GRADIENT))
    node_rotation, own_rotation = (0.3, -0.2, 1.1), (0.0, 0.5, 0.2)
    add_mapping(world, texture, rotation=node_rotation, scale=(2.0, 2.0, 2.0))
    texture.texture_mapping.rotation = own_rotation
    # Blender's own matrices: the texture's mapping applies after the Mapping node's
    expected = np.array(Euler(own_rotation, "XYZ").to_matrix()) @ (2.0 * np.array(Euler(node_rotation, "XYZ").to_matrix()))
    np.testing.assert_allclose(find_world_probe(world).lookup_matrix, expected, atol=1e-6)


def _no_world(scene):
    scene.world = None
    return None


def _world_without_nodes(scene):
    world = bpy.data.worlds.new("Bare")
    scene.world = world
    if bpy.app.version >= (5, 0, 0):  # worlds always have a tree in 5.x: empty it
        world.node_tree.nodes.clear()
    return world


def _background_only(scene):
    return new_world(scene)


def _sky_texture(scene):
    world = new_world(scene)
    sky = world.node_tree.nodes.new("ShaderNodeTexSky")
    world.node_tree.links.new(sky.outputs["Color"], world.node_tree.nodes["Background"].inputs["Color"])
    return world


def _texture_without_image(scene):
    world, texture, _ = environment_world(scene, generated_image("probe", GRADIENT))
    texture.image = None
    return world


def _mirror_ball(scene):
    world, texture, _ = environment_world(scene, generated_image("probe", GRADIENT))
    texture.projection = "MIRROR_BALL"
    return world


def _mapping_location(scene):
    world, texture, _ = environment_world(scene, generated_image("probe", GRADIENT))
    add_mapping(world, texture).inputs["Location"].default_value = (0.0, 0.0, 1.0)
    return world


def _mapping_without_vector(scene):
    world, texture, _ = environment_world(scene, generated_image("probe", GRADIENT))
    mapping = add_mapping(world, texture)
    world.node_tree.links.remove(mapping.inputs["Vector"].links[0])
    return world


def _driven_strength(scene):
    world, _, background = environment_world(scene, generated_image("probe", GRADIENT))
    noise = world.node_tree.nodes.new("ShaderNodeTexNoise")
    world.node_tree.links.new(noise.outputs["Fac"], background.inputs["Strength"])
    return world


@pytest.mark.parametrize("make_world, message", [
    (_no_world, "has no world"),
    (_world_without_nodes, "does not use nodes" if bpy.app.version < (5, 0, 0) else "no active World Output"),
    (_background_only, "no Environment Texture feeding a Background.*fixed value"),
    (_sky_texture, "Sky Texture"),
    (_texture_without_image, "has no image"),
    (_mirror_ball, "Mirror Ball projection"),
    (_mapping_location, "non-zero Location"),
    (_mapping_without_vector, "nothing connected to its Vector"),
    (_driven_strength, "Strength is driven by"),
])
def test_worlds_that_cannot_become_lights_are_explained(empty_file, make_world, message):
    world = make_world(empty_file)
    with pytest.raises(ProbeError, match=message):
        find_world_probe(world)


def test_exr_through_openexr_matches_blenders_own_pixels(tmp_path):
    rgb = np.random.default_rng(1).random((16, 32, 3), dtype=np.float32) * 10.0
    rgb[0, :] = 100.0  # a bright top row: a row flip would be obvious
    image = bpy.data.images.load(write_exr(tmp_path / "probe.exr", rgb))
    through_openexr = read_probe_pixels(image)
    assert through_openexr.reader == "OpenEXR"
    image.pack()
    through_blender = read_probe_pixels(image)
    assert through_blender.reader == "image.pixels" and through_blender.source_path == "packed:probe.exr"
    np.testing.assert_allclose(through_openexr.radiance, rgb, rtol=1e-6)
    np.testing.assert_allclose(through_blender.radiance, rgb, rtol=1e-6)


def test_exr_is_read_by_blender_where_openexr_does_not_load(tmp_path, monkeypatch):
    rgb = np.random.default_rng(2).random((16, 32, 3), dtype=np.float32)
    image = bpy.data.images.load(write_exr(tmp_path / "probe.exr", rgb))
    monkeypatch.setattr(world_probe, "_openexr_importable", lambda: False)
    pixels = read_probe_pixels(image)
    assert pixels.reader == "image.pixels" and pixels.source_path == str(tmp_path / "probe.exr")
    np.testing.assert_allclose(pixels.radiance, rgb, rtol=1e-6)


def test_8_bit_srgb_image_is_decoded_to_linear(tmp_path):
    encoded = np.arange(16 * 32 * 3).reshape(16, 32, 3) % 256
    write_png(tmp_path / "probe.png", encoded)
    image = bpy.data.images.load(str(tmp_path / "probe.png"))
    assert not image.is_float and image.colorspace_settings.name == "sRGB"
    np.testing.assert_allclose(read_probe_pixels(image).radiance, srgb_to_linear(encoded / 255.0), rtol=1e-5)


def test_unreadable_images_are_explained(tmp_path):
    missing = bpy.data.images.load(write_exr(tmp_path / "gone.exr", np.ones((8, 16, 3))))
    (tmp_path / "gone.exr").unlink()
    with pytest.raises(ProbeError, match="missing on disk"):
        read_probe_pixels(missing)
    (tmp_path / "corrupt.exr").write_bytes(b"\x76\x2f\x31\x01" + b"not really an EXR" * 8)
    with pytest.raises(ProbeError, match="cannot be read"):
        read_probe_pixels(bpy.data.images.load(str(tmp_path / "corrupt.exr")))
    square = bpy.data.images.load(write_exr(tmp_path / "square.exr", np.ones((16, 16, 3))))
    with pytest.raises(ProbeError, match="16x16.*twice as wide"):
        read_probe_pixels(square)
