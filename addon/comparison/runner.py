"""The batch: which renders to make, making them (resumably), and turning them into numbers and pictures.

results.json in --out is the ledger. It is rewritten atomically after every render, so an
interrupted run loses at most the render in progress and the next run picks up from there.
Metrics, PNGs, overlays and the page are derived from the EXRs on every run, so they always
agree with the current reference.
"""

import hashlib
import os
import platform
import re
import sys
import time
from dataclasses import dataclass
from typing import Optional

import bpy
import numpy as np

from ..core.light_list import light_set_from_document, read_earlier_json, read_light_list, write_json_atomically
from ..core.overlay import overlay_png_pixels
from ..core.png import write_png
from ..core.probe import ProbeError, prepare_radiance
from ..core.probe_file import file_sha256, read_exr, read_probe_pixels
from . import imaging, report, scene as blender_scene
from .folder_lock import FolderInUse, FolderLock
from .metrics import error_metrics
from .options import DEFAULT_SCENE, DIFFUSE_ALBEDO, lamp_shadows, shadow_label

RESULTS = "results.json"
REFERENCE_SEED = 1
RENDER_SETTINGS = ("scene", "resolution", "rotation", "materials")
SETTING_DEFAULTS = {"materials": "scene"}  # for a results.json from before the setting existed
IDENTITY = ("probe", "engine", "method", "split", "horizon_split", "shadow_softness", "angle_scale", "reflections",
            "count", "samples")  # one render's key
ENGINE_NAMES = {"CYCLES": "Cycles", "EEVEE": "EEVEE"}


class OutFolderError(Exception):
    """--out holds a results.json that this run must not build on: made with other settings
    (mixing them would make the numbers meaningless), unreadable or not ours; or another run
    is using the folder."""


@dataclass(frozen=True)
class Variant:
    probe: str
    engine: str  # "CYCLES" or "EEVEE"; the reference is always Cycles
    method: str  # "reference", "world" or "lamps"
    count: Optional[int]  # lamps only
    samples: int  # Cycles path samples, EEVEE render samples
    split: Optional[str] = None  # lamps only: "median-cut" or "variance"
    horizon_split: Optional[bool] = None  # lamps only: whether the probe was cut at the horizon first
    shadow_softness: Optional[str] = None  # lamps only: "HARD", "REGION" or "SPREAD"
    angle_scale: Optional[float] = None  # REGION and SPREAD lamps only: the factor on each sun's angle
    reflections: Optional[str] = None  # lamps only: "world" (World in Reflections) or "lamps" (lamps only)

    @property
    def seed(self):
        """The reference's own seed: sharing its first samples would flatter the world renders' error."""
        return REFERENCE_SEED if self.method == "reference" else 0

    @property
    def key(self):
        return tuple(getattr(self, name) for name in IDENTITY)

    def describe(self, probe_name):
        what = self.method
        if self.method == "lamps":
            what = (f"{self.count} {self.split}{' horizon-split' if self.horizon_split else ''} lamps, "
                    f"{shadow_label(self.shadow_softness, self.angle_scale)}"
                    + (", lamps only" if self.reflections == "lamps" else ""))
        return f"{probe_name} {ENGINE_NAMES[self.engine]} {what}, {self.samples} spp"


def entry_key(entry):
    """The key of a results.json entry, equal to its Variant's key."""
    return tuple(entry[name] for name in IDENTITY)


def plan(options):
    """Every render the options ask for, each probe's reference first (the others are measured against it)."""
    variants = []
    for probe in options.hdri:
        variants.append(Variant(probe, "CYCLES", "reference", None, options.reference_samples))
        for engine in options.engines:
            world_samples = options.world_samples if engine == "CYCLES" else [options.samples]
            variants += [Variant(probe, engine, "world", None, samples) for samples in world_samples]
            variants += [Variant(probe, engine, "lamps", count, options.samples, split, horizon, softness, scale,
                                 reflections)
                         for split in options.lamp_methods for horizon in options.horizon_split
                         for softness, scale in lamp_shadows(options) for reflections in options.reflections
                         for count in options.counts]
    return variants


def probe_names(probes):
    """How tables and progress lines name each probe: its file name, or as much of its path as
    tells it from the others ("a/probes/sky.hdr" and "b/probes/sky.hdr")."""
    return {probe: "/".join(tail) for probe, tail in zip(probes, distinguishing_tails(probes, 1))}


def probe_labels(probes):
    """A file-name-safe label for each probe, unique even on a case-insensitive file system: its
    folder and name ("world-forest", "probulator-grace"), with more parent folders where two
    probes would share one, and a hash of the path where nothing else tells them apart."""
    stems = [os.path.splitext(probe)[0] for probe in probes]
    labels = [re.sub(r"[^A-Za-z0-9_.-]+", "_", "-".join(part for part in tail if part))
              for tail in distinguishing_tails(stems, 2)]
    folded = [label.lower() for label in labels]
    return {probe: label + (f"-{hashlib.sha1(probe.encode()).hexdigest()[:8]}" if folded.count(label.lower()) > 1
                            else "") for probe, label in zip(probes, labels)}


def distinguishing_tails(paths, shortest):
    """The last parts of each path: at least ``shortest``, and as many more as it takes for no
    other path to end the same way (ignoring case)."""
    folded = [os.path.normpath(path).lower().split(os.sep) for path in paths]
    tails = []
    for index, parts in enumerate(folded):
        others = [other for other_index, other in enumerate(folded) if other_index != index]
        length = min(shortest, len(parts))
        while length < len(parts) and any(other[-length:] == parts[-length:] for other in others):
            length += 1
        tails.append(os.path.normpath(paths[index]).split(os.sep)[-length:])
    return tails


def output_stem(variant, label):
    name = variant.method
    if variant.method == "lamps":
        shadows = ("hard" if variant.shadow_softness == "HARD"
                   else f"{variant.shadow_softness.lower()}-x{variant.angle_scale:g}")
        name = (f"{variant.method}-{variant.split}{'-horizon' if variant.horizon_split else ''}-{shadows}"
                f"{'-lamps-only' if variant.reflections == 'lamps' else ''}-n{variant.count:03d}")
    return os.path.join("renders", label, f"{variant.engine.lower()}-{name}-s{variant.samples:04d}")


class Ledger:
    """results.json: the renders made so far in one --out, with the settings they were made with."""

    def __init__(self, folder, settings, probes):
        self.path = os.path.join(folder, RESULTS)
        self.settings = settings
        self.probe_order = {probe: index for index, probe in enumerate(probes)}  # as given to --hdri
        self.document = {"scene": settings["scene"], "settings": settings, "probes": [], "renders": []}

    def load(self, force):
        """Take over the renders of an earlier run in the same folder (none with ``force``)."""
        if force or not os.path.isfile(self.path):
            return
        try:
            previous = read_earlier_json(self.path)
        except ValueError as error:
            raise OutFolderError(str(error)) from None
        if not is_results_document(previous):
            raise OutFolderError(f"{self.path} is not a results.json of this tool; pass --force to replace it "
                                 "or choose another --out")
        theirs = previous["settings"]
        differing = [name for name in RENDER_SETTINGS
                     if theirs.get(name, SETTING_DEFAULTS.get(name)) != self.settings[name]]
        if differing:
            shown = "; ".join(f"{name} {theirs.get(name)} here, {self.settings[name]} asked" for name in differing)
            raise OutFolderError(f"{self.path} holds renders made with other settings ({shown}); "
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
        """Every probe of this run and of the renders taken over, in --hdri order first."""
        return list(dict.fromkeys(list(self.probe_order) + [entry["probe"] for entry in self.document["renders"]]))

    def find(self, key):
        return next((entry for entry in self.document["renders"] if entry_key(entry) == key), None)

    def record(self, entry):
        renders = [old for old in self.document["renders"] if entry_key(old) != entry_key(entry)]
        renders.append(entry)
        renders.sort(key=lambda e: (self.probe_order.get(e["probe"], len(self.probe_order)), e["probe"],
                                    report.row_order(report.row_of(e)), e["count"] or 0, e["samples"]))
        self.document["renders"] = renders
        self.save()

    def save(self):
        write_json_atomically(self.path, self.document)


def is_results_document(document):
    """Whether a loaded results.json has the shape this runner writes (older versions included)."""
    return (isinstance(document, dict) and isinstance(document.get("settings"), dict)
            and isinstance(document.get("renders"), list)
            and all(isinstance(entry, dict) and {"probe", "method", "count", "samples", "exr"} <= set(entry)
                    for entry in document["renders"]))


def upgraded(entry, settings):
    """An entry of an older results.json with the fields of a variant's identity added: lamps were all
    median-cut before --lamp-methods, all had the run's one --shadow-softness (angle scale 1) before
    shadows were variants, and every render was the run's one --engine, without a horizon split, with
    the run's --world-in-reflections, before those were variants."""
    lamps = entry["method"] == "lamps"
    softness = settings.get("shadow_softness", "HARD")
    reflections = "world" if settings.get("world_in_reflections") else "lamps"
    defaults = {"engine": settings.get("engine", "CYCLES"), "split": "median-cut" if lamps else None,
                "horizon_split": False if lamps else None, "shadow_softness": softness if lamps else None,
                "angle_scale": 1.0 if lamps and softness == "REGION" else None,
                "reflections": reflections if lamps else None, "engine_settings": None}
    return {**defaults, **entry}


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


def render_variant(variant, options, out, label, threads=0):
    """Render one variant from a fresh load of the scene into renders/``label``/; its results.json
    entry (without metrics). ``threads``: the render threads, 0 for the scene's own setting."""
    scene = blender_scene.open_scene(options.scene)
    blender_scene.set_probe(scene, variant.probe, options.rotation)
    if options.materials == "diffuse":
        blender_scene.make_materials_diffuse(scene, DIFFUSE_ALBEDO)
    blender_scene.configure_render(scene, variant.engine, variant.samples, options.resolution_percent,
                                   variant.seed, threads)
    stem = output_stem(variant, label)
    os.makedirs(os.path.dirname(os.path.join(out, stem)), exist_ok=True)  # the lamps' list comes before the EXR
    entry = {"seed": variant.seed, "error": None}
    if variant.method == "lamps":
        seconds, document = blender_scene.add_lamps(scene, variant.count, variant.split, variant.horizon_split,
                                                    variant.shadow_softness, variant.angle_scale,
                                                    keep_glossy=variant.reflections == "world")
        entry.update(setup_seconds=round(seconds, 3), lights=stem + ".json")
        write_json_atomically(os.path.join(out, entry["lights"]), document)
    entry["engine_settings"] = blender_scene.engine_settings(scene)
    seconds = blender_scene.render_exr(scene, os.path.join(out, stem + ".exr"))
    entry.update(render_seconds=round(seconds, 3), exr=stem + ".exr")
    return entry


def attempt_render(variant, options, out, label, threads=0):
    """render_variant's fields and None, or no fields and why it failed: a failed variant must not cost
    the others."""
    try:
        return render_variant(variant, options, out, label, threads), None
    except blender_scene.RenderFailure as error:
        return {}, str(error)
    except Exception as error:
        return {}, f"{type(error).__name__}: {error}"


def new_entry(variant, resolution):
    return {"probe": variant.probe, "engine": variant.engine, "method": variant.method, "split": variant.split,
            "horizon_split": variant.horizon_split, "shadow_softness": variant.shadow_softness,
            "angle_scale": variant.angle_scale, "reflections": variant.reflections, "count": variant.count,
            "samples": variant.samples, "seed": variant.seed, "resolution": resolution, "engine_settings": None,
            "render_seconds": None,
            "setup_seconds": None, "lights": None, "image": None, "exr": None, "error_image": None,
            "rmse": None, "rel_mse": None, "rel_mse_trimmed": None, "mean_bias": None, "flip": None,
            "irradiance_error": None, "error": None}


def run(options, stream=sys.stderr):
    """Make every missing render, then the metrics, pictures and page; 0 if all renders exist, else 1.
    One run at a time per --out: a second is refused (OutFolderError) while the first holds the folder."""
    try:
        with FolderLock(options.out):
            return run_in_locked_folder(options, stream)
    except FolderInUse as error:
        raise OutFolderError(str(error)) from None


def run_in_locked_folder(options, stream):
    if options.scene is None:
        options.scene = bpy.data.filepath or DEFAULT_SCENE
    scene = blender_scene.open_scene(options.scene)
    blender_scene.configure_render(scene, "CYCLES", options.reference_samples, options.resolution_percent)
    resolution = blender_scene.render_resolution(scene)
    settings = {"scene": options.scene, "engines": options.engines, "resolution": resolution,
                "resolution_percent": options.resolution_percent, "rotation": list(options.rotation),
                "materials": options.materials,
                "blender": bpy.app.version_string, "cpu_count": os.cpu_count(),
                "machine": f"{platform.system()} {platform.machine()} {platform.processor()}".strip()}
    ledger = Ledger(options.out, settings, options.hdri)
    ledger.load(options.force)
    blender_scene.remove_stale_renders(os.path.join(options.out, "renders"))
    wanted = plan(options)
    todo = [v for v in wanted if options.force or not ledger.done(v, options.out)]
    print(f"{len(todo)} of {len(wanted)} renders to make at {resolution[0]}x{resolution[1]} with "
          f"{' and '.join(ENGINE_NAMES[e] for e in options.engines)} ({len(wanted) - len(todo)} already in "
          f"{ledger.path})", file=stream, flush=True)
    labels = probe_labels(ledger.probes())
    progress = Progress(todo, probe_names(ledger.probes()), stream)
    if options.workers or options.scheduler:
        if todo:
            from .distributed import render_on_cluster

            render_on_cluster(todo, options, ledger, labels, progress, resolution, stream)
    else:
        for index, variant in enumerate(todo):
            entry = new_entry(variant, resolution)
            start = time.perf_counter()
            fields, failure = attempt_render(variant, options, options.out, labels[variant.probe])
            entry.update(fields, error=failure)
            ledger.record(entry)
            progress.report(index, variant, entry["render_seconds"] or time.perf_counter() - start, failure)
    finish(ledger, options, stream)
    print_summary(ledger.document["renders"], stream)
    failed = [e for e in ledger.document["renders"] if e["error"]]
    if failed:
        print(f"{len(failed)} render(s) failed; see {ledger.path}", file=stream)
    print(f"report: {os.path.join(options.out, report.PAGE)}", file=stream)
    return 1 if failed else 0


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
        print(f"{names[e['probe']]:<{width}} {report.row_name(report.row_of(e)):<40} {n:>4} "
              f"{e['render_seconds']:>8.1f} {e['rel_mse']:>9.3g} {e['rel_mse_trimmed']:>9.3g}"
              + (f" {'-' if e['flip'] is None else format(e['flip'], '.3f'):>6}" if flip else "")
              + f" {'-' if irradiance is None else format(irradiance['rms'], '.2%'):>8}  {bias}", file=stream)


def finish(ledger, options, stream):
    """Metrics against each probe's reference, PNGs with one exposure per probe, overlays, the page."""
    out = options.out
    renders = ledger.document["renders"]
    probes = []
    labels, names = probe_labels(ledger.probes()), probe_names(ledger.probes())
    for probe in dict.fromkeys(entry["probe"] for entry in renders):
        entries = [e for e in renders if e["probe"] == probe]
        probes.append(finish_probe(probe, entries, out, stream, labels[probe], names[probe]))
    ledger.document["probes"] = probes
    ledger.save()
    report.write_page(out, ledger.document)


def finish_probe(probe, entries, out, stream, label, name):
    """Measure, picture and summarise one probe's renders; the probe's entry in results.json
    (``label`` names its files, ``name`` is how the page shows it)."""
    linear = {}
    for entry in entries:
        if entry["error"] is None and entry["exr"]:
            try:
                image = read_exr(os.path.join(out, entry["exr"]))
            except ProbeError as error:
                entry["error"] = f"cannot read the render back: {error}"
                continue
            if np.isfinite(image).all():  # results.json holds no NaN: such a render is a failure, made again
                linear[entry_key(entry)] = image
            else:
                entry["error"] = "the render holds NaN or infinite pixels"
    reference_entry = next((e for e in entries if e["method"] == "reference" and entry_key(e) in linear), None)
    reference = linear[entry_key(reference_entry)] if reference_entry else None
    # Without a reference, the first picture sets the exposure: still one for all of them.
    exposure = imaging.display_exposure(next(iter(linear.values())) if reference is None else reference) \
        if linear else 1.0
    for entry in entries:
        image = linear.get(entry_key(entry))
        entry.update(image=None, error_image=None, rmse=None, rel_mse=None, rel_mse_trimmed=None, mean_bias=None,
                     flip=None, irradiance_error=None)
        if image is None:
            continue
        stem = os.path.splitext(entry["exr"])[0]
        entry["image"] = stem + ".png"
        write_png(os.path.join(out, entry["image"]), imaging.tone_map(image, exposure))
        if reference is not None and entry is not reference_entry and image.shape == reference.shape:
            entry.update(error_metrics(image, reference))
            entry["error_image"] = stem + "-error.png"
            write_png(os.path.join(out, entry["error_image"]), imaging.error_image(image, reference))
    # the lamps exactly as the operator made them, with its irradiance error (the same for every shadow row)
    documents = {entry_key(e): read_light_list(os.path.join(out, e["lights"]))
                 for e in entries if e["method"] == "lamps" and e["image"] and e["lights"]}
    for entry in entries:
        if entry_key(entry) in documents:
            entry["irradiance_error"] = documents[entry_key(entry)].get("irradiance_error")
    # overlays: {"median-cut" or "median-cut+horizon": {count: png}}
    summary = {"path": probe, "label": label, "name": name, "exposure": exposure, "overlays": {},
               "reference": reference_entry["image"] if reference_entry else None}
    try:
        radiance = prepare_radiance(read_probe_pixels(probe), name=probe)
    except (ProbeError, OSError) as error:
        summary["overlay_error"] = str(error)
        print(f"no region overlays for {probe}: {error}", file=stream)
        return summary
    summary.update(width=radiance.shape[1], height=radiance.shape[0], sha256=file_sha256(probe))
    for entry in (e for e in entries if entry_key(e) in documents):
        regions = report.regions_key(entry)
        overlays = summary["overlays"].setdefault(regions, {})
        if str(entry["count"]) in overlays:  # another engine, shadow or reflection row of the same lamps
            continue
        path = os.path.join("probes", f"{label}-{regions}-n{entry['count']:03d}.png")
        os.makedirs(os.path.join(out, "probes"), exist_ok=True)
        light_set = light_set_from_document(documents[entry_key(entry)])
        write_png(os.path.join(out, path), overlay_png_pixels(radiance, light_set))
        overlays[str(entry["count"])] = path
    return summary
