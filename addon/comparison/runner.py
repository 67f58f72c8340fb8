"""The batch: which renders to make, making them (resumably), and turning them into numbers and pictures.

results.json in --out is the ledger (addon/ledger.py). It is rewritten atomically after every
render, so an interrupted run loses at most the render in progress and the next run picks up
from there. Metrics, PNGs, overlays and the page are derived from the EXRs on every run, so
they always agree with the current reference.
"""

import datetime
import os
import platform
import sys
import time

import bpy
import numpy as np

from ..blender import scene_render
from ..core.irradiance import ProbeIrradiance
from ..core.light_list import light_set_from_document, read_light_list
from ..core.overlay import overlay_png_pixels
from ..core.png import write_png
from ..core.probe import ProbeError, prepare_radiance
from ..core.probe_file import file_sha256
from ..core.spherical_harmonics import sh9_coefficients, sh9_irradiance_error
from ..ledger import Ledger, LedgerError
from . import imaging, report
from .distributed import render_on_cluster
from .metrics import error_metrics, flip_left_out
from .model import (ENGINES, RESULTS, RenderSettings, entry_key, is_results_document, new_entry, plan, probe_file,
                    probe_labels, probe_names, regions_key, row_name, row_of, row_order, upgraded, world_in_blend)
from .render_step import attempt_render

RENDER_SETTINGS = ("scene", "resolution", "rotation", "materials")
SETTING_DEFAULTS = {"materials": "scene"}  # for a results.json from before the setting existed


class Results:
    """results.json: the renders made so far in one --out, with the settings they were made with."""

    def __init__(self, folder, settings, probes):
        self.ledger = Ledger(folder, RESULTS, "comparison run")
        self.path = self.ledger.path
        self.settings = settings
        self.probe_order = {probe: index for index, probe in enumerate(probes)}  # --hdri, then --world and --sky
        self.document = {"scene": settings["scene"], "settings": settings, "probes": [], "renders": []}

    def load(self, force):
        """Take over the renders of an earlier run in the same folder (none with ``force``)."""
        previous = self.ledger.earlier(force, is_results_document, "a results.json of this tool")
        if previous is None:
            return
        theirs = previous["settings"]
        differing = [name for name in RENDER_SETTINGS
                     if theirs.get(name, SETTING_DEFAULTS.get(name)) != self.settings[name]]
        if differing:
            shown = "; ".join(f"{name} {theirs.get(name)} here, {self.settings[name]} asked" for name in differing)
            raise LedgerError(f"{self.path} holds renders made with other settings ({shown}); "
                              "pass --force to replace them or choose another --out")
        self.document["renders"] = [upgraded(entry, theirs) for entry in previous.get("renders", [])]

    def done(self, variant, folder):
        """Whether the variant's render exists; not where another probe's entry names the same EXR
        (two probes with one label overwrote each other's renders before labels were unique)."""
        entry = self.find(variant.key)
        return (entry is not None and entry.get("error") is None
                and os.path.isfile(os.path.join(folder, entry["exr"]))
                and not any(other["exr"] == entry["exr"] and other["probe"] != entry["probe"]
                            for other in self.document["renders"]))

    def probes(self):
        """Every probe of this run and of the renders taken over, in this run's order first."""
        return list(dict.fromkeys(list(self.probe_order) + [entry["probe"] for entry in self.document["renders"]]))

    def find(self, key):
        return next((entry for entry in self.document["renders"] if entry_key(entry) == key), None)

    def record(self, entry):
        renders = [old for old in self.document["renders"] if entry_key(old) != entry_key(entry)]
        renders.append(entry)
        renders.sort(key=lambda e: (self.probe_order.get(e["probe"], len(self.probe_order)), e["probe"],
                                    row_order(row_of(e)), e["count"] or 0, e["samples"]))
        self.document["renders"] = renders
        self.save()

    def save(self):
        self.ledger.write(self.document)


class Progress:
    """One line per render with an estimate of the time left.

    The estimate fits seconds = a + b * samples to this run's renders of each engine (fixed
    scene overhead plus sampling), which stays honest when a 1024-spp reference is followed by
    4-spp renders; an engine with no finished render yet is estimated from the others.
    """

    def __init__(self, variants, names, stream=sys.stderr, parallel=1):
        self.variants = variants
        self.names = names  # probe path -> how the lines name it (probe_names)
        self.stream = stream
        self.parallel = parallel  # renders made at once (cluster workers): they share the time left
        self.finished = {}  # engine: [(samples, seconds)]
        self.start = time.perf_counter()

    def estimate(self, variant):
        finished = self.finished.get(variant.engine) or [p for ps in self.finished.values() for p in ps]
        n = len(finished)
        mean_s = sum(s for s, _ in finished) / n
        mean_t = sum(t for _, t in finished) / n
        spread = sum((s - mean_s) ** 2 for s, _ in finished)
        slope = sum((s - mean_s) * (t - mean_t) for s, t in finished) / spread if spread else 0.0
        if spread == 0 or slope <= 0:
            return mean_t * variant.samples / mean_s
        overhead = max(mean_t - slope * mean_s, 0.0)
        return overhead + slope * variant.samples

    def report(self, index, variant, seconds, failure, remaining=None):
        """``remaining``: the variants still to make, where they do not end in order (default: those after
        ``index``)."""
        self.finished.setdefault(variant.engine, []).append((variant.samples, seconds))
        remaining = self.variants[index + 1:] if remaining is None else remaining
        left = sum(self.estimate(v) for v in remaining) / self.parallel
        outcome = f"FAILED: {failure}" if failure else f"{seconds:.1f} s"
        print(f"[{index + 1}/{len(self.variants)}] {variant.describe(self.names[variant.probe])}: {outcome}"
              f" (elapsed {clock(time.perf_counter() - self.start)}, about {clock(left)} left)",
              file=self.stream, flush=True)


def clock(seconds):
    minutes, seconds = divmod(int(round(seconds)), 60)
    return f"{minutes}:{seconds:02d}"


def run(options, stream=sys.stderr):
    """Make every missing render, then the metrics, pictures and page; 0 if all renders exist, else 1.
    One run at a time per --out: a second is refused (LedgerError) while the first holds the folder."""
    scene = scene_render.open_scene(options.scene)
    scene_render.configure_render(scene, "CYCLES", options.reference_samples, options.resolution_percent)
    resolution = scene_render.render_resolution(scene)
    results = Results(options.out, run_settings(options, resolution), options.probes)
    with results.ledger.held():
        results.load(options.force)
        results.document["date"] = datetime.datetime.now().strftime("%Y-%m-%d %H:%M")
        make_renders(options, results, resolution, stream)
        finish(results, options, stream)
    print_summary(results.document["renders"], stream)
    failed = [e for e in results.document["renders"] if e["error"]]
    if failed:
        print(f"{len(failed)} render(s) failed; see {results.path}", file=stream)
    for line in results.document["left_out"]:
        print(line, file=stream)
    print(f"report: {os.path.join(options.out, report.PAGE)}", file=stream)
    return 1 if failed else 0


def run_settings(options, resolution):
    """results.json's settings: what the renders were made with, and on what."""
    return {"scene": options.scene, "engines": options.engines, "resolution": resolution,
            "resolution_percent": options.resolution_percent, "rotation": list(options.rotation),
            "materials": options.materials, "blender": bpy.app.version_string, "cpu_count": os.cpu_count(),
            "machine": f"{platform.system()} {platform.machine()} {platform.processor()}".strip()}


def make_renders(options, results, resolution, stream):
    """Every render the options ask for that ``results`` does not hold yet, here or on the cluster."""
    scene_render.remove_stale_renders(os.path.join(options.out, "renders"))
    wanted = plan(options)
    todo = [v for v in wanted if options.force or not results.done(v, options.out)]
    print(f"{len(todo)} of {len(wanted)} renders to make at {resolution[0]}x{resolution[1]} with "
          f"{' and '.join(ENGINES[e] for e in options.engines)} ({len(wanted) - len(todo)} already in "
          f"{results.path})", file=stream, flush=True)
    labels = probe_labels(results.probes())
    progress = Progress(todo, probe_names(results.probes()), stream)
    settings = RenderSettings(options.scene, tuple(options.rotation), options.materials, options.resolution_percent)
    if options.workers or options.scheduler:
        if todo:
            render_on_cluster(todo, settings, options, results, labels, progress, resolution, bpy.app.version_string,
                              stream)
        return
    for index, variant in enumerate(todo):
        entry = new_entry(variant, resolution)
        start = time.perf_counter()
        fields, failure = attempt_render(variant, settings, options.out, labels[variant.probe])
        entry.update(fields, error=failure)
        results.record(entry)
        progress.report(index, variant, entry["render_seconds"] or time.perf_counter() - start, failure)


def print_summary(renders, stream):
    """The headline numbers as a plain table: time and error of every measured render."""
    flip = any(e.get("flip") is not None for e in renders)
    names = probe_names(list(dict.fromkeys(e["probe"] for e in renders)))
    width = max([16] + [len(name) for name in names.values()])
    print(f"{'probe':<{width}} {'method':<40} {'N':>4} {'seconds':>8} {'relMSE':>9} {'99.9 %':>9}"
          + (f" {'FLIP':>6}" if flip else "") + f" {'irr RMS':>8}  bias R/G/B", file=stream)
    for e in renders:
        if e["rel_mse"] is None:
            continue
        n = e["count"] if e["method"] == "lamps" else e["samples"]
        bias = "/".join(f"{b:+.1%}" for b in e["mean_bias"])
        irradiance = e["irradiance_error"]
        print(f"{names[e['probe']]:<{width}} {row_name(row_of(e)):<40} {n:>4} "
              f"{e['render_seconds']:>8.1f} {e['rel_mse']:>9.3g} {e['rel_mse_trimmed']:>9.3g}"
              + (f" {'-' if e['flip'] is None else format(e['flip'], '.3f'):>6}" if flip else "")
              + f" {'-' if irradiance is None else format(irradiance['rms'], '.2%'):>8}  {bias}", file=stream)


def finish(results, options, stream):
    """Metrics against each probe's reference, PNGs with one exposure per probe, overlays, the page."""
    renders = results.document["renders"]
    labels, names = probe_labels(results.probes()), probe_names(results.probes())
    results.document["probes"] = [
        finish_probe(probe, [e for e in renders if e["probe"] == probe], options.out, stream, labels[probe],
                     names[probe])
        for probe in dict.fromkeys(entry["probe"] for entry in renders)]
    results.document["left_out"] = left_out(results.document["probes"])
    results.save()
    report.write_page(options.out, results.document)


def left_out(probes):
    """One line for each reason a measure was left out, naming the probes it concerns unless it is all of
    them: ["HDR-FLIP left out: flip-evaluator is not installed"]."""
    reasons = {}
    for probe in probes:
        if probe["flip_left_out"]:
            reasons.setdefault(probe["flip_left_out"], []).append(probe["name"])
    return [f"HDR-FLIP left out{'' if len(names) == len(probes) else ' for ' + ', '.join(names)}: {reason}"
            for reason, names in reasons.items()]


def finish_probe(probe, entries, out, stream, label, name):
    """Measure, picture and summarise one probe's renders; the probe's entry in results.json
    (``label`` names its files, ``name`` is how the page shows it)."""
    linear = read_renders(entries, out)
    reference_entry = next((e for e in entries if e["method"] == "reference" and entry_key(e) in linear), None)
    reference = linear[entry_key(reference_entry)] if reference_entry else None
    # Without a reference, the first picture sets the exposure: still one for all of them.
    exposure = imaging.display_exposure(next(iter(linear.values())) if reference is None else reference) \
        if linear else 1.0
    for entry in entries:
        measure(entry, linear.get(entry_key(entry)), reference if entry is not reference_entry else None, exposure,
                out)
    # the lamps exactly as the operator made them, with its irradiance error (the same for every shadow row)
    documents = {entry_key(e): read_light_list(os.path.join(out, e["lights"]))
                 for e in entries if e["method"] == "lamps" and e["image"] and e["lights"]}
    for entry in entries:
        if entry_key(entry) in documents:
            entry["irradiance_error"] = documents[entry_key(entry)].get("irradiance_error")
    summary = {"path": probe, "label": label, "name": name, "exposure": exposure, "overlays": {},
               "reference": reference_entry["image"] if reference_entry else None,
               "flip_left_out": None if reference is None else flip_left_out(reference)}
    draw_overlays(summary, [e for e in entries if entry_key(e) in documents], documents, out, stream)
    return summary


def read_renders(entries, out):
    """{entry key: linear image} of the renders that read back whole and finite; the others' entries get
    their error (results.json holds no NaN: such a render is a failure, made again)."""
    linear = {}
    for entry in entries:
        if entry["error"] is not None or not entry["exr"]:
            continue
        try:
            image = scene_render.read_image_file(os.path.join(out, entry["exr"]))[:, :, :3]
        except ProbeError as error:
            entry["error"] = f"cannot read the render back: {error}"
            continue
        if np.isfinite(image).all():
            linear[entry_key(entry)] = image
        else:
            entry["error"] = "the render holds NaN or infinite pixels"
    return linear


def measure(entry, image, reference, exposure, out):
    """An entry's picture, and its metrics and error picture against ``reference`` (None: not measured)."""
    entry.update(image=None, error_image=None, rmse=None, rel_mse=None, rel_mse_trimmed=None, mean_bias=None,
                 flip=None, irradiance_error=None)
    if image is None:
        return
    stem = os.path.splitext(entry["exr"])[0]
    entry["image"] = stem + ".png"
    write_png(os.path.join(out, entry["image"]), imaging.tone_map(image, exposure))
    if reference is not None and image.shape == reference.shape:
        entry.update(error_metrics(image, reference))
        entry["error_image"] = stem + "-error.png"
        write_png(os.path.join(out, entry["error_image"]), imaging.error_image(image, reference))


def draw_overlays(summary, lamp_entries, documents, out, stream):
    """The probe's regions and lamps, one PNG per way of placing them and N, into ``summary``'s overlays:
    {"median-cut" or "median-cut+horizon": {count: png}}; with the probe read, its size, sha256 and the
    irradiance error of its nine spherical-harmonic coefficients, the real-time baseline."""
    probe = summary["path"]
    world = world_in_blend(probe)
    try:
        if world is not None:  # made again here as the workers made it, where the lamps' regions lie
            radiance = scene_render.world_lighting_radiance(*world)
        else:
            radiance = prepare_radiance(scene_render.read_image_file(probe), name=probe)
    except (ProbeError, OSError, scene_render.RenderFailure) as error:
        summary["overlay_error"] = str(error)
        print(f"no region overlays for {probe}: {error}", file=stream)
        return
    summary.update(width=radiance.shape[1], height=radiance.shape[0], sha256=file_sha256(probe_file(probe)),
                   sh9_irradiance_error=sh9_irradiance_error(ProbeIrradiance(radiance), sh9_coefficients(radiance)))
    for entry in lamp_entries:
        regions = regions_key(entry)
        overlays = summary["overlays"].setdefault(regions, {})
        if str(entry["count"]) in overlays:  # another engine, shadow or reflection row of the same lamps
            continue
        path = os.path.join("probes", f"{summary['label']}-{regions}-n{entry['count']:03d}.png")
        os.makedirs(os.path.join(out, "probes"), exist_ok=True)
        light_set = light_set_from_document(documents[entry_key(entry)])
        write_png(os.path.join(out, path), overlay_png_pixels(radiance, light_set))
        overlays[str(entry["count"])] = path
