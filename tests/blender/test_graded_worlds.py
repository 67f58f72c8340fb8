"""HDRIs through colour nodes: every node the add-on evaluates on the pixels, against Cycles' own
render of the graded world (tests/blender/world_bake.py: Closest interpolation, the bake at the
image's size, so each baked pixel is one texel through Cycles' own node kernels)."""

import json

import bpy
import numpy as np
import pytest

from addon.blender.lamps import constellation_document
from addon.blender.rig import rig_status
from addon.blender.world_probe import NotAnHdriChain, find_world_probe
from addon.core.color_nodes import BLENDS, apply_grading

from .world_bake import bake_world
from .worlds import environment_world, generated_image, join_shaders

WIDTH, HEIGHT = 64, 32
COUNT = 8


def probe_rgb(seed=5):
    """Colours of every hue from black to 3, some channels exactly 0 or 1."""
    rgb = np.random.default_rng(seed).uniform(0.0, 3.0, (HEIGHT, WIDTH, 3)).astype(np.float32)
    rgb[::7, ::5, 1] = 0.0
    rgb[3::9, ::3] = 1.0
    rgb[10, 10] = 0.0
    return rgb


def graded_world(scene, build, rgb=None):
    """An Environment Texture (Closest) -> ``build(tree, colour output)`` -> Background world; the image's rgb."""
    rgb = probe_rgb() if rgb is None else rgb
    world, texture, background = environment_world(scene, generated_image("probe", rgb))
    texture.interpolation = "Closest"
    tree = world.node_tree
    tree.links.new(build(tree, texture.outputs["Color"]), background.inputs["Color"])
    return world, rgb


def node(tree, idname, colour, colour_input, **settings):
    """A new node fed ``colour`` at ``colour_input``, with ``settings`` (input identifiers or properties)."""
    new = tree.nodes.new(idname)
    for name, value in settings.items():
        if hasattr(new, name) and name not in new.inputs:
            setattr(new, name, value)
        else:
            socket = next(s for s in new.inputs if s.identifier == name)
            socket.default_value = value
    tree.links.new(colour, next(s for s in new.inputs if s.identifier == colour_input))
    return new


def output(new, identifier=None):
    return next(s for s in new.outputs if s.identifier == identifier) if identifier else new.outputs[0]


def single(idname, colour_input="Color", result=None, **settings):
    return lambda tree, colour: output(node(tree, idname, colour, colour_input, **settings), result)


def mix(blend, image_input="A_Color", **settings):
    other = "B_Color" if image_input == "A_Color" else "A_Color"
    fixed = {other: (0.3, 0.8, 1.5, 1.0), "Factor_Float": 0.6, **settings}
    return single("ShaderNodeMix", image_input, "Result_Color", data_type="RGBA", blend_type=blend, **fixed)


def curves(extend):
    def build(tree, colour):
        new = node(tree, "ShaderNodeRGBCurve", colour, "Color", Fac=0.8)
        mapping = new.mapping
        mapping.extend = extend
        mapping.curves[3].points.new(0.4, 0.7)
        mapping.curves[0].points.new(0.3, 0.1)
        mapping.curves[2].points[1].location = (0.9, 0.6)
        mapping.update()
        return output(new)
    return build


def chain(tree, colour):
    """Curves -> Hue/Saturation/Value -> Gamma from a Value node -> Mix multiply, the usual grade."""
    colour = curves("EXTRAPOLATED")(tree, colour)
    colour = single("ShaderNodeHueSaturation", Hue=0.45, Saturation=1.3, Value=0.9)(tree, colour)
    gamma = node(tree, "ShaderNodeGamma", colour, "Color")
    value = tree.nodes.new("ShaderNodeValue")
    value.outputs[0].default_value = 1.3
    tree.links.new(value.outputs[0], gamma.inputs["Gamma"])
    return mix("MULTIPLY", Factor_Float=1.0)(tree, output(gamma))


def math_of_vector(tree, colour):
    """Vector Math's result reaching a Math node: the vector's average, not its luminance."""
    vector = single("ShaderNodeVectorMath", "Vector", "Vector", operation="MULTIPLY",
                    Vector_001=(0.5, 2.0, 1.0))(tree, colour)
    return single("ShaderNodeMath", "Value", operation="MULTIPLY", Value_001=0.7)(tree, vector)


GRADINGS = {
    "hue/saturation/value": single("ShaderNodeHueSaturation", Hue=0.3, Saturation=1.4, Value=0.8, Fac=0.9),
    "hsv grey": single("ShaderNodeHueSaturation", Hue=0.5, Saturation=0.0, Value=2.0),
    "brightness/contrast": single("ShaderNodeBrightContrast", Bright=0.2, Contrast=0.5),
    "gamma": single("ShaderNodeGamma", Gamma=2.2),
    "gamma below 1": single("ShaderNodeGamma", Gamma=0.45),
    "invert": single("ShaderNodeInvert", Fac=0.3),
    "rgb curves extrapolated": curves("EXTRAPOLATED"),
    "rgb curves horizontal": curves("HORIZONTAL"),
    **{f"mix {blend.lower()}": mix(blend) for blend in BLENDS},
    "mix multiply, image as B": mix("MULTIPLY", "B_Color"),
    "mix subtract, image as B": mix("SUBTRACT", "B_Color", Factor_Float=1.0),
    "mix add, clamped result": mix("ADD", clamp_result=True),
    "mix, factor unclamped": mix("MIX", Factor_Float=1.5, clamp_factor=False),
    "legacy mixrgb multiply": single("ShaderNodeMixRGB", "Color1", blend_type="MULTIPLY", Fac=0.7,
                                     Color2=(0.3, 0.8, 1.5, 1.0)),
    "legacy mixrgb screen clamped": single("ShaderNodeMixRGB", "Color2", blend_type="SCREEN", Fac=1.3, use_clamp=True,
                                           Color1=(0.3, 0.8, 0.5, 1.0)),
    "legacy mixrgb, alpha of a colour 0.25": single("ShaderNodeMixRGB", "Color1", blend_type="MIX", Fac=0.7,
                                                    use_alpha=True, Color2=(0.3, 0.8, 1.5, 0.25)),
    "vector math multiply": single("ShaderNodeVectorMath", "Vector", "Vector", operation="MULTIPLY",
                                   Vector_001=(0.5, 2.0, 1.0)),
    "vector math scale": single("ShaderNodeVectorMath", "Vector", "Vector", operation="SCALE", Scale=1.7),
    "vector math divide, image second": single("ShaderNodeVectorMath", "Vector_001", "Vector", operation="DIVIDE",
                                               Vector=(1.0, 2.0, 0.5)),
    "vector math minimum": single("ShaderNodeVectorMath", "Vector", "Vector", operation="MINIMUM",
                                  Vector_001=(1.0, 2.0, 0.5)),
    "math multiply (luminance)": single("ShaderNodeMath", "Value", operation="MULTIPLY", Value_001=2.0),
    "math power, clamped": single("ShaderNodeMath", "Value", operation="POWER", Value_001=0.5, use_clamp=True),
    "math subtract, image second": single("ShaderNodeMath", "Value_001", operation="SUBTRACT", Value=3.0),
    "math of a vector": math_of_vector,
    "a grading chain": chain,
}


@pytest.mark.parametrize("name", GRADINGS)
def test_grading_on_the_pixels_is_what_cycles_renders(empty_file, tmp_path, name):
    world, rgb = graded_world(empty_file, GRADINGS[name])
    hdri, = find_world_probe(world).hdris
    assert hdri.grading, "the colour nodes were not followed"
    expected = bake_world(empty_file, str(tmp_path), WIDTH, HEIGHT)
    np.testing.assert_allclose(apply_grading(rgb, hdri.grading), expected, rtol=2e-6, atol=2e-6)


def test_create_lights_lights_with_the_graded_pixels(empty_file, tmp_path):
    """The graded world gives the lamps of a plain world of Cycles' render of it, and says how."""
    world, _ = graded_world(empty_file, GRADINGS["a grading chain"])
    baked = bake_world(empty_file, str(tmp_path), WIDTH, HEIGHT)
    assert bpy.ops.world.median_cut_lights(count=COUNT) == {"FINISHED"}
    graded = constellation_document(empty_file)
    bpy.ops.wm.read_homefile(use_empty=True, use_factory_startup=True)
    environment_world(bpy.context.scene, generated_image("baked", baked))
    bpy.ops.world.median_cut_lights(count=COUNT)
    plain = constellation_document(bpy.context.scene)
    for made, reference in zip(graded["lights"], plain["lights"]):
        np.testing.assert_allclose(made["direction"], reference["direction"], atol=1e-6)
        np.testing.assert_allclose(made["rgb"], reference["rgb"], rtol=1e-5)
    assert [step["node"] for step in graded["blender"]["grading"]] == [
        "RGB Curves", "Hue/Saturation/Value", "Gamma", "Mix"]
    assert graded["blender"]["grading"][2] == {"node": "Gamma", "kind": "gamma", "gamma": pytest.approx(1.3)}
    assert "grading" not in plain["blender"]
    json.dumps(graded)


def test_a_grading_that_makes_light_negative_is_refused(empty_file):
    world, _ = graded_world(empty_file, single("ShaderNodeInvert", Fac=1.0))
    next(new for new in world.node_tree.nodes if new.type == "INVERT").name = "Invert"
    with pytest.raises(RuntimeError, match=r"Image 'probe' through 'Invert': the colour nodes make \d+ of 2048 "
                                           r"pixels negative"):
        bpy.ops.world.median_cut_lights(count=COUNT)
    assert "Median Cut Lights" not in bpy.data.collections


def test_a_setting_driven_by_a_texture_needs_a_bake(empty_file):
    def noisy_gamma(tree, colour):
        gamma = node(tree, "ShaderNodeGamma", colour, "Color")
        noise = tree.nodes.new("ShaderNodeTexNoise")
        tree.links.new(noise.outputs["Fac"], gamma.inputs["Gamma"])
        return output(gamma)

    world, _ = graded_world(empty_file, noisy_gamma)
    with pytest.raises(NotAnHdriChain, match=r"^Gamma 'Gamma' Gamma is driven by 'Noise Texture'") as error:
        find_world_probe(world)
    assert error.value.node.type == "TEX_NOISE"


def test_two_textures_mixed_need_a_bake(empty_file):
    def two_images(tree, colour):
        other = tree.nodes.new("ShaderNodeTexEnvironment")
        new = node(tree, "ShaderNodeMix", colour, "A_Color", data_type="RGBA")
        tree.links.new(other.outputs["Color"], next(s for s in new.inputs if s.identifier == "B_Color"))
        return output(new, "Result_Color")

    world, _ = graded_world(empty_file, two_images)
    with pytest.raises(NotAnHdriChain, match="^Mix 'Mix' combines two driven inputs") as error:
        find_world_probe(world)
    assert error.value.node.type == "MIX"


def test_a_graded_fixed_colour_is_a_uniform_colour(empty_file):
    world, _ = graded_world(empty_file, GRADINGS["brightness/contrast"])
    tree = world.node_tree
    second = tree.nodes.new("ShaderNodeBackground")
    second.inputs["Strength"].default_value = 0.5
    gamma = tree.nodes.new("ShaderNodeGamma")
    gamma.inputs["Gamma"].default_value = 2.0
    gamma.inputs["Color"].default_value = (2.0, 0.5, 1.0, 1.0)
    tree.links.new(gamma.outputs[0], second.inputs["Color"])
    join_shaders(world, tree.nodes["Background"], second, "ShaderNodeAddShader")
    probe = find_world_probe(world)
    assert probe.constant_rgb == pytest.approx((0.5 * 4.0, 0.5 * 0.25, 0.5 * 1.0))
    assert len(probe.hdris) == 1 and len(probe.hdris[0].grading) == 1


def test_the_rig_follows_a_graded_hdri_until_its_grading_changes(empty_file):
    world, _ = graded_world(empty_file, GRADINGS["hue/saturation/value"])
    bpy.ops.world.median_cut_lights(count=COUNT)
    assert rig_status(empty_file).problem == ""
    saturation = world.node_tree.nodes["Hue/Saturation/Value"].inputs["Saturation"]
    saturation.default_value = 1.0
    assert rig_status(empty_file).problem == ("The colour nodes between Image 'probe' and its Background have "
                                              "changed since these lights were made")
    bpy.ops.world.median_cut_lights_update()
    assert rig_status(empty_file).problem == ""
    hsv = world.node_tree.nodes["Hue/Saturation/Value"]
    curve = world.node_tree.nodes.new("ShaderNodeRGBCurve")
    world.node_tree.links.new(hsv.outputs[0], curve.inputs["Color"])
    world.node_tree.links.new(curve.outputs[0], world.node_tree.nodes["Background"].inputs["Color"])
    assert "colour nodes" in rig_status(empty_file).problem  # an identity curve is still another grading
    world.node_tree.nodes.remove(curve)
    world.node_tree.links.new(hsv.outputs[0], world.node_tree.nodes["Background"].inputs["Color"])
    assert rig_status(empty_file).problem == ""


def test_the_irradiance_error_is_measured_on_the_graded_pixels(empty_file):
    """The irradiance cache tells gradings apart: a run on Gamma 1 after one on Gamma 2.2 of the same
    image gives the error of the plain image, not the cached one of the other grading."""
    world, rgb = graded_world(empty_file, GRADINGS["gamma"])
    gamma = world.node_tree.nodes["Gamma"].inputs["Gamma"]
    bpy.ops.world.median_cut_lights(count=COUNT)
    squared = constellation_document(empty_file)["irradiance_error"]
    gamma.default_value = 1.0
    bpy.ops.world.median_cut_lights(count=COUNT)
    unit = constellation_document(empty_file)["irradiance_error"]
    bpy.ops.wm.read_homefile(use_empty=True, use_factory_startup=True)
    environment_world(bpy.context.scene, generated_image("plain", rgb))
    bpy.ops.world.median_cut_lights(count=COUNT)
    plain = constellation_document(bpy.context.scene)["irradiance_error"]
    assert unit == pytest.approx(plain, rel=1e-9) and squared["rms"] != pytest.approx(plain["rms"], rel=1e-3)


def test_the_rig_follows_a_graded_hdris_strength_and_rotation(empty_file):
    world, _ = graded_world(empty_file, GRADINGS["a grading chain"])
    bpy.ops.world.median_cut_lights(count=COUNT)
    lamps = [obj for obj in bpy.data.collections["Median Cut Lights"].objects if obj.type == "LIGHT"]
    energies = [lamp.data.energy for lamp in lamps]
    directions = [tuple(lamp.matrix_world.to_3x3().col[2]) for lamp in lamps]
    world.node_tree.nodes["Background"].inputs["Strength"].default_value = 2.5
    rig = bpy.data.objects["Median Cut Lights Rig"]
    rig["Rotation Offset"] = 0.5
    rig.update_tag()
    bpy.context.view_layer.update()
    np.testing.assert_allclose([lamp.data.energy for lamp in lamps], [2.5 * e for e in energies], rtol=1e-6)
    turned = [tuple(lamp.matrix_world.to_3x3().col[2]) for lamp in lamps]
    turn = np.array([[np.cos(0.5), -np.sin(0.5), 0.0], [np.sin(0.5), np.cos(0.5), 0.0], [0.0, 0.0, 1.0]])
    np.testing.assert_allclose(turned, np.asarray(directions) @ turn.T, atol=1e-6)
    assert rig_status(empty_file).problem == ""


def test_a_grading_factor_from_light_path_is_what_a_diffuse_ray_sees(empty_file):
    """A grade shown to the camera only (Mix factor Is Camera Ray): the lamps light with the image."""
    def camera_only(tree, colour):
        new = node(tree, "ShaderNodeMix", colour, "A_Color", data_type="RGBA", blend_type="MULTIPLY",
                   B_Color=(0.2, 0.2, 0.2, 1.0))
        light_path = tree.nodes.new("ShaderNodeLightPath")
        factor = next(s for s in new.inputs if s.identifier == "Factor_Float")
        tree.links.new(light_path.outputs["Is Camera Ray"], factor)
        return output(new, "Result_Color")

    world, rgb = graded_world(empty_file, camera_only)
    hdri, = find_world_probe(world).hdris
    assert hdri.grading[0].fac == 0.0
    np.testing.assert_array_equal(apply_grading(rgb, hdri.grading), rgb)
    tree = world.node_tree
    product = tree.nodes.new("ShaderNodeMath")
    product.operation = "MULTIPLY"
    tree.links.new(tree.nodes["Light Path"].outputs["Is Camera Ray"], product.inputs[0])
    tree.links.new(tree.nodes.new("ShaderNodeTexNoise").outputs["Fac"], product.inputs[1])
    tree.links.new(product.outputs[0], next(s for s in tree.nodes["Mix"].inputs if s.identifier == "Factor_Float"))
    with pytest.raises(NotAnHdriChain, match=r"^Mix 'Mix' Factor is driven by 'Math' \(Math\)"):
        find_world_probe(world)
