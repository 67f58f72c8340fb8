"""Following a world's node tree to its HDRI, and reading the HDRI's pixels."""

import bpy
import numpy as np
import pytest
from mathutils import Euler

from addon.blender import world_probe
from addon.blender.world_probe import find_world_probe, read_world_image
from addon.core.png import write_png
from addon.core.probe import ProbeError
from addon.core.srgb import srgb_to_linear

from addon.blender.world_visibility import hide_world_lighting
from tests.core.test_rgbe import write_radiance
from tests.exr_files import write_exr

from .worlds import add_environment_background, add_mapping, environment_world, generated_image, join_shaders, new_world

GRADIENT = np.linspace(0.0, 1.0, 16 * 32 * 3, dtype=np.float32).reshape(16, 32, 3)


def test_plain_environment_world(empty_file):
    world, texture, _ = environment_world(empty_file, generated_image("probe", GRADIENT), strength=2.5)
    probe = find_world_probe(world)
    [hdri] = probe.hdris
    assert hdri.texture == texture and hdri.image == texture.image
    assert hdri.strength == pytest.approx(2.5)
    np.testing.assert_array_equal(hdri.lookup_matrix, np.eye(3))
    assert probe.constant_rgb == (0.0, 0.0, 0.0) and probe.branches == ()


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
    plain.inputs["Color"].default_value = (0.2, 0.4, 0.6, 1.0)
    plain.inputs["Strength"].default_value = 3.0
    mix = tree.nodes.new("ShaderNodeMixShader")
    mix.inputs["Fac"].default_value = 0.25
    tree.links.new(background.outputs[0], mix.inputs[1])
    tree.links.new(plain.outputs[0], mix.inputs[2])
    tree.links.new(mix.outputs[0], tree.nodes["World Output"].inputs["Surface"])
    probe = find_world_probe(world)
    [hdri] = probe.hdris
    assert hdri.texture == texture
    assert hdri.strength == pytest.approx(2.0 * 0.75)  # the Mix factor weights the HDRI's branch
    np.testing.assert_allclose(probe.constant_rgb, 0.25 * 3.0 * np.array([0.2, 0.4, 0.6]), rtol=1e-6)
    assert probe.branches == ()


def test_mapping_node_and_texture_mapping_compose_into_the_lookup(empty_file):
    world, texture, _ = environment_world(empty_file, generated_image("probe", GRADIENT))
    node_rotation, own_rotation = (0.3, -0.2, 1.1), (0.0, 0.5, 0.2)
    add_mapping(world, texture, rotation=node_rotation, scale=(2.0, 2.0, 2.0))
    texture.texture_mapping.rotation = own_rotation
    # Blender's own matrices: the texture's mapping applies after the Mapping node's
    node, own = (np.array(Euler(rotation, "XYZ").to_matrix()) for rotation in (node_rotation, own_rotation))
    expected = own @ (2.0 * node)
    np.testing.assert_allclose(find_world_probe(world).hdris[0].lookup_matrix, expected, atol=1e-6)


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


def _texture_coordinate_object(scene):
    world, texture, _ = environment_world(scene, generated_image("probe", GRADIENT))
    mapping = add_mapping(world, texture)
    coordinates = mapping.inputs["Vector"].links[0].from_node
    world.node_tree.links.new(coordinates.outputs["Object"], mapping.inputs["Vector"])
    coordinates.object = bpy.data.objects.new("Turntable", None)
    return world


def _nan_strength(scene):
    return environment_world(scene, generated_image("probe", GRADIENT), strength=float("nan"))[0]


def _nan_mapping_rotation(scene):
    world, texture, _ = environment_world(scene, generated_image("probe", GRADIENT))
    add_mapping(world, texture, rotation=(float("nan"), 0.0, 0.0))
    return world


def _nan_texture_mapping_scale(scene):
    world, texture, _ = environment_world(scene, generated_image("probe", GRADIENT))
    texture.texture_mapping.scale = (1.0, float("nan"), 1.0)  # Blender clamps an infinity to 3.4e38
    return world


def _two_hdris(scene):
    world, _, background = environment_world(scene, generated_image("first", GRADIENT))
    _, other = add_environment_background(world, generated_image("second", GRADIENT))
    return world, background, join_shaders(world, background, other), other


def _nan_mix_factor(scene):
    world, _, mix, _ = _two_hdris(scene)
    mix.inputs["Fac"].default_value = float("nan")
    return world


def _factor_from(node_type, output):
    """A maker of two HDRIs whose Mix factor comes from ``output`` of a new ``node_type`` node."""
    def make(scene):
        world, _, mix, _ = _two_hdris(scene)
        driver = world.node_tree.nodes.new(node_type)
        world.node_tree.links.new(driver.outputs[output], mix.inputs["Fac"])
        return world
    return make


def _sky_in_a_mix(scene):
    world, _, _, other = _two_hdris(scene)
    sky = world.node_tree.nodes.new("ShaderNodeTexSky")
    world.node_tree.links.new(sky.outputs["Color"], other.inputs["Color"])
    return world


def _emission_in_a_mix(scene):
    world, _, mix, _ = _two_hdris(scene)
    emission = world.node_tree.nodes.new("ShaderNodeEmission")
    world.node_tree.links.new(emission.outputs[0], mix.inputs[2])
    return world


def _negative_strength(scene):
    return environment_world(scene, generated_image("probe", GRADIENT), strength=-1.0)[0]


def _camera_branch_only_has_the_hdri(scene):
    world, _, mix, other = _two_hdris(scene)
    plain = world.node_tree.nodes.new("ShaderNodeBackground")
    world.node_tree.links.new(plain.outputs[0], mix.inputs[1])  # what lights: a flat colour
    light_path = world.node_tree.nodes.new("ShaderNodeLightPath")
    world.node_tree.links.new(light_path.outputs["Is Camera Ray"], mix.inputs["Fac"])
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
    (_texture_coordinate_object, "with object 'Turntable' set.*clear the node's Object field"),
    (_nan_strength, "Background 'Background' Strength is nan: only finite numbers"),
    (_nan_mapping_rotation, "Mapping 'Mapping' Rotation is \\(nan, 0.0, 0.0\\): only finite numbers"),
    (_nan_texture_mapping_scale, "texture mapping: Scale \\(1, nan, 1\\) is not a finite number"),
    (_nan_mix_factor, "Mix Shader 'Mix Shader' Fac is nan"),
    (_factor_from("ShaderNodeTexNoise", "Fac"), "Mix Shader 'Mix Shader' Fac is driven by 'Noise Texture'"),
    (_factor_from("ShaderNodeLightPath", "Ray Length"), "Light Path 'Light Path' Ray Length, which changes from ray"),
    (_sky_in_a_mix, "Background 'Background.001' gets its color from 'Sky Texture'"),
    (_emission_in_a_mix, "'Emission' \\(Emission\\) feeds the world's shader"),
    (_negative_strength, "Strength -1: negative light"),
    (_camera_branch_only_has_the_hdri,
     "no Environment Texture feeding a Background \\(lighting follows Mix Shader 'Mix Shader': its first Shader"),
])
def test_worlds_that_cannot_become_lights_are_explained(empty_file, make_world, message):
    world = make_world(empty_file)
    with pytest.raises(ProbeError, match=message):
        find_world_probe(world)


def test_the_unsupported_coordinate_message_does_not_offer_what_it_refuses(empty_file):
    with pytest.raises(ProbeError) as refused:
        find_world_probe(_texture_coordinate_object(empty_file))
    assert "Generated/Object" not in str(refused.value)


def _split(world, mix, output="Is Camera Ray", operation=None):
    """Drive ``mix``'s factor by a Light Path output, through a Math node of it when ``operation`` is given."""
    tree = world.node_tree
    light_path = tree.nodes.new("ShaderNodeLightPath")
    factor = light_path.outputs[output]
    if operation is not None:
        math_node = tree.nodes.new("ShaderNodeMath")
        math_node.operation, first, second = operation
        math_node.inputs[0].default_value, math_node.inputs[1].default_value = first or 0.0, second or 0.0
        tree.links.new(factor, math_node.inputs[1 if first is not None else 0])
        if operation[0] == "MAXIMUM":
            tree.links.new(light_path.outputs["Is Glossy Ray"], math_node.inputs[1])
        factor = math_node.outputs[0]
    tree.links.new(factor, mix.inputs["Fac"])


@pytest.mark.parametrize("output, operation, lit_by", [
    ("Is Camera Ray", None, "first"),  # the camera sees the second HDRI, lighting comes from the first
    ("Is Diffuse Ray", None, "second"),
    ("Is Glossy Ray", None, "first"),
    ("Is Reflection Ray", None, "second"),
    ("Is Camera Ray", ("SUBTRACT", 1.0, None), "second"),  # 1 - Is Camera Ray
    ("Is Camera Ray", ("MAXIMUM", None, None), "first"),  # max(camera, glossy), as Keep Glossy builds it
    ("Is Diffuse Ray", ("MULTIPLY", None, 0.25), "both"),
])
def test_a_light_path_split_follows_the_branch_diffuse_rays_take(empty_file, output, operation, lit_by):
    world, first, mix, second = _two_hdris(empty_file)
    first.inputs["Strength"].default_value, second.inputs["Strength"].default_value = 2.0, 3.0
    _split(world, mix, output, operation)
    probe = find_world_probe(world)
    strengths = {hdri.image.name: hdri.strength for hdri in probe.hdris}
    expected = {"first": {"first": 2.0}, "second": {"second": 3.0}, "both": {"first": 1.5, "second": 0.75}}[lit_by]
    assert strengths == pytest.approx(expected)
    which = {"first": "its first Shader", "second": "its second Shader",
             "both": "0.75 of its first and 0.25 of its second Shader"}[lit_by]
    assert probe.branches == (f"Mix Shader 'Mix Shader': {which} for diffuse rays",)


def test_mixed_and_added_hdris_keep_their_own_weights_and_mappings(empty_file):
    world, first, mix, second = _two_hdris(empty_file)
    mix.inputs["Fac"].default_value = 0.3
    first.inputs["Strength"].default_value = 2.0
    second_texture = second.inputs["Color"].links[0].from_node
    add_mapping(world, second_texture, rotation=(0.0, 0.0, 0.5))
    third_texture, third = add_environment_background(world, generated_image("third", GRADIENT), strength=4.0)
    third_texture.interpolation = "Closest"
    add = join_shaders(world, mix, third, "ShaderNodeAddShader")
    plain = world.node_tree.nodes.new("ShaderNodeBackground")
    plain.inputs["Color"].default_value = (0.5, 0.25, 1.0, 1.0)  # overridden by the RGB node below
    rgb = world.node_tree.nodes.new("ShaderNodeRGB")
    rgb.outputs[0].default_value = (0.1, 0.2, 0.3, 1.0)
    world.node_tree.links.new(rgb.outputs[0], plain.inputs["Color"])
    top = join_shaders(world, add, plain, "ShaderNodeAddShader")
    assert top.outputs[0].links[0].to_node.name == "World Output"
    probe = find_world_probe(world)
    assert [(h.image.name, h.strength, h.texture.interpolation) for h in probe.hdris] == [
        ("first", pytest.approx(1.4), "Linear"), ("second", pytest.approx(0.3), "Linear"),
        ("third", pytest.approx(4.0), "Closest")]
    np.testing.assert_allclose(probe.hdris[1].lookup_matrix, np.array(Euler((0.0, 0.0, 0.5), "XYZ").to_matrix()),
                               atol=1e-6)
    np.testing.assert_array_equal(probe.hdris[0].lookup_matrix, np.eye(3))
    np.testing.assert_allclose(probe.constant_rgb, (0.1, 0.2, 0.3), rtol=1e-6)


def test_the_hide_world_mix_is_looked_through(empty_file):
    world, first, mix, _ = _two_hdris(empty_file)
    _split(world, mix)
    before = find_world_probe(world)
    for keep_glossy in (False, True):
        hide_world_lighting(world, keep_glossy=keep_glossy)
        after = find_world_probe(world)
        assert [(h.image, h.strength) for h in after.hdris] == [(h.image, h.strength) for h in before.hdris]
        assert after.branches == before.branches


def test_exr_through_openexr_matches_blenders_own_pixels(tmp_path):
    rgb = np.random.default_rng(1).random((16, 32, 3), dtype=np.float32) * 10.0
    rgb[0, :] = 100.0  # a bright top row: a row flip would be obvious
    image = bpy.data.images.load(write_exr(tmp_path / "probe.exr", rgb))
    through_openexr = read_world_image(image)
    assert through_openexr.reader == "OpenEXR"
    image.pack()
    through_blender = read_world_image(image)
    assert through_blender.reader == "image.pixels" and through_blender.source_path == "packed:probe.exr"
    np.testing.assert_allclose(through_openexr.radiance, rgb, rtol=1e-6)
    np.testing.assert_allclose(through_blender.radiance, rgb, rtol=1e-6)


def test_exr_whose_pixels_blender_holds_is_copied_from_them(tmp_path):
    rgb = np.random.default_rng(3).random((16, 32, 3), dtype=np.float32).astype(np.float16)
    path = write_exr(tmp_path / "probe.exr", rgb)
    image = bpy.data.images.load(path)
    from_file = read_world_image(image)
    image.pixels[0]  # Blender loads the pixels, as a viewport showing the world does
    assert image.has_data
    held = read_world_image(image)
    assert (from_file.reader, held.reader) == ("OpenEXR", "image.pixels") and held.source_path == path
    assert np.array_equal(held.radiance, from_file.radiance)
    assert np.array_equal(held.radiance, rgb.astype(np.float32))


def test_exr_is_read_by_blender_where_openexr_does_not_load(tmp_path, monkeypatch):
    rgb = np.random.default_rng(2).random((16, 32, 3), dtype=np.float32)
    image = bpy.data.images.load(write_exr(tmp_path / "probe.exr", rgb))
    monkeypatch.setattr(world_probe, "_openexr_importable", lambda: False)
    pixels = read_world_image(image)
    assert pixels.reader == "image.pixels" and pixels.source_path == str(tmp_path / "probe.exr")
    np.testing.assert_allclose(pixels.radiance, rgb, rtol=1e-6)


def test_8_bit_srgb_image_is_decoded_to_linear(tmp_path):
    encoded = np.arange(16 * 32 * 3).reshape(16, 32, 3) % 256
    write_png(tmp_path / "probe.png", encoded)
    image = bpy.data.images.load(str(tmp_path / "probe.png"))
    assert not image.is_float and image.colorspace_settings.name == "sRGB"
    np.testing.assert_allclose(read_world_image(image).radiance, srgb_to_linear(encoded / 255.0), rtol=1e-5)


def test_unreadable_images_are_explained(tmp_path):
    missing = bpy.data.images.load(write_exr(tmp_path / "gone.exr", np.ones((8, 16, 3))))
    (tmp_path / "gone.exr").unlink()
    with pytest.raises(ProbeError, match="missing on disk"):
        read_world_image(missing)
    (tmp_path / "corrupt.exr").write_bytes(b"\x76\x2f\x31\x01" + b"not really an EXR" * 8)
    with pytest.raises(ProbeError, match="cannot be read"):
        read_world_image(bpy.data.images.load(str(tmp_path / "corrupt.exr")))
    square = bpy.data.images.load(write_exr(tmp_path / "square.exr", np.ones((16, 16, 3))))
    with pytest.raises(ProbeError, match="16x16.*twice as wide"):
        read_world_image(square)


def test_lookup_stages_say_where_each_rotation_is_stored(empty_file):
    world, texture, background = environment_world(empty_file, generated_image("probe", GRADIENT), strength=1.5)
    mapping = add_mapping(world, texture, rotation=(0.3, -0.2, 1.1))
    value = world.node_tree.nodes.new("ShaderNodeValue")
    value.outputs[0].default_value = 0.4
    world.node_tree.links.new(value.outputs[0], mapping.inputs["Scale"])  # a Value node gives all three axes
    probe = find_world_probe(world).hdris[0]
    assert [stage.node for stage in probe.stages] == [texture, mapping]
    assert probe.stages[1].scale == pytest.approx((0.4, 0.4, 0.4))
    np.testing.assert_allclose(probe.stages[0].matrix @ probe.stages[1].matrix, probe.lookup_matrix)
    assert probe.direction_input == mapping.inputs["Vector"]
    holders = probe.stages[1].rotation_holders
    assert [(h.struct, h.path, h.index) for h in holders] == [(mapping.inputs["Rotation"], "default_value", i)
                                                              for i in range(3)]
    assert [h.index for h in probe.stages[0].rotation_holders] == [0, 1, 2]
    assert probe.stages[0].rotation_holders[0].path == "texture_mapping.rotation"
    assert probe.strength_holder.struct == background.inputs["Strength"] and probe.strength == pytest.approx(1.5)


@pytest.mark.parametrize("orientation, columns", [(b"-Y", b"+X"), (b"+Y", b"+X"), (b"-Y", b"-X"), (b"+Y", b"-X")])
def test_hdr_through_the_core_matches_blenders_own_pixels(tmp_path, orientation, columns):
    rgbe = np.random.default_rng(5).integers(0, 256, (16, 32, 4), dtype=np.uint8)
    rgbe[..., 3] = np.random.default_rng(6).integers(120, 140, (16, 32))  # radiance from 2^-16 to 2^3
    image = bpy.data.images.load(str(write_radiance(tmp_path / "probe.hdr", rgbe, orientation, columns)))
    from_file = read_world_image(image)
    image.pixels.foreach_get(np.empty(16 * 32 * 4, np.float32))  # Blender loads the pixels
    held = read_world_image(image)
    # Blender shows a .hdr as stored, whatever its resolution line says: only those stored top row
    # first and left column first are read by the core
    core = (orientation, columns) == (b"-Y", b"+X")
    assert (from_file.reader, held.reader) == ("Radiance .hdr (core)" if core else "image.pixels", "image.pixels")
    assert np.array_equal(from_file.radiance, held.radiance)
