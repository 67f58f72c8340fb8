"""Cycles' light tree with many suns: time per sample, bias and error, tree on against off.

    .venv/bin/python benchmarks/bench_light_tree.py [--counts 16 32 33 64 128 256] [--probe PATH]
        [--resolution-percent 25] [--samples 16] [--reference-samples 512] [--check-samples 256]

Scene: the course scene with every material a grey Lambertian (the comparison's --materials
diffuse), lit by median-cut lamps (World in Reflections off: the lamps do all the lighting).
For each count and both settings of scene.cycles.use_light_tree:

- seconds per sample: (t(--samples) - t(1 spp)) / (--samples - 1), so the scene's load and
  BVH build are left out;
- bias and relative MSE at --samples against a world-lit render of --reference-samples (the
  lamps' own placement error is in both, the same for both settings);
- the two settings against each other at --check-samples: a sampler that mis-picks suns (the
  tree's distant-light group scans a 32-bit mask) shows as a mean difference beyond the noise,
  given as the standard error of the mean difference over 8x8-pixel blocks.

Every figure is printed as a table; timings are wall clock on this machine.
"""

import argparse
import os
import sys
import tempfile
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

import bpy  # noqa: E402

import addon  # noqa: E402
from addon.blender import scene_render  # noqa: E402
from addon.comparison.metrics import error_metrics  # noqa: E402
from addon.comparison.model import DIFFUSE_ALBEDO  # noqa: E402
from addon.comparison.options import DEFAULT_SCENE  # noqa: E402
from addon.core.probe_file import read_exr  # noqa: E402


def render(probe, count, light_tree, samples, percent, folder, name):
    """Seconds and linear pixels of one render of the diffuse course scene."""
    scene = scene_render.open_scene(DEFAULT_SCENE)
    scene_render.set_probe(scene, probe, (0.0, 0.0, 0.0))
    scene_render.make_materials_diffuse(scene, DIFFUSE_ALBEDO)
    scene_render.configure_render(scene, "CYCLES", samples, percent)
    if count:
        scene_render.add_lamps(scene, count, "median-cut", False, "hard", None, keep_glossy=False)
    scene.cycles.use_light_tree = light_tree
    path = os.path.join(folder, f"{name}.exr")
    seconds = scene_render.render_exr(scene, path)
    return seconds, read_exr(path)[:, :, :3].astype(np.float64)


def block_standard_error(difference, block=8):
    """Standard error of the mean of ``difference`` (luminance-like mean over channels), from the
    spread of block means, so that neighbouring pixels' correlated noise is not counted as independent."""
    grey = difference.mean(axis=2)
    rows, columns = (grey.shape[0] // block) * block, (grey.shape[1] // block) * block
    means = grey[:rows, :columns].reshape(rows // block, block, columns // block, block).mean(axis=(1, 3)).ravel()
    return means.std(ddof=1) / np.sqrt(means.size)


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--counts", nargs="+", type=int, default=[16, 32, 33, 64, 128, 256])
    parser.add_argument("--probe", default=os.path.join(
        bpy.utils.system_resource("DATAFILES", path="studiolights/world"), "forest.exr"))
    parser.add_argument("--resolution-percent", type=int, default=25)
    parser.add_argument("--samples", type=int, default=16)
    parser.add_argument("--reference-samples", type=int, default=512)
    parser.add_argument("--check-samples", type=int, default=256)
    options = parser.parse_args()
    addon.register()
    try:
        with tempfile.TemporaryDirectory() as folder:
            _, reference = render(options.probe, 0, True, options.reference_samples, options.resolution_percent,
                                  folder, "reference")
            print(f"{'N':>4} {'tree':>5} {'s/sample':>9} {'bias G':>8} {'relMSE':>9} {'99.9 %':>9}", flush=True)
            checks = []
            for count in options.counts:
                check = {}
                for light_tree in (True, False):
                    start = time.perf_counter()
                    one, _ = render(options.probe, count, light_tree, 1, options.resolution_percent, folder, "one")
                    many, pixels = render(options.probe, count, light_tree, options.samples,
                                          options.resolution_percent, folder, "many")
                    per_sample = (many - one) / (options.samples - 1)
                    metrics = error_metrics(pixels, reference)
                    print(f"{count:>4} {'on' if light_tree else 'off':>5} {per_sample:>9.4f} "
                          f"{metrics['mean_bias'][1]:>+8.2%} {metrics['rel_mse']:>9.4g} "
                          f"{metrics['rel_mse_trimmed']:>9.4g}   ({time.perf_counter() - start:.0f} s)", flush=True)
                    _, check[light_tree] = render(options.probe, count, light_tree, options.check_samples,
                                                  options.resolution_percent, folder, "check")
                difference = check[True] - check[False]
                checks.append((count, difference.mean() / check[False].mean(),
                               block_standard_error(difference) / check[False].mean()))
            print(f"\n{'N':>4} {'(on - off) / off':>17} {'standard error':>15}  at {options.check_samples} spp")
            for count, relative, error in checks:
                print(f"{count:>4} {relative:>+17.3%} {error:>15.3%}")
    finally:
        addon.unregister()


if __name__ == "__main__":
    main()
