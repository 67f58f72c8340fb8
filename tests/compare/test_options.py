import json
import os
import subprocess
import sys

import numpy as np
import pytest

from addon.comparison.model import lamp_shadows, plan
from addon.comparison.options import DEFAULT_PROBES, parse_options, script_arguments

from tests.exr_files import write_exr

from .conftest import COMPARE, REPO, SCENE, run_compare


@pytest.fixture
def probe(tmp_path):
    return write_exr(tmp_path / "probe.exr", np.ones((16, 32, 3)))  # 512 pixels: room for the default 256 lamps


def refused(capsys, argv):
    """The single stderr line of a refused command line."""
    with pytest.raises(SystemExit) as stop:
        parse_options(argv)
    assert stop.value.code == 2
    lines = capsys.readouterr().err.splitlines()
    assert len(lines) == 1 and lines[0].startswith("compare: error: ")
    return lines[0]


def test_good_options_are_normalised(probe, tmp_path):
    options = parse_options(["--hdri", probe, "--counts", "16", "4", "16", "--out", str(tmp_path / "a" / "b"),
                             "--engines", "eevee", "cycles", "--rotation", "0", "0", "90",
                             "--lamp-methods", "variance", "median-cut", "--horizon-split", "yes", "no",
                             "--reflections", "lamps", "world"])
    assert options.counts == [4, 16] and options.engines == ["CYCLES", "EEVEE"] and options.rotation == [0, 0, 90]
    assert options.lamp_methods == ["median-cut", "variance"] and options.horizon_split == [True, False]
    assert options.reflections == ["world", "lamps"] and options.materials == "scene"
    assert os.path.isdir(tmp_path / "a" / "b") and os.path.isabs(options.hdri[0])
    assert lamp_shadows(options) == [("hard", None)]
    defaults = parse_options(["--hdri", probe, "--out", str(tmp_path), "--engine", "eevee"])
    assert defaults.engines == ["EEVEE"] and defaults.reflections == ["world"] and defaults.horizon_split == [False]


def test_fit_lamps_are_planned_without_a_horizon_split(probe, tmp_path):
    options = parse_options(["--hdri", probe, "--out", str(tmp_path), "--counts", "4", "8", "--lamp-methods", "fit",
                             "variance", "--horizon-split", "yes", "no"])
    lamps = {(v.split, v.horizon_split, v.count) for v in plan(options) if v.method == "lamps"}
    assert lamps == {("variance", True, 4), ("variance", False, 4), ("variance", True, 8), ("variance", False, 8),
                     ("fit", False, 4), ("fit", False, 8)}


def test_shadow_variants_are_hard_and_region_at_each_scale_widest_first(probe, tmp_path):
    options = parse_options(["--hdri", probe, "--out", str(tmp_path), "--shadow-softness", "spread", "region",
                             "HARD", "--angle-scales", "0.5", "1", "0.50", "2"])
    assert lamp_shadows(options) == [("hard", None), ("region", 2.0), ("region", 1.0), ("region", 0.5),
                                     ("spread", 2.0), ("spread", 1.0), ("spread", 0.5)]
    options = parse_options(["--hdri", probe, "--out", str(tmp_path), "--shadow-softness", "REGION"])
    assert lamp_shadows(options) == [("region", 1.0)]


def test_default_probes_are_blenders_bundled_ones(tmp_path):
    for name in DEFAULT_PROBES:
        write_exr(tmp_path / name, np.ones((16, 32, 3)))
    options = parse_options(["--out", str(tmp_path / "out")], default_probe_folder=str(tmp_path))
    assert options.hdri == [str(tmp_path / name) for name in DEFAULT_PROBES]


@pytest.mark.parametrize("arguments, message", [
    (["--hdri", "/no/such.exr"], "--hdri: no such file: /no/such.exr"),
    (["--engine", "LuxCore"], "unknown engine 'LuxCore' (supported: CYCLES, EEVEE)"),
    (["--engines", "CYCLES", "workbench"], "unknown engine 'workbench' (supported: CYCLES, EEVEE)"),
    (["--materials", "glass"], "invalid choice: 'glass'"),
    (["--reflections", "none"], "invalid choice: 'none'"),
    (["--horizon-split", "maybe"], "invalid choice: 'maybe'"),
    (["--counts", "4", "0"], "0 is less than 1"),
    (["--counts", "four"], "'four' is not a whole number"),
    (["--samples", "-3"], "-3 is less than 1"),
    (["--resolution-percent", "101"], "101 is more than 100"),
    (["--rotation", "nan", "0", "0"], "--rotation: nan 0 0 is not three finite angles"),
    (["--rotation", "0", "inf", "0"], "--rotation: 0 inf 0 is not three finite angles"),
    (["--lamp-methods", "k-means"], "invalid choice: 'k-means'"),
    (["--lamp-methods", "variance", "fit"], "--lamp-methods fit places at most 64 lamps: leave 256 out of --counts"),
    (["--shadow-softness", "soft"], "unknown shadow rule 'soft' (supported: hard, region, spread)"),
    (["--shadow-softness", "REGION", "--angle-scales", "1", "-0.5"],
     "-0.5 is not a positive number (for angle 0 use hard shadows)"),
    (["--shadow-softness", "REGION", "--angle-scales", "0"], "0 is not a positive number"),
    (["--shadow-softness", "REGION", "--angle-scales", "inf"], "inf is not a positive number"),
    (["--shadow-softness", "REGION", "--angle-scales", "half"], "'half' is not a number"),
    (["--angle-scales", "0.5"], "--angle-scales: only region and spread shadows have an angle to scale "
                                "(add --shadow-softness region or spread)"),
])
def test_bad_options_are_refused_in_one_line(capsys, probe, tmp_path, arguments, message):
    argv = ["--hdri", probe, "--out", str(tmp_path / "out")] + arguments
    assert message in refused(capsys, argv)


def test_a_missing_argument_shows_the_usage_above_its_line(capsys, probe, tmp_path):
    with pytest.raises(SystemExit) as stop:
        parse_options(["--hdri", probe, "--out", str(tmp_path / "out"), "--rotation", "0", "90"])
    assert stop.value.code == 2
    lines = capsys.readouterr().err.splitlines()
    assert lines[0].startswith("usage: compare ")
    assert lines[-1] == "compare: error: argument --rotation: expected 3 arguments"


def test_a_file_that_is_not_a_probe_is_refused(capsys, tmp_path):
    broken = tmp_path / "broken.hdr"
    broken.write_bytes(b"PNG or something")
    line = refused(capsys, ["--hdri", str(broken), "--out", str(tmp_path / "out")])
    assert line == f"compare: error: --hdri: {broken}: Blender cannot read it as an image"


def with_one_pixel(value):
    pixels = np.ones((8, 16, 3))
    pixels[3, 5, 1] = value
    return pixels


@pytest.mark.parametrize("pixels, counts, problem", [
    (np.zeros((8, 16, 3)), [4], "--hdri: {}: every pixel is black (0 or negative): there is no light to turn into "
                                "lights"),
    (np.full((8, 16, 3), -2.0), [4], "--hdri: {}: every pixel is black (0 or negative): there is no light to turn "
                                     "into lights"),
    (with_one_pixel(np.nan), [4], "--hdri: {}: 1 pixel(s) are NaN or infinite"),
    (with_one_pixel(np.inf), [4], "--hdri: {}: 1 pixel(s) are NaN or infinite"),
    (with_one_pixel(-np.inf), [4], "--hdri: {}: 1 pixel(s) are NaN or infinite"),
    (np.ones((1, 1, 3)), [1], "--hdri: {}: 1x1 is not a 2:1 lat-long (equirectangular) image, which the lamps need"),
    (np.ones((2, 1, 3)), [1], "--hdri: {}: 1x2 is not a 2:1 lat-long (equirectangular) image, which the lamps need"),
    (np.ones((1, 2, 3)), [4], "--counts: {} is 2x1, too small for 4 lamps (at most 2, one a pixel)"),
    (np.ones((8, 16, 3)), [4, 129], "--counts: {} is 16x8, too small for 129 lamps (at most 128, one a pixel)"),
])
def test_a_probe_the_lamps_cannot_use_is_refused_naming_it(capsys, tmp_path, pixels, counts, problem):
    path = write_exr(tmp_path / "probe.exr", pixels)
    line = refused(capsys, ["--hdri", path, "--counts", *map(str, counts), "--out", str(tmp_path / "out")])
    assert line == "compare: error: " + problem.format(path)
    assert not (tmp_path / "out").exists()


def test_a_probe_with_a_pixel_for_each_lamp_is_taken(tmp_path):
    path = write_exr(tmp_path / "probe.exr", np.ones((8, 16, 3)))
    assert parse_options(["--hdri", path, "--counts", "128", "--out", str(tmp_path / "out")]).counts == [128]


def test_a_probe_given_twice_under_any_name_is_refused(capsys, probe, tmp_path):
    (tmp_path / "link.exr").symlink_to(probe)
    os.link(probe, tmp_path / "hard.exr")
    (tmp_path / "sub").mkdir()
    spelled = str(tmp_path / "sub" / ".." / "probe.exr")
    for second, problem in ((probe, f"{probe} is given twice"), (spelled, f"{probe} is given twice"),
                            (str(tmp_path / "link.exr"), f"{tmp_path / 'link.exr'} is the same file as {probe}"),
                            (str(tmp_path / "hard.exr"), f"{tmp_path / 'hard.exr'} is the same file as {probe}")):
        line = refused(capsys, ["--hdri", probe, second, "--out", str(tmp_path / "out")])
        assert line == f"compare: error: --hdri: {problem}"


def test_a_folder_is_neither_a_probe_nor_a_scene(capsys, probe, tmp_path):
    assert refused(capsys, ["--hdri", str(tmp_path), "--out", str(tmp_path / "out")]) == \
        f"compare: error: --hdri: {tmp_path} is a folder, not an image file"
    assert refused(capsys, ["--hdri", probe, "--scene", str(tmp_path), "--out", str(tmp_path / "out")]) == \
        f"compare: error: --scene: {tmp_path} is a folder, not a .blend file"


def course_scene_changed(path, change):
    """A copy of the course scene at ``path`` with ``change(scene)`` made to it."""
    import bpy

    bpy.ops.wm.open_mainfile(filepath=SCENE, load_ui=False)
    change(bpy.context.scene)
    bpy.ops.wm.save_as_mainfile(filepath=str(path), copy=True)
    return str(path)


def without_world(scene):
    scene.world = None


def without_environment_texture(scene):
    nodes = scene.world.node_tree.nodes
    nodes.remove(nodes["Probe"])


def with_unlinked_probe(scene):
    tree = scene.world.node_tree
    tree.links.remove(tree.nodes["Background"].inputs["Color"].links[0])


def with_a_dark_background(scene):
    scene.world.node_tree.nodes["Background"].inputs["Strength"].default_value = 0.0


@pytest.mark.parametrize("change, problem", [
    (without_world, "the scene has no world with nodes to hold the probe"),
    (without_environment_texture, "the world needs exactly one Environment Texture node (found 0)"),
    (with_unlinked_probe, "World 'Probe' has no Environment Texture feeding a Background: Background 'Background' "
                          "gets its color from a fixed value"),
    (with_a_dark_background, "Background 'Background' has Strength 0: the world gives no light to turn into lamps"),
])
def test_a_scene_whose_world_cannot_light_the_lamps_is_refused(capsys, probe, tmp_path, change, problem):
    scene = course_scene_changed(tmp_path / "scene.blend", change)
    line = refused(capsys, ["--hdri", probe, "--scene", scene, "--out", str(tmp_path / "out")])
    assert line == f"compare: error: --scene: {scene}: {problem}"
    assert not (tmp_path / "out").exists()


def test_a_scene_that_is_not_a_blend_file_is_refused(capsys, probe, tmp_path):
    scene = tmp_path / "text.exr"
    scene.write_text("not a .blend file")
    line = refused(capsys, ["--hdri", probe, "--scene", str(scene), "--out", str(tmp_path / "out")])
    assert line == (f'compare: error: --scene: {scene}: Blender cannot open it (File format is not supported in '
                    f'file "{scene}")')


def test_an_unwritable_out_folder_is_refused(capsys, probe, tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    line = refused(capsys, ["--hdri", probe, "--out", str(blocker / "out")])
    assert f"--out: cannot write to {blocker / 'out'}" in line


def test_arguments_come_after_a_double_dash_inside_blender():
    assert script_arguments(["blender", "-b", "x.blend", "--python", "c.py", "--", "--counts", "4"],
                            inside_blender=True) == ["--counts", "4"]
    assert script_arguments(["blender", "-b", "--python", "c.py"], inside_blender=True) == []
    assert script_arguments(["compare.py", "--counts", "4"]) == ["--counts", "4"]


def test_the_script_exits_with_one_line_before_rendering(tmp_path):
    result = run_compare("--hdri", tmp_path / "missing.exr", "--out", tmp_path / "out", timeout=60)
    assert result.returncode == 2
    missing = tmp_path / "missing.exr"
    assert result.stderr.strip().splitlines() == [f"compare: error: --hdri: no such file: {missing}"]
    assert not (tmp_path / "out").exists()


def test_a_black_damaged_or_empty_input_is_one_line_before_anything_renders(tmp_path):
    """One line on stderr, also where the image decoders print their own complaints about a damaged file."""
    black = write_exr(tmp_path / "black.exr", np.zeros((8, 16, 3)))
    write_exr(tmp_path / "noise.exr", np.random.default_rng(4).random((64, 128, 3)))
    damaged = tmp_path / "damaged.exr"
    damaged.write_bytes((tmp_path / "noise.exr").read_bytes()[:40000])  # the header and part of the pixels
    empty = tmp_path / "empty.exr"
    empty.write_bytes(b"")
    text = tmp_path / "text.exr"
    text.write_text("not a .blend file")
    for arguments, problem in (
            (["--hdri", black], f"--hdri: {black}: every pixel is black (0 or negative): there is no light to turn "
                                "into lights"),
            (["--hdri", damaged], f"--hdri: {damaged}: Blender cannot read it as an image"),
            (["--hdri", empty], f"--hdri: {empty}: Blender cannot read it as an image"),
            (["--hdri", write_exr(tmp_path / "grey.exr", np.ones((16, 32, 3))), "--scene", text],
             f'--scene: {text}: Blender cannot open it (File format is not supported in file "{text}")')):
        result = run_compare(*arguments, "--counts", 4, "--out", tmp_path / "out", timeout=60)
        assert result.returncode == 2
        assert result.stderr.strip().splitlines() == [f"compare: error: {problem}"]
        assert not (tmp_path / "out").exists()


def test_help_explains_both_ways_to_run_and_the_full_quality_command():
    result = run_compare("--help", timeout=60)
    assert result.returncode == 0
    for text in ("--python addon/compare.py --", "--scene", "Full-quality run", "--world-samples", "resumes",
                 "--shadow-softness hard region --angle-scales"):
        assert text in result.stdout


BLENDER_LIKE = """
import runpy, sys
import bpy
bpy.ops.wm.open_mainfile(filepath={scene!r})
sys.argv = ["blender", "--background", {scene!r}, "--python", {script!r}, "--"] + {arguments!r}
runpy.run_path({script!r}, run_name="__main__")
"""


def test_inside_blender_the_options_follow_the_double_dash_and_the_open_file_is_the_scene(tmp_path):
    """What ``blender --background scene.blend --python addon/compare.py -- ...`` does, with bpy
    imported first as Blender does (no Blender binary is needed)."""
    probe = write_exr(tmp_path / "probe.exr", np.full((4, 8, 3), 0.5))
    arguments = ["--hdri", probe, "--counts", "4", "--samples", "2", "--world-samples", "2",
                 "--reference-samples", "4", "--resolution-percent", "5", "--out", str(tmp_path / "out")]
    code = BLENDER_LIKE.format(scene=SCENE, script=COMPARE, arguments=arguments)
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=REPO, timeout=120)
    assert result.returncode == 0, result.stderr
    assert "3 of 3 renders to make" in result.stderr
    with open(tmp_path / "out" / "results.json", encoding="utf-8") as stream:
        assert json.load(stream)["scene"] == SCENE
    refused = subprocess.run([sys.executable, "-c", BLENDER_LIKE.format(scene=SCENE, script=COMPARE,
                                                                        arguments=["--engine", "mental-ray"])],
                             capture_output=True, text=True, cwd=REPO, timeout=120)
    assert refused.returncode == 2
    assert refused.stderr.strip().splitlines()[-1] == \
        "compare: error: argument --engine: unknown engine 'mental-ray' (supported: CYCLES, EEVEE)"
