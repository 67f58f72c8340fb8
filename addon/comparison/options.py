"""Command-line options of the comparison runner, checked before anything is rendered.

Every mistake ends the program with one line on stderr and exit status 2, so a typo costs
seconds, not a half-finished batch.
"""

import argparse
import math
import os
import sys
import tempfile

from ..arguments import OneLineParser, angle_scale, choice_of, percent, positive_int
from ..blender.scene_render import (RenderFailure, blend_world_names, check_world, open_scene, read_image_file,
                                     write_sky_worlds)
from ..cluster import add_cluster_options, cluster_option_problem
from ..core.extract import count_problem
from ..core.fit_lights import MAX_FIT_LIGHTS
from ..core.probe import ProbeError, prepare_radiance
from .model import (DEFAULT_ANGLE_SCALE, DEFAULT_HORIZON_SPLIT, DEFAULT_SHADOWS, DIFFUSE_ALBEDO, ENGINES,
                    HORIZON_SPLITS, LAMP_METHODS, MATERIALS, REFLECTIONS, SHADOWS, world_in_blend, world_probe_name)

DEFAULT_PROBES = ("forest.exr", "sunset.exr")  # bundled with every Blender: runs on a fresh machine
REPO_ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
DEFAULT_SCENE = os.path.join(REPO_ROOT, "blend_scenes", "course_scene.blend")

DESCRIPTION = """\
Render a scene lit by each world HDRI (Cycles' own importance sampling, at several sample
counts) and by median-cut sun-lamp constellations of several sizes, time every render, measure
each against a converged reference of the same probe, and write results.json, linear EXRs,
tone-mapped PNGs, false-colour error images and index.html into --out.

Runs either inside Blender:
  blender --background blend_scenes/course_scene.blend --python addon/compare.py -- [options]
or with the bpy module:
  python addon/compare.py --scene blend_scenes/course_scene.blend [options]
"""

EPILOG = """\
The defaults (two probes, 18 Cycles renders at 300x166) take about 6 minutes on 2 CPU cores,
most of it the two 1024-spp references. Progress lines go to stderr, Blender's own log to stdout.

Renders already in --out/results.json are reused, so an interrupted run resumes and running
the same command again only rebuilds the metrics, pictures and page. Failed renders are
retried. A render that fails is recorded in results.json and the page, the run goes on, and
the exit status is then 1 (2 for bad options).

Hard against region-size shadows: every --shadow-softness, and for region every --angle-scales,
is a row of lamp renders of its own (about 3 minutes on 2 CPU cores):
  python addon/compare.py --counts 16 64 256 --shadow-softness hard region --angle-scales 1 0.5 \\
      --samples 64 --world-samples 16 --reference-samples 2048 --resolution-percent 25 \\
      --out out/compare-shadows

EEVEE beside Cycles, measured against the same Cycles references (EEVEE draws on the CPU
through Mesa's llvmpipe where there is no GPU: about 15 minutes on 2 CPU cores):
  python addon/compare.py --engines CYCLES EEVEE --counts 16 64 --out out/compare-eevee

Lamp placement apart from reflections (every material a grey Lambertian):
  python addon/compare.py --materials diffuse --counts 16 64 --world-samples 4 16 64 \\
      --out out/compare-diffuse

Full-quality run (600x333, about an hour on 2 CPU cores):
  python addon/compare.py --resolution-percent 100 --samples 64 --reference-samples 2048 \\
      --out out/compare-full
"""


class OptionError(Exception):
    """A bad option; the message is the whole line shown to the user."""


engine_name = choice_of(ENGINES, "engine")


class SingleEngine(argparse.Action):
    """--engine X: the older spelling of --engines X."""

    def __call__(self, parser, namespace, value, option_string=None):
        setattr(namespace, self.dest, [value])


def build_parser():
    parser = OneLineParser(prog="compare", description=DESCRIPTION, epilog=EPILOG,
                           formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--scene", metavar="BLEND",
                        help="scene to render (default: the file Blender has open, else "
                             "blend_scenes/course_scene.blend); its world must have an Environment Texture")
    parser.add_argument("--hdri", nargs="+", metavar="PATH",
                        help="lat-long probes (EXR, Radiance .hdr or any image Blender reads) to compare, each in "
                             "turn as the world, each checked before anything renders (default: Blender's bundled "
                             f"{' and '.join(DEFAULT_PROBES)})")
    parser.add_argument("--world", nargs="+", metavar="FILE.blend:WORLD",
                        help="worlds of .blend files to compare as they are (a Sky Texture, a procedural or graded "
                             "world: the lamps bake it first), each in turn as the scene's world, beside any --hdri")
    parser.add_argument("--sky", nargs=2, type=float, action="append", metavar=("ELEVATION", "ROTATION"),
                        help="a world of Blender's physical Sky Texture with its sun at ELEVATION degrees above the "
                             "horizon, turned ROTATION degrees about the up axis (written to OUT/worlds/sky.blend); "
                             "repeat for several suns, e.g. --sky 20 45 --sky 60 0")
    parser.add_argument("--counts", nargs="+", type=positive_int, default=[4, 16, 64, 256], metavar="N",
                        help="lamp constellation sizes (default: 4 16 64 256)")
    parser.add_argument("--lamp-methods", nargs="+", choices=LAMP_METHODS, default=["median-cut"],
                        metavar="METHOD",
                        help="how the probe is split into one region per lamp: median-cut (Debevec 2006) "
                             "and/or variance (Viriyothai & Debevec 2009); each is a row of lamp renders "
                             "(default: median-cut)")
    parser.add_argument("--samples", type=positive_int, default=16, metavar="SPP",
                        help="samples per pixel of the lamp renders, in each engine: Cycles path samples; EEVEE "
                             "render (anti-aliasing) samples, also those of its one world-lit render (default: "
                             "16; Blender's own EEVEE default is 64)")
    parser.add_argument("--world-samples", nargs="+", type=positive_int, default=[4, 16, 64, 256],
                        metavar="SPP",
                        help="samples per pixel of the renders lit by the world HDRI itself, the analogue "
                             "of pbrt's N environment-light samples (default: 4 16 64 256)")
    parser.add_argument("--reference-samples", type=positive_int, default=1024, metavar="SPP",
                        help="samples per pixel of each probe's reference, a world-lit render taken as "
                             "converged (default: 1024)")
    parser.add_argument("--resolution-percent", type=percent, default=50, metavar="P",
                        help="render size as a percentage of the scene's (600x333 for the course "
                             "scene; default: 50)")
    parser.add_argument("--engines", nargs="+", type=engine_name, default=["CYCLES"], metavar="ENGINE",
                        help="render engines, each a group of rows measured against the same Cycles reference: "
                             "CYCLES (path tracing on the CPU: the world HDRI at each --world-samples, and the "
                             "lamps) and/or EEVEE (rasterised: the world HDRI with EEVEE's own world lighting and "
                             "its default sun extraction, and the lamps with shadows from EEVEE's shadow maps; "
                             "EEVEE draws through the GPU, or Mesa's llvmpipe on the CPU where there is none); "
                             "default: CYCLES")
    parser.add_argument("--engine", type=engine_name, dest="engines", action=SingleEngine,
                        help="one render engine: the same as --engines ENGINE")
    parser.add_argument("--rotation", nargs=3, type=float, default=[0.0, 0.0, 0.0],
                        metavar=("X", "Y", "Z"),
                        help="turn every probe by this XYZ Euler rotation in degrees, through the world's "
                             "Mapping node (default: 0 0 0, as in the course)")
    parser.add_argument("--horizon-split", nargs="+", choices=HORIZON_SPLITS, default=[DEFAULT_HORIZON_SPLIT],
                        metavar="YES/NO",
                        help="whether the probe is cut along the world's horizon before the lamps' regions are "
                             "made (yes, no, or both as rows of their own; default: the add-on's, "
                             f"{DEFAULT_HORIZON_SPLIT}); needs a --rotation about Z only")
    parser.add_argument("--shadow-softness", nargs="+", type=choice_of(SHADOWS, "shadow rule"),
                        default=[DEFAULT_SHADOWS], metavar="SHADOWS",
                        help="the lamps' shadows, each a row of lamp renders per --lamp-methods: hard (angle 0, "
                             "as in Debevec's paper), region (each sun as wide as its part of the sky) and/or "
                             "spread (each sun as wide as the cone its part of the sky's light is spread over), "
                             f"the last two times each --angle-scales (any case; default: {DEFAULT_SHADOWS})")
    parser.add_argument("--angle-scales", nargs="+", type=angle_scale, metavar="S",
                        help="factors on the region and spread suns' angles, one row of lamp renders each "
                             f"(default: {DEFAULT_ANGLE_SCALE:g}; hard shadows have none)")
    parser.add_argument("--reflections", nargs="+", choices=REFLECTIONS, default=["world"],
                        help="what glossy surfaces reflect in the lamp renders, each a row of its own: world (the "
                             "world HDRI, as the add-on's World in Reflections; the lamps then light diffuse "
                             "surfaces only) and/or lamps (the world is seen by the camera only and the lamps do "
                             "all the lighting, mirrors included); default: world")
    parser.add_argument("--materials", choices=MATERIALS, default="scene",
                        help="scene (the scene's own materials) or diffuse (every material a grey Lambertian "
                             f"of albedo {DIFFUSE_ALBEDO:g}: judges where the lamps are, apart from reflections, "
                             "which the median cut is not made for; default: scene)")
    parser.add_argument("--out", default=os.path.join("out", "compare"), metavar="DIR",
                        help="folder for results.json, images and index.html (default: out/compare)")
    parser.add_argument("--force", action="store_true",
                        help="render everything again instead of reusing results already in --out")
    add_cluster_options(parser, "render", "renders")
    return parser



def parse_options(argv, default_probe_folder=None, default_scene=None):
    """Parsed and checked options; exits with one line on stderr when something is wrong.

    ``default_probe_folder`` is Blender's bundled studio-light folder, used when --hdri is absent;
    ``default_scene`` the file Blender has open, used when --scene is absent (else DEFAULT_SCENE).
    """
    parser = build_parser()
    options = parser.parse_args(argv)
    try:
        check_options(options, default_probe_folder, default_scene)
    except OptionError as error:
        parser.error(str(error))
    return options


def check_options(options, default_probe_folder, default_scene):
    worlds, skies = options.world or [], options.sky or []
    if options.hdri is None and (worlds or skies):
        options.hdri = []
    elif options.hdri is None:
        if default_probe_folder is None:
            raise OptionError("no --hdri given and no bundled Blender HDRIs to fall back on")
        options.hdri = [os.path.join(default_probe_folder, name) for name in DEFAULT_PROBES]
    options.hdri = [os.path.abspath(path) for path in options.hdri]
    for path in options.hdri:
        check_file("--hdri", path, "an image file")
    check_distinct_files(options.hdri)
    options.scene = os.path.abspath(options.scene or default_scene or DEFAULT_SCENE)
    check_file("--scene", options.scene, "a .blend file")
    if not all(math.isfinite(angle) for angle in options.rotation):
        raise OptionError(f"--rotation: {' '.join(f'{a:g}' for a in options.rotation)} is not three finite angles")
    if any(options.rotation) and (worlds or skies):
        raise OptionError("--rotation turns the --hdri probes through the scene's Mapping node; a --world keeps "
                          "its own orientation and a --sky has its ROTATION: compare them in a run of their own")
    worlds = [check_world_option(world) for world in worlds]
    check_distinct_worlds(worlds)
    for elevation, rotation in skies:
        if not (-90.0 <= elevation <= 90.0 and math.isfinite(rotation)):
            raise OptionError(f"--sky {elevation:g} {rotation:g}: the elevation must be between -90 and 90 degrees "
                              "and the rotation a finite number of degrees")
    options.counts = sorted(set(options.counts))
    options.lamp_methods = [m for m in LAMP_METHODS if m in options.lamp_methods]
    limited = [m for m in options.lamp_methods if any(count_problem(m, n) for n in options.counts)]
    if limited:
        raise OptionError(f"--lamp-methods {limited[0]} places at most {MAX_FIT_LIGHTS} lamps: leave "
                          f"{' '.join(str(n) for n in options.counts if count_problem(limited[0], n))} out of --counts")
    options.shadow_softness = [s for s in SHADOWS if s in options.shadow_softness]
    if options.angle_scales is None:
        options.angle_scales = [DEFAULT_ANGLE_SCALE]
    elif options.shadow_softness == ["hard"]:
        raise OptionError("--angle-scales: only region and spread shadows have an angle to scale "
                          "(add --shadow-softness region or spread)")
    options.engines = [e for e in ENGINES if e in options.engines]
    options.reflections = [r for r in REFLECTIONS if r in options.reflections]
    options.horizon_split = [HORIZON_SPLITS[h] for h in HORIZON_SPLITS if h in options.horizon_split]
    options.angle_scales = sorted(set(options.angle_scales), reverse=True)
    options.world_samples = sorted(set(options.world_samples))
    problem = cluster_option_problem(options)
    if problem:
        raise OptionError(problem)
    for path in options.hdri:
        check_probe(path, options.counts[-1])
    for probe in options.hdri[:1] + worlds:
        check_scene(options.scene, probe, options.rotation)
    options.out = os.path.abspath(options.out)
    check_writable_folder(options.out)
    skies = sky_worlds(skies, os.path.join(options.out, "worlds", "sky.blend")) if skies else []
    for probe in skies:
        check_scene(options.scene, probe, options.rotation)
    options.probes = options.hdri + worlds + skies


def check_file(option, path, kind):
    """Refuse a path that is no file, saying whether it is a folder or nothing at all."""
    if os.path.isdir(path):
        raise OptionError(f"{option}: {path} is a folder, not {kind}")
    if not os.path.isfile(path):
        raise OptionError(f"{option}: no such file: {path}")


def check_distinct_files(paths):
    """Refuse a probe given twice, also under another name (a link, a hard link, another spelling): its
    renders would be made twice and one row would hide the other."""
    for index, path in enumerate(paths):
        earlier = next((other for other in paths[:index] if os.path.samefile(other, path)), None)
        if earlier == path:
            raise OptionError(f"--hdri: {path} is given twice")
        if earlier is not None:
            raise OptionError(f"--hdri: {path} is the same file as {earlier}")


def check_world_option(world):
    """The probe of a --world FILE.blend:WORLD, its file made absolute; OptionError where it names no such world."""
    found = world_in_blend(world)
    if found is None:
        raise OptionError(f"--world: {world} is not FILE.blend:WORLD (a .blend file, a colon and a world's name)")
    path = os.path.abspath(found[0])
    check_file("--world", path, "a .blend file")
    try:
        names = blend_world_names(path)
    except RenderFailure as failure:
        raise OptionError(f"--world: {failure}") from None
    if found[1] not in names:
        raise OptionError(f"--world: {path} has no world '{found[1]}'"
                          + (f"; it has {', '.join(repr(name) for name in names)}" if names else "; it has none"))
    return world_probe_name(path, found[1])


def check_distinct_worlds(worlds):
    """Refuse a world given twice, also through another name of its .blend file."""
    for index, world in enumerate(worlds):
        path, name = world_in_blend(world)
        for other in worlds[:index]:
            other_path, other_name = world_in_blend(other)
            if other_name == name and os.path.samefile(other_path, path):
                raise OptionError(f"--world: {world} is given twice" if other == world else
                                  f"--world: {world} is the same world as {other}")


def sky_worlds(skies, path):
    """The probes of the --sky suns (elevation, rotation), written as worlds of the .blend file at ``path``."""
    names = list(dict.fromkeys(f"Sky e{elevation:g} r{rotation:g}" for elevation, rotation in skies))
    suns = {f"Sky e{elevation:g} r{rotation:g}": (elevation, rotation) for elevation, rotation in skies}
    try:
        os.makedirs(os.path.dirname(path), exist_ok=True)
        write_sky_worlds(path, [(name, *suns[name]) for name in names])
    except OSError as error:
        raise OptionError(f"--sky: cannot write {path} ({error.strerror or error})") from None
    return [world_probe_name(path, name) for name in names]


def check_scene(path, probe, rotation):
    """Refuse a scene that Blender cannot open, or whose world cannot hold ``probe`` or give the lamps their
    light: every render, or every lamp render, would fail on it."""
    try:
        scene = open_scene(path)
    except RenderFailure as failure:
        raise OptionError(f"--scene: {path}: {failure}") from None
    world = world_in_blend(probe)
    try:
        check_world(scene, world or probe, rotation)
    except (RenderFailure, ProbeError) as failure:
        raise OptionError(f"--world: {probe}: {failure}" if world else f"--scene: {path}: {failure}") from None


def check_probe(path, most_lamps):
    """Refuse a probe that the lamps cannot be made from, before anything renders (every lamp render would
    fail on it): read whole, as the add-on reads a world's image (a damaged file fails here, not once per
    render), 2:1, validated as the add-on validates it (finite, not black), and a pixel for each lamp."""
    try:
        pixels = read_image_file(path)
        height, width = pixels.shape[:2]
        if width != 2 * height:
            raise ProbeError(f"{path}: {width}x{height} is not a 2:1 lat-long (equirectangular) image, "
                             "which the lamps need")
        prepare_radiance(pixels, name=path)
    except (ProbeError, OSError) as error:
        raise OptionError(f"--hdri: {error}") from None
    if most_lamps > width * height:
        raise OptionError(f"--counts: {path} is {width}x{height}, too small for {most_lamps} lamps "
                          f"(at most {width * height}, one a pixel)")


def check_writable_folder(folder):
    """Create ``folder`` if needed and prove a file can be written in it."""
    try:
        os.makedirs(folder, exist_ok=True)
        with tempfile.TemporaryFile(dir=folder):
            pass
    except OSError as error:
        raise OptionError(f"--out: cannot write to {folder} ({error.strerror or error})") from None


def script_arguments(argv=None, inside_blender=False):
    """The runner's own arguments: after ``--`` inside Blender, all of them under plain Python."""
    argv = sys.argv if argv is None else argv
    if "--" in argv:
        return argv[argv.index("--") + 1:]
    return [] if inside_blender else argv[1:]
