"""The Blender glue of the runner, in this process: probe, rotation, settings, EXR output."""

import math
import os

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")

from addon.blender import scene_render  # noqa: E402

from tests.exr_files import write_exr  # noqa: E402

from .conftest import SCENE  # noqa: E402


@pytest.fixture
def course():
    yield scene_render.open_scene(SCENE)
    bpy.ops.wm.read_homefile(use_empty=True, use_factory_startup=True)


@pytest.fixture
def probe(tmp_path):
    return write_exr(tmp_path / "probe.exr", np.full((8, 16, 3), 0.25))


def test_the_course_scene_has_the_course_camera_and_an_empty_probe_slot(course):
    camera = course.camera
    assert tuple(camera.location) == pytest.approx((-2.0, 2.0, 2.0))
    assert math.degrees(camera.data.angle_y) == pytest.approx(30.0)
    assert (course.render.resolution_x, course.render.resolution_y) == (600, 333)
    looking = -camera.matrix_world.to_3x3().col[2]  # a camera looks along its -Z axis
    to_target = np.subtract((1.8, -0.15, 0.65), (-2.0, 2.0, 2.0))
    assert np.dot(np.array(looking), to_target / np.linalg.norm(to_target)) == pytest.approx(1.0, abs=1e-6)
    assert scene_render.environment_node(course.world).image is None  # the runner sets it
    assert not any(image.packed_file for image in bpy.data.images)


def test_a_probe_goes_into_the_world_through_the_mapping_rotation(course, probe):
    scene_render.set_probe(course, probe, (10.0, 0.0, 90.0))
    environment = scene_render.environment_node(course.world)
    assert os.path.samefile(bpy.path.abspath(environment.image.filepath), probe)
    mapping = environment.inputs["Vector"].links[0].from_node
    rotation = tuple(mapping.inputs["Rotation"].default_value)
    assert rotation == pytest.approx((math.radians(10), 0, math.radians(90)))


def test_a_world_without_a_mapping_node_gets_one(course, probe):
    tree = course.world.node_tree
    tree.nodes.remove(tree.nodes["Mapping"])
    scene_render.set_probe(course, probe, (0.0, 0.0, 45.0))
    mapping = scene_render.environment_node(course.world).inputs["Vector"].links[0].from_node
    assert mapping.bl_idname == "ShaderNodeMapping"
    assert mapping.inputs["Rotation"].default_value[2] == pytest.approx(math.radians(45))


def test_an_unreadable_probe_fails_the_render_instead_of_rendering_pink(course, tmp_path):
    broken = tmp_path / "broken.exr"
    broken.write_bytes(b"\x76\x2f\x31\x01 and then nothing")
    with pytest.raises(scene_render.RenderFailure, match="cannot read"):
        scene_render.set_probe(course, str(broken), (0.0, 0.0, 0.0))


def test_image_files_read_the_same_through_blender_as_through_openexr(tmp_path, monkeypatch):
    """Blender's own Python has no OpenEXR: Blender's loader then reads the probes and the renders back, with
    row 0 at the top and the linear values OpenEXR gives, and leaves no image behind."""
    from addon.blender import world_probe

    rgb = np.random.default_rng(5).random((16, 32, 3), dtype=np.float32) * 10.0
    rgb[0, :] = 100.0  # a bright top row: a row flip would be obvious
    path = write_exr(tmp_path / "probe.exr", rgb)
    images = len(bpy.data.images)
    through_openexr = scene_render.read_image_file(path)
    monkeypatch.setattr(world_probe, "_openexr_importable", lambda: False)
    through_blender = scene_render.read_image_file(path)
    assert through_openexr.shape == (16, 32, 3) and through_blender.shape == (16, 32, 4)  # Blender's is RGBA
    np.testing.assert_array_equal(through_openexr, rgb)
    np.testing.assert_allclose(through_blender[:, :, :3], rgb, rtol=1e-6)
    assert len(bpy.data.images) == images


def test_radiance_files_read_through_blender_as_openimageio_decodes_them(shared_probe):
    from addon.core.probe_file import read_radiance

    pytest.importorskip("OpenImageIO")
    path = shared_probe("probulator/uffizi.hdr")
    assert np.array_equal(scene_render.read_image_file(path)[:, :, :3], read_radiance(path))


def test_renders_are_repeatable_and_written_whole(course, probe, tmp_path):
    scene_render.set_probe(course, probe, (0.0, 0.0, 0.0))
    scene_render.configure_render(course, "CYCLES", 2, 3, seed=5)
    cycles = course.cycles
    assert (cycles.seed, cycles.samples) == (5, 2)
    assert not cycles.use_denoising and not cycles.use_adaptive_sampling
    assert scene_render.render_resolution(course) == [18, 9]
    path = tmp_path / "renders" / "a.exr"
    seconds = scene_render.render_exr(course, str(path))
    assert seconds > 0 and path.is_file()
    assert os.listdir(path.parent) == ["a.exr"]  # the temporary file was renamed, nothing else is left


def test_the_diffuse_override_gives_every_object_one_grey_lambertian(course):
    scene_render.make_materials_diffuse(course, 0.7)
    meshes = [obj for obj in course.objects if obj.type == "MESH"]
    assert len(meshes) == 5  # ground, car-paint body, chrome ball, tyre, block
    for obj in meshes:
        assert len(obj.data.materials) == 1
        tree = obj.data.materials[0].node_tree
        output = next(node for node in tree.nodes if node.type == "OUTPUT_MATERIAL")
        shader = output.inputs["Surface"].links[0].from_node
        assert shader.type == "BSDF_DIFFUSE" and tuple(shader.inputs["Color"].default_value) == pytest.approx(
            (0.7, 0.7, 0.7, 1.0))


def test_the_diffuse_override_takes_the_mirror_out_of_the_chrome_ball(course, tmp_path):
    """A small bright patch of sky where the chrome ball's centre mirrors the camera's own direction:
    the mirror shows the patch (radiance 50, blurred over the pixel), a grey Lambertian only the light
    the patch, the dim sky (0.05) and the ground give it. World-lit renders at 10 %, the ball's centre."""
    from bpy_extras.object_utils import world_to_camera_view
    from mathutils import Vector

    from addon.core.sphere import direction_to_pixel

    ball, camera = np.array((1.05, 0.55, 0.25)), np.array(course.camera.location)
    towards_camera = (camera - ball) / np.linalg.norm(camera - ball)
    x, y = direction_to_pixel(towards_camera, 32, 16)
    sky = np.full((16, 32, 3), 0.05, np.float32)
    sky[int(y) - 1:int(y) + 2, int(x) - 1:int(x) + 2] = 50.0
    scene_render.set_probe(course, write_exr(tmp_path / "sky.exr", sky), (0.0, 0.0, 0.0))
    scene_render.configure_render(course, "CYCLES", 16, 10)
    width, height = scene_render.render_resolution(course)
    u, v, _ = world_to_camera_view(course, course.camera, Vector(ball))
    row, column = int((1.0 - v) * height), int(u * width)
    mirrored = read_render(course, tmp_path / "scene.exr")[row, column].mean()
    scene_render.make_materials_diffuse(course, 0.7)
    diffuse = read_render(course, tmp_path / "diffuse.exr")[row, column].mean()
    assert mirrored > 3 * diffuse, (mirrored, diffuse)  # measured 20.2 against 3.7


def read_render(scene, path):
    from addon.core.probe_file import read_exr

    scene_render.render_exr(scene, str(path))
    return read_exr(str(path))[:, :, :3]
