"""Worlds of .blend files (--world FILE.blend:WORLD) and physical skies (--sky) as the comparison's probes."""

import hashlib
import json
import math
import subprocess
import sys

import bpy
import numpy as np
import pytest

import addon
from addon.blender import scene_render
from addon.blender.lamps import constellation_document
from addon.comparison.model import (probe_file, probe_labels, probe_names, with_probe_file, world_in_blend,
                                    world_probe_name)
from addon.comparison.options import parse_options

from tests.exr_files import write_exr

from .conftest import COMPARE, REPO, SCENE
from .test_options import refused as refused_line


def refused(capsys, argv):
    """The one line of a refused command line, without its "compare: error: " prefix."""
    return refused_line(capsys, argv).removeprefix("compare: error: ")


@pytest.fixture
def worlds_blend(tmp_path):
    """A .blend holding three worlds: 'Grey' (a fixed colour), 'Ramp' (a gradient) and 'Window' (a colour by
    the camera's window coordinates, which no distant light reproduces)."""
    bpy.ops.wm.read_homefile(use_empty=True, use_factory_startup=True)
    grey = bpy.data.worlds.new("Grey")
    ramp = bpy.data.worlds.new("Ramp")
    window = bpy.data.worlds.new("Window")
    for world in (grey, ramp, window):
        if bpy.app.version < (5, 0, 0):
            world.use_nodes = True
    grey.node_tree.nodes["Background"].inputs["Color"].default_value = (0.5, 0.5, 0.5, 1.0)
    tree = ramp.node_tree
    gradient = tree.nodes.new("ShaderNodeTexGradient")
    tree.links.new(gradient.outputs["Color"], tree.nodes["Background"].inputs["Color"])
    tree = window.node_tree
    coordinates = tree.nodes.new("ShaderNodeTexCoord")
    tree.links.new(coordinates.outputs["Window"], tree.nodes["Background"].inputs["Color"])
    path = tmp_path / "worlds.blend"
    bpy.data.libraries.write(str(path), {grey, ramp, window}, fake_user=True)
    bpy.ops.wm.read_homefile(use_empty=True, use_factory_startup=True)
    return path


def test_a_world_probe_names_its_blend_file_and_world():
    assert world_in_blend("/a/b/scenes.blend:Sky") == ("/a/b/scenes.blend", "Sky")
    assert world_in_blend("/a/scenes.BLEND:Night: late") == ("/a/scenes.BLEND", "Night: late")
    assert world_in_blend("/a/probe.exr") is None and world_in_blend("/a/x.blend") is None
    assert world_probe_name("/a/s.blend", "Sky") == "/a/s.blend:Sky"
    assert probe_file("/a/s.blend:Sky") == "/a/s.blend" and probe_file("/a/p.hdr") == "/a/p.hdr"
    assert with_probe_file("/a/s.blend:Sky", "/cache/1f3") == "/cache/1f3:Sky"
    assert with_probe_file("/a/p.hdr", "/cache/1f3") == "/cache/1f3"


def test_world_probes_get_names_and_labels_that_tell_them_apart():
    probes = ["/p/forest.exr", "/x/scenes.blend:Sky", "/x/scenes.blend:Night", "/y/scenes.blend:Sky"]
    assert probe_names(probes) == {"/p/forest.exr": "forest.exr", "/x/scenes.blend:Sky": "x/scenes.blend:Sky",
                                   "/x/scenes.blend:Night": "scenes.blend:Night",
                                   "/y/scenes.blend:Sky": "y/scenes.blend:Sky"}
    labels = probe_labels(probes)
    assert labels["/x/scenes.blend:Night"] == "scenes-Night" and labels["/p/forest.exr"] == "p-forest"
    assert len({label.lower() for label in labels.values()}) == len(probes)
    assert labels["/x/scenes.blend:Sky"] == "x-scenes-Sky"


def test_worlds_are_checked_and_follow_the_hdris(worlds_blend, tmp_path, capsys):
    probe = write_exr(tmp_path / "probe.exr", np.ones((16, 32, 3)))
    options = parse_options(["--hdri", probe, "--world", f"{worlds_blend}:Ramp",
                             "--scene", SCENE, "--out", str(tmp_path / "out")])
    assert options.probes == [str(probe), f"{worlds_blend}:Ramp"]
    alone = parse_options(["--world", f"{worlds_blend}:Ramp", "--scene", SCENE, "--out", str(tmp_path / "out")])
    assert alone.hdri == [] and alone.probes == [f"{worlds_blend}:Ramp"]


@pytest.mark.parametrize("world, message", [
    ("{blend}:Sky", "--world: {blend} has no world 'Sky'; it has 'Grey', 'Ramp', 'Window'"),
    ("{blend}:Window", "--world: {blend}:Window: 'Texture Coordinate' (Texture Coordinate Window) depends on the "
                       "camera or the surface, which distant suns cannot reproduce; light the world without it"),
    ("{blend}", "--world: {blend} is not FILE.blend:WORLD (a .blend file, a colon and a world's name)"),
    ("{missing}:Grey", "--world: no such file: {missing}"),
])
def test_a_bad_world_is_refused_in_one_line(worlds_blend, tmp_path, capsys, world, message):
    fields = {"blend": worlds_blend, "missing": tmp_path / "missing.blend"}
    line = refused(capsys, ["--world", world.format(**fields), "--scene", SCENE, "--out", str(tmp_path / "out")])
    named = line.partition("; it has ")
    if named[1]:  # the .blend's worlds in any order
        line = named[0] + named[1] + ", ".join(sorted(named[2].split(", ")))
    assert line == message.format(**fields)


def test_a_world_given_twice_and_a_rotation_with_worlds_are_refused(worlds_blend, tmp_path, capsys):
    twice = refused(capsys, ["--world", f"{worlds_blend}:Ramp", f"{worlds_blend}:Ramp", "--scene", SCENE,
                             "--out", str(tmp_path / "out")])
    assert twice == f"--world: {worlds_blend}:Ramp is given twice"
    rotated = refused(capsys, ["--world", f"{worlds_blend}:Ramp", "--rotation", "0", "0", "30", "--scene", SCENE,
                               "--out", str(tmp_path / "out")])
    assert rotated.startswith("--rotation turns the --hdri probes")
    below = refused(capsys, ["--sky", "-91", "0", "--scene", SCENE, "--out", str(tmp_path / "out")])
    assert below.startswith("--sky -91 0: the elevation must be between -90 and 90 degrees")


def sky_node(world):
    return next(node for node in world.node_tree.nodes if node.bl_idname == "ShaderNodeTexSky")


def test_sky_worlds_hold_the_physical_sky_with_its_sun_where_asked(tmp_path):
    options = parse_options(["--sky", "20", "45", "--sky", "60", "-10", "--scene", SCENE,
                             "--out", str(tmp_path / "out")])
    blend = str(tmp_path / "out" / "worlds" / "sky.blend")
    assert options.probes == [f"{blend}:Sky e20 r45", f"{blend}:Sky e60 r-10"]
    scene = scene_render.open_scene(SCENE)
    for probe, (elevation, rotation) in zip(options.probes, [(20, 45), (60, -10)]):
        scene_render.set_world(scene, *world_in_blend(probe))
        sky = sky_node(scene.world)
        assert sky.sky_type in ("MULTIPLE_SCATTERING", "NISHITA") and sky.sun_disc
        assert math.degrees(sky.sun_elevation) == pytest.approx(elevation, abs=1e-5)
        assert math.degrees(sky.sun_rotation) == pytest.approx(rotation, abs=1e-5)
        links = scene.world.node_tree.links
        assert any(link.from_node == sky and link.to_node.bl_idname == "ShaderNodeBackground" for link in links)
    assert not [name for name in (tmp_path / "out" / "worlds").iterdir() if name.name != "sky.blend"]


def test_one_render_takes_a_world_probe(worlds_blend, tmp_path):
    """``compare.py render --hdri FILE.blend:WORLD``: the world is what lights the render. Under a uniform grey
    world of radiance 0.5, a grey Lambertian of albedo 0.7 that sees the whole sky has radiance 0.35, and
    nothing is brighter or coloured."""
    result = subprocess.run([sys.executable, COMPARE, "render", "--scene", SCENE, "--hdri", f"{worlds_blend}:Grey",
                             "--method", "world", "--samples", "4", "--resolution-percent", "5", "--materials", "diffuse",
                             "--out", str(tmp_path / "one")], capture_output=True, text=True, timeout=240,
                            cwd=REPO)
    assert result.returncode == 0, result.stderr
    exrs = list((tmp_path / "one" / "renders" / "worlds-Grey").glob("cycles-world-s0004.exr"))
    assert len(exrs) == 1
    pixels = scene_render.read_image_file(str(exrs[0]))[:, :, :3]
    assert np.allclose(pixels[:, :, 0], pixels[:, :, 1], atol=1e-6)
    assert np.allclose(pixels[:, :, 0], pixels[:, :, 2], atol=1e-6)
    assert np.max(pixels) == pytest.approx(0.35, rel=0.02)


def test_a_world_probe_renders_on_a_worker_as_it_does_at_home(worlds_blend, tmp_path):
    """--world on --workers 1: the .blend goes to the worker as a probe file does, the worker's copy is named
    back to the client's path, and the renders and the lamps' light list are the sequential run's bit for bit
    (but for the bake's time)."""
    pytest.importorskip("distributed")
    from .test_distributed import exr_contents

    arguments = ["--world", f"{worlds_blend}:Ramp", "--scene", SCENE, "--counts", "4", "--world-samples", "2",
                 "--reference-samples", "4", "--samples", "2", "--resolution-percent", "3", "--materials", "diffuse"]
    runs = {}
    for name, extra in (("sequential", []), ("workers", ["--workers", "1"])):
        out = tmp_path / name
        result = subprocess.run([sys.executable, COMPARE, *arguments, "--out", str(out), *extra],
                                capture_output=True, text=True, timeout=600, cwd=str(REPO))
        assert result.returncode == 0, result.stderr
        runs[name] = out, json.loads((out / "results.json").read_text())
    (home, sequential), (away, workers) = runs["sequential"], runs["workers"]
    assert [e["probe"] for e in workers["renders"]] == [f"{worlds_blend}:Ramp"] * 3
    for ours, theirs in zip(workers["renders"], sequential["renders"]):
        assert ours["error"] is None and ours["exr"] == theirs["exr"]
        assert exr_contents(away / ours["exr"]) == exr_contents(home / theirs["exr"])
        if ours["lights"]:
            lights = [json.loads((out / entry["lights"]).read_text()) for out, entry in ((away, ours), (home, theirs))]
            for document in lights:
                assert document["blender"]["bake"].pop("seconds") > 0.0  # the one thing a second bake changes
            assert lights[0] == lights[1]
    for out, results in ((home, sequential), (away, workers)):  # the report bakes the world again for its overlay
        (summary,) = results["probes"]
        assert "overlay_error" not in summary and (summary["width"], summary["height"]) == (1024, 512)
        assert summary["sha256"] == hashlib.sha256(worlds_blend.read_bytes()).hexdigest()
        assert summary["sh9_irradiance_error"]["rms"] == pytest.approx(ramp_sh9_rms(), rel=0.02)
        overlay = bpy.data.images.load(str(out / summary["overlays"]["median-cut"]["4"]))
        assert tuple(overlay.size) == (1024, 512)
        bpy.data.images.remove(overlay)


@pytest.fixture
def create_lights():
    """The add-on registered for the test (it is already where the Blender tests ran first in this session)."""
    registered = hasattr(bpy.types, "WORLD_OT_median_cut_lights")
    if not registered:
        addon.register()
    yield bpy.ops.world.median_cut_lights
    if not registered:
        addon.unregister()


def test_the_reports_world_map_is_the_one_create_lights_cut(worlds_blend, tmp_path, create_lights):
    """The map the report draws a world's regions on: the HDRI's own pixels for a world lit by one, the bake
    for a procedural one, the uniform colour's map for a fixed colour; each the size of the operator's light
    list, with nothing appended left behind."""
    pixels = np.random.default_rng(4).random((16, 32, 3), dtype=np.float32)
    write_exr(tmp_path / "sky.exr", pixels)
    bpy.ops.wm.read_homefile(use_empty=True, use_factory_startup=True)
    world = bpy.data.worlds.new("Hdri")
    if bpy.app.version < (5, 0, 0):
        world.use_nodes = True
    texture = world.node_tree.nodes.new("ShaderNodeTexEnvironment")
    texture.image = bpy.data.images.load(str(tmp_path / "sky.exr"))
    world.node_tree.links.new(texture.outputs["Color"], world.node_tree.nodes["Background"].inputs["Color"])
    bpy.data.libraries.write(str(tmp_path / "hdri.blend"), {world}, fake_user=True)
    for blend, name in ((tmp_path / "hdri.blend", "Hdri"), (worlds_blend, "Grey"), (worlds_blend, "Ramp")):
        bpy.ops.wm.read_homefile(use_empty=True, use_factory_startup=True)
        radiance = scene_render.world_lighting_radiance(str(blend), name)
        assert not bpy.data.worlds and not bpy.data.images
        if name == "Hdri":
            np.testing.assert_array_equal(radiance, pixels)
        elif name == "Grey":
            np.testing.assert_allclose(radiance, 0.5, rtol=1e-6)
        scene = bpy.context.scene
        scene_render.set_world(scene, str(blend), name)
        assert create_lights(count=4) == {"FINISHED"}
        source = constellation_document(scene)["source"]
        assert (source["height"], source["width"]) == radiance.shape[:2]


def ramp_sh9_rms():
    """The SH9 irradiance error (RMS over the sphere, relative to the mean) of the 'Ramp' world, radiance
    max(0, x): zonal about +X, so by Funk-Hecke its irradiance is sum_l lambda_l c_l P_l(cos) with
    c_l = (2l + 1)/2 I_l, lambda_l = 2 pi I_l, I_l = int_0^1 t P_l(t) dt; SH9 keeps l <= 2, and the mean of
    P_l^2 over the sphere is 1 / (2l + 1)."""
    nodes, weights = np.polynomial.legendre.leggauss(32)
    t, w = (nodes + 1.0) / 2.0, weights / 2.0  # on [0, 1]: exact for these polynomials
    terms = [2.0 * np.pi * (2 * l + 1) / 2.0 * np.dot(w, t * np.polynomial.legendre.legval(t, [0] * l + [1])) ** 2
             for l in range(41)]
    return math.sqrt(sum(term ** 2 / (2 * l + 1) for l, term in enumerate(terms) if l > 2)) / terms[0]
