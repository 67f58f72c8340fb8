"""``python -m addon extract-many FOLDER -n 64 --out DIR``: a light list for every probe of a library.

Every ``.exr``, ``.hdr`` and ``.pic`` file under FOLDER is a probe (DIR, where it lies inside FOLDER, is
not searched). Its light list goes to DIR under the same relative path (``sky/noon.exr`` ->
``DIR/sky/noon.json``, with ``noon-regions.png`` for --overlay), renamed only where that name would be
another's (``output_stems``). ``DIR/summary.json`` is the ledger, with ``DIR/summary.csv`` beside it,
rewritten whole as probes finish (at most once a second and for at most SUMMARY_SHARE of the run, since
both grow with the library) and at the end, also after Ctrl+C; a run killed outright may leave the light
lists of its last second unlisted, and the next run makes them again. A probe whose entry has the same
source hash and settings, and whose outputs are there, is skipped, so an interrupted run resumes and a
second run does nothing. What the ledger says an earlier run wrote for a probe that is gone, or under
another name or format, is removed, so the summary describes what DIR holds. A probe that cannot be read
as one is listed there and at the end, and the others go on (it is tried again only when the file or the
settings change). With --workers or --scheduler every probe is a Dask task that gets the file's bytes
from the cluster; the client alone writes DIR.
"""

import collections
import contextlib
import csv
import dataclasses
import io
import itertools
import logging
import os
import signal
import socket
import stat
import sys
import threading
import time
import unicodedata

from . import cluster
from .arguments import OneLineParser, positive_int
from .core.color import luminance
from .core.extract import count_problem
from .core.light_formats import FORMATS, unavailable_reason, write_light_list
from .core.output_file import write_bytes_atomically
from .core.overlay import overlay_png_pixels
from .core.parallel import limit_threads, thread_count
from .core.pipeline import ExtractionOptions, probe_file_lights
from .core.png import png_bytes
from .core.probe import ProbeError
from .core.probe_file import file_sha256, require_utf8_path
from .extract import add_extraction_options
from .ledger import LOCK_NAME, Ledger, LedgerError

PROG = "python -m addon extract-many"
HELP = "a light list for every probe under a folder, resumably, on a Dask cluster if asked"

PROBE_SUFFIXES = (".exr", ".hdr", ".pic")  # all four characters long: a name's last four tell
SUMMARY_JSON, SUMMARY_CSV = "summary.json", "summary.csv"
SUMMARY_INTERVAL = 1.0  # seconds at least between two rewrites of the summaries
SUMMARY_SHARE = 0.05  # the most of a run spent rewriting them (they grow with the library: O(n^2) if every probe did)
RUN_FILES = (SUMMARY_JSON, SUMMARY_CSV, LOCK_NAME)  # at the top of DIR: no output may take their names
OVERLAY_SUFFIX = "-regions.png"
# Every name an output may end in. None is a probe suffix (so DIR inside FOLDER holds no probe of ours),
# and none ends another, so that two different stems never give one output name.
OUTPUT_SUFFIXES = tuple(light_format.suffixes[0] for light_format in FORMATS.values()) + (OVERLAY_SUFFIX,)
RENAMED_FOLDER = "-folder"  # appended to a top folder of probes that has a run file's name
LEDGER_FORMAT = "median-cut-lights-library"
CSV_COLUMNS = ("probe", "status", "width", "height", "lights", "irradiance_error_rms", "irradiance_error_max",
               "total_irradiance", "total_r", "total_g", "total_b", "seconds", "output", "overlay", "sha256", "error")
INTERRUPTED = 130  # the exit status of a run stopped by Ctrl+C, as a shell gives it


class LibraryError(Exception):
    """FOLDER cannot be used as asked; the message is the whole line shown (exit 2)."""


class OutputError(Exception):
    """One probe's output cannot be written; the message names the file (the probe is tried again next run)."""


def build_parser(prog=PROG):
    parser = OneLineParser(
        prog=prog,
        description="Split every .exr, .hdr and .pic probe under FOLDER into N lights and write each light list to "
                    "DIR under the probe's relative path, with DIR/summary.csv and DIR/summary.json: each probe's "
                    "irradiance error, total irradiance and time. Probes done before with the same file and "
                    "settings are skipped; bad probes are listed and the rest go on (exit status 1 if any).",
        epilog=f"Example: {PROG} ../shared/hdri -n 64 --out out/library --workers 2")
    parser.add_argument("folder", metavar="FOLDER", help="the folder to search (with its subfolders) for probes")
    parser.add_argument("-n", "--count", type=positive_int, default=64,
                        help="number of lights per probe, 1 to the probe's pixel count (default 64)")
    parser.add_argument("--out", required=True, metavar="DIR", help="the folder for the light lists and summaries")
    parser.add_argument("--format", choices=sorted(FORMATS), default="json",
                        help="light-list JSON (default), USD (.usda, needs usd-core) or glTF (.gltf)")
    parser.add_argument("--overlay", action="store_true", help="also write each probe's regions as NAME-regions.png")
    parser.add_argument("--force", action="store_true", help="extract every probe again, whatever DIR holds")
    add_extraction_options(parser)
    cluster.add_cluster_options(parser, "probe", "probes")
    return parser


def main(argv=None, prog=PROG):
    """Bad options, folders or clusters: one line and exit 2, as argparse's own mistakes."""
    arguments = build_parser(prog).parse_args(argv)
    try:
        problem = (cluster.cluster_option_problem(arguments) or format_problem(arguments.format)
                   or count_problem(arguments.method, arguments.count))
        if problem:
            raise cluster.ClusterError(problem)
        return run(arguments)
    except (cluster.ClusterError, LibraryError, LedgerError) as error:
        print(f"{prog}: error: {error}", file=sys.stderr)
        return 2


def format_problem(key):
    reason = unavailable_reason(key)
    return f"--format {key}: {reason}" if reason else None


def find_probes(folder, out):
    """The probe files under ``folder``, as sorted relative paths with "/" between folders; the folder
    ``out`` (DIR, which exists), where it lies below ``folder``, is not searched."""
    skipped = os.stat(out)
    found = []
    for parent, folders, names in os.walk(folder):
        folders[:] = [name for name in folders if not same_file(os.path.join(parent, name), skipped)]
        found += [os.path.relpath(os.path.join(parent, name), folder).replace(os.sep, "/") for name in names
                  if name[-4:].lower() in PROBE_SUFFIXES]
    return sorted(found)


def same_file(path, found):
    """Whether ``path`` is the file or folder of os.stat result ``found``."""
    try:
        here = os.stat(path)
    except OSError:
        return False
    return (here.st_dev, here.st_ino) == (found.st_dev, found.st_ino)


def name_key(name):
    """What a file system that ignores case and Unicode normalization (macOS's, Windows') sees of ``name``:
    two names of one key may be one file (canonical caseless matching, the Unicode Standard's section 3.13)."""
    return unicodedata.normalize("NFD", unicodedata.normalize("NFD", name).casefold())


RUN_FILE_KEYS = frozenset(name_key(name) for name in RUN_FILES)


def output_stems(probes):
    """{probe: the path of its outputs in DIR, less their suffix}, no two of which can name one file, even
    where case is ignored: the probe's relative path less its suffix (``sky/noon``) where no other probe's
    outputs, folder of outputs or run file (summary.json…) would share a name with its outputs; else the
    first free one of ``sky/noon-exr``, ``sky/noon-exr-2``, ``sky/noon-exr-3`` … in the probes' order. A
    top folder named as a run file (``summary.json/x.hdr``) becomes ``summary.json-folder``. Every suffix
    of OUTPUT_SUFFIXES is reserved for each stem, so a probe's stem is the same for every --format and
    --overlay."""
    plain = {probe: plain_stem(probe) for probe in sorted(probes)}
    taken = set(RUN_FILE_KEYS)
    for stem in plain.values():
        folders = stem.split("/")[:-1]
        taken.update(name_key("/".join(folders[:end])) for end in range(1, len(folders) + 1))
    uses = collections.Counter(key for stem in plain.values() for key in output_keys(stem))
    stems = {probe: stem for probe, stem in plain.items()
             if not output_keys(stem) & taken and all(uses[key] == 1 for key in output_keys(stem))}
    for stem in stems.values():
        taken |= output_keys(stem)
    for probe in plain:
        if probe not in stems:
            first = f"{plain[probe]}-{probe[-3:]}"
            stems[probe] = next(stem for stem in itertools.chain([first], (f"{first}-{n}" for n in itertools.count(2)))
                                if not output_keys(stem) & taken)
            taken |= output_keys(stems[probe])
    return {probe: stems[probe] for probe in probes}


def plain_stem(probe):
    """The probe's relative path less its suffix, its top folder renamed where it has a run file's name."""
    *folders, name = probe.split("/")
    if folders and name_key(folders[0]) in RUN_FILE_KEYS:
        folders[0] += RENAMED_FOLDER
    return "/".join([*folders, name[:-4]])


def output_keys(stem):
    return {name_key(stem + suffix) for suffix in OUTPUT_SUFFIXES}


def output_names(stems, light_format, overlay):
    """{probe: {"lights": its light list's name in DIR, "overlay": its overlay's, or None}}."""
    suffix = FORMATS[light_format].suffixes[0]
    return {probe: {"lights": stem + suffix, "overlay": stem + OVERLAY_SUFFIX if overlay else None}
            for probe, stem in stems.items()}


def settings_of(arguments):
    """What an output depends on besides its probe: a probe is made again when any of it changes."""
    settings = dataclasses.asdict(ExtractionOptions.of(arguments))
    settings["rotation"] = list(settings["rotation"])
    settings.update(format=arguments.format, overlay=arguments.overlay)
    return settings


ENTRY_TYPES = {"probe": (str,), "sha256": (str, type(None)), "settings": (dict,), "lights": (str, type(None)),
               "overlay": (str, type(None)), "error": (str, type(None)), "bad_probe": (bool,)}


def is_summary(document):
    return (isinstance(document, dict) and document.get("format") == LEDGER_FORMAT
            and isinstance(document.get("probes"), list)
            and all(isinstance(entry, dict) and entry.keys() >= new_entry("", "", None, {}).keys()
                    and all(isinstance(entry[name], types) for name, types in ENTRY_TYPES.items())
                    for entry in document["probes"]))


class Library:
    """DIR/summary.json (the ledger) and DIR/summary.csv."""

    def __init__(self, out, folder, settings):
        self.out, self.folder, self.settings = out, folder, settings
        self.next_write = 0.0  # time.monotonic() from which a finished probe rewrites the summaries
        self.unwritten = None  # the probes of the last record() not written yet
        self.ledger = Ledger(out, SUMMARY_JSON, "extract-many run")
        self.path = self.ledger.path
        self.earlier = []  # the entries an earlier run left, whatever they are of
        self.earlier_folder = None  # the FOLDER they are of
        self.entries = {}  # probe (relative path): entry, of the files DIR holds

    def load(self, force):
        """Read the earlier run's entries; with ``force`` none is trusted, but what they list is still ours to
        remove, where the ledger is one of ours."""
        try:
            previous = self.ledger.earlier(False, is_summary, "a summary of extract-many")
        except LedgerError:
            if force:
                return
            raise
        if previous is None:
            return
        if previous.get("folder") != self.folder and not force:
            raise LedgerError(f"{self.out} holds the light lists of {previous.get('folder')}; choose another --out "
                              "or pass --force")
        self.earlier, self.earlier_folder = previous["probes"], previous.get("folder")

    def settle(self, probes, names):
        """Keep the earlier entries whose files are among the ones this run gives their probe (``names``:
        output_names); remove the files of the others (a probe gone, renamed, of another format or FOLDER, or
        one file listed twice), so that the summary, rewritten at once, lists what DIR holds."""
        uses = collections.Counter(name_key(name) for entry in self.earlier for name in files_of(entry))
        stale = []
        for entry in self.earlier:
            probe, files = entry["probe"], files_of(entry)
            if (self.earlier_folder == self.folder and probe in names and probe not in self.entries
                    and set(files) <= set(names[probe].values()) and all(uses[name_key(name)] == 1 for name in files)):
                self.entries[probe] = entry
            else:
                stale.append(entry)
        for entry in stale:
            remove_outputs(self.out, files_of(entry))
        if stale:
            self.write(probes)

    def done(self, probe, sha256):
        """Whether ``probe``'s entry is of this file and these settings, with its outputs there; a bad probe
        counts as done (reading it again would fail again)."""
        entry = self.entries.get(probe)
        if entry is None or entry["sha256"] != sha256 or entry["settings"] != self.settings:
            return False
        if entry["error"] is not None:
            return entry["bad_probe"]
        return all(os.path.isfile(os.path.join(self.out, name)) for name in files_of(entry))

    def record(self, entry, probes):
        """Keep ``entry``, and rewrite both summaries (listing the probes of ``probes`` in their order) when the
        last rewrite is long enough ago; flush() writes what is left."""
        self.entries[entry["probe"]] = entry
        self.unwritten = probes
        if time.monotonic() >= self.next_write:
            self.write(probes)

    def flush(self):
        if self.unwritten is not None:
            self.write(self.unwritten)

    def write(self, probes):
        started = time.monotonic()
        entries = [self.entries[probe] for probe in probes if probe in self.entries]
        table = io.StringIO()
        writer = csv.writer(table, lineterminator="\n")
        writer.writerow(CSV_COLUMNS)
        writer.writerows(csv_row(entry) for entry in entries)
        with writing_into(self.out):
            self.ledger.write({"format": LEDGER_FORMAT, "version": 1, "folder": self.folder,
                               "settings": self.settings, "probes": entries})
            write_bytes_atomically(os.path.join(self.out, SUMMARY_CSV),
                                   table.getvalue().encode(errors="surrogateescape"))  # a name's bytes, as they are
        finished = time.monotonic()
        self.next_write = finished + max(SUMMARY_INTERVAL, (finished - started) / SUMMARY_SHARE)
        self.unwritten = None


def files_of(entry):
    return [entry[name] for name in ("lights", "overlay") if entry[name]]


def csv_row(entry):
    failed = entry["error"] is not None
    total = entry["total_rgb"] or [None] * 3
    error = entry["irradiance_error"] or {}
    status = "bad probe" if failed and entry["bad_probe"] else "failed" if failed else "done"
    return [entry["probe"], status, entry["width"], entry["height"], entry["count"], error.get("rms"),
            error.get("max"), entry["total_irradiance"], *total, entry["seconds"], entry["lights"], entry["overlay"],
            entry["sha256"], entry["error"]]


def probe_sha256(path):
    """(the sha256 of the probe file at ``path``, None), or (None, why it cannot be read, naming it)."""
    try:
        require_utf8_path(path)
    except ProbeError as error:
        return None, str(error)
    try:
        if not stat.S_ISREG(os.stat(path).st_mode):
            return None, f"{path}: not a regular file"
        return file_sha256(path), None
    except FileNotFoundError:
        return None, f"{path}: no such file" + (" (a broken symbolic link)" if os.path.islink(path) else "")
    except OSError as error:
        return None, f"{path}: cannot be read ({error.strerror or error})"


def naming(path, failure):
    """``failure``, a probe's one-line reason, beginning with the probe's path."""
    return failure if failure.startswith(f"{path}: ") else f"{path}: {failure}"


def extract_probe(read_path, recorded_path, sha256, settings):
    """The light list of one probe (read from ``read_path``, recorded as ``recorded_path``) and its overlay
    PNG's bytes; ProbeError when it is not a usable probe. Runs on a worker too."""
    start = time.perf_counter()
    made = probe_file_lights([read_path], [1.0], ExtractionOptions.of(settings), recorded=[(recorded_path, sha256)])
    overlay = png_bytes(overlay_png_pixels(made.radiance, made.light_set)) if settings["overlay"] else None
    return {"document": made.document, "overlay": overlay, "warning": made.warning,
            "seconds": {**made.seconds, "total": time.perf_counter() - start}}


def extract_task(name, sha256, data, recorded_path, settings, threads):
    """Runs on a worker: ``extract_probe`` on the worker's copy of the shipped bytes (cluster.local_copy), on
    the worker's share of its machine's cores (``threads``: {host: threads per worker}); a bad probe is a
    result ({"failure": why}), not an exception, so that Dask does not try it again, and so is an input
    cache the worker may not use (the probe is tried again next run)."""
    limit_threads(threads.get(socket.gethostname(), thread_count()))
    try:
        path = cluster.local_copy(name, sha256, data)
    except cluster.InputCacheError as error:
        return {"failure": str(error), "bad_probe": False}
    try:
        return extract_probe(path, recorded_path, sha256, settings)
    except ProbeError as error:
        return {"failure": str(error).replace(path, recorded_path)}


def new_entry(probe, path, sha256, settings):
    return {"probe": probe, "path": path, "sha256": sha256, "settings": settings, "lights": None, "overlay": None,
            "width": None, "height": None, "count": None, "irradiance_error": None, "total_rgb": None,
            "total_irradiance": None, "seconds": None, "read_seconds": None, "extract_seconds": None,
            "error": None, "bad_probe": False}


@dataclasses.dataclass
class Progress:
    """How far a run got, for the line that ends an interrupted one."""
    probes: list = None
    remaining: set = None  # the probes still to extract, once known

    def interrupted_line(self):
        if self.remaining is None:
            return "interrupted while listing the probes; run again to go on"
        return (f"interrupted: {len(self.probes) - len(self.remaining)} of {len(self.probes)} probes done; run again "
                "to go on")


def run(arguments, stream=sys.stderr):
    """Extract every probe under FOLDER that is not done yet; 0 when every probe has its light list, else 1,
    and INTERRUPTED after Ctrl+C, with the ledger whole. LibraryError for a FOLDER that cannot be used,
    LedgerError for a DIR, ClusterError for a cluster."""
    folder, out = os.path.abspath(arguments.folder), os.path.abspath(arguments.out)
    if not os.path.isdir(folder):
        raise LibraryError(f"{arguments.folder}: no such folder")
    for name in RUN_FILES:
        if os.path.isdir(os.path.join(out, name)):
            raise LedgerError(f"--out: {os.path.join(out, name)} is a folder, not the file extract-many keeps there; "
                              "choose another --out")
    library = Library(out, folder, settings_of(arguments))
    progress = Progress()
    try:
        with contextlib.ExitStack() as stack:
            with writing_into(out):
                stack.enter_context(library.ledger.held())
            return run_in_locked_folder(arguments, library, progress, stream)
    except KeyboardInterrupt:
        print(progress.interrupted_line(), file=stream)
        return INTERRUPTED


@contextlib.contextmanager
def writing_into(out):
    """DIR's own trouble (the folder, its lock, the summaries, removing stale outputs) as one LedgerError."""
    try:
        yield
    except OSError as error:
        raise LedgerError(f"--out: cannot write to {out} ({error.strerror or error})") from None


def run_in_locked_folder(arguments, library, progress, stream):
    folder, out, settings = library.folder, library.out, library.settings
    library.load(arguments.force)
    probes = progress.probes = find_probes(folder, out)
    names = output_names(output_stems(probes), arguments.format, arguments.overlay)
    with interrupt_deferred():
        library.settle(probes, names)
    if not probes:
        print(f"no probes ({', '.join(PROBE_SUFFIXES)} files) under {folder}", file=stream)
        return 1
    scans = {probe: probe_sha256(os.path.join(folder, probe)) for probe in probes}
    todo = [probe for probe in probes if arguments.force or not library.done(probe, scans[probe][0])]
    progress.remaining = set(todo)
    print(f"{len(todo)} of {len(probes)} probes to extract under {folder} ({len(probes) - len(todo)} done already "
          f"in {library.path})", file=stream, flush=True)

    def finished(probe, result, sha256):
        """Write what ``probe`` made (``result``, from the bytes of ``sha256``) and its entry, Ctrl+C held back."""
        with interrupt_deferred():
            path = os.path.join(folder, probe)
            earlier = library.entries.get(probe)
            entry = new_entry(probe, path, sha256, settings)
            if "failure" not in result:
                try:
                    entry.update(store(out, names[probe], arguments.format, result))
                except OutputError as error:
                    result = {"failure": str(error), "bad_probe": False}
            if "failure" in result:
                entry.update(error=naming(path, result["failure"]), bad_probe=result.get("bad_probe", True))
                remove_outputs(out, files_of(earlier) if earlier else [])
            elif result["warning"]:
                bar.write(f"warning: {probe}: {result['warning']}", file=stream)
            library.record(entry, probes)
            progress.remaining.discard(probe)
            bar.set_postfix_str(probe, refresh=False)
            bar.update()

    unreadable = [probe for probe in todo if scans[probe][0] is None]
    readable = [probe for probe in todo if scans[probe][0] is not None]
    hashes = {probe: sha256 for probe, (sha256, _) in scans.items()}
    on_cluster = readable and (arguments.workers or arguments.scheduler)
    with cluster_of(arguments, stream) if on_cluster else contextlib.nullcontext() as client:
        from tqdm import tqdm

        start = time.perf_counter()
        bar = tqdm(total=len(todo), unit="probe", file=stream, dynamic_ncols=True, disable=not todo)
        try:
            for probe in unreadable:
                finished(probe, {"failure": scans[probe][1]}, None)
            if client is None:
                extract_here(readable, folder, hashes, settings, finished)
            else:
                extract_on_cluster(client, readable, folder, settings, finished)
        finally:
            bar.close()
            with interrupt_deferred():
                library.flush()
        seconds = time.perf_counter() - start
    entries = [library.entries[probe] for probe in probes]
    bad = [entry for entry in entries if entry["error"]]
    print(f"{len(entries) - len(bad)} of {len(probes)} probes have light lists in {out} ({len(todo)} extracted in "
          f"{seconds:.1f} s; table: {os.path.join(out, SUMMARY_CSV)})", file=stream)
    for entry in bad:
        print(f"{'bad probe' if entry['bad_probe'] else 'failed'}: {entry['error']}", file=stream)
    return 1 if bad else 0


@contextlib.contextmanager
def interrupt_deferred():
    """Ctrl+C held back while a probe's files and the summaries are written, so that none is left half
    written, behind the ledger, or as a temporary file; it takes effect when they are."""
    caught = []
    with ctrl_c_handled_by(lambda number, frame: caught.append(number)) as previous:
        yield
    if caught and callable(previous):
        previous(signal.SIGINT, None)


@contextlib.contextmanager
def ctrl_c_handled_by(handler):
    """SIGINT handled by ``handler`` in the block; the handler it replaced, or None where this is not the
    main thread (the only one that may handle signals: nothing changes there)."""
    if threading.current_thread() is not threading.main_thread():
        yield None
        return
    previous = signal.signal(signal.SIGINT, handler)
    try:
        yield previous
    finally:
        signal.signal(signal.SIGINT, previous)


def store(out, names, light_format, result):
    """Write a probe's light list (and overlay) into DIR under ``names`` (output_names'); the entry's fields
    that describe them. OutputError, with what it wrote removed, where DIR refuses one."""
    document = result["document"]
    written = []
    path = os.path.dirname(os.path.join(out, names["lights"]))
    try:
        os.makedirs(path, exist_ok=True)
        if result["overlay"] is not None:
            path = os.path.join(out, names["overlay"])
            write_bytes_atomically(path, result["overlay"])
            written.append(names["overlay"])
        path = os.path.join(out, names["lights"])
        write_light_list(path, document, light_format)
    except OSError as error:
        remove_outputs(out, written)
        raise OutputError(f"cannot write {path} ({error.strerror or error})") from None
    seconds = result["seconds"]
    return {"lights": names["lights"], "overlay": names["overlay"], "width": document["source"]["width"],
            "height": document["source"]["height"], "count": document["count"],
            "irradiance_error": document["irradiance_error"], "total_rgb": document["total_rgb"],
            "total_irradiance": float(luminance(document["total_rgb"])), "seconds": round(seconds["total"], 4),
            "read_seconds": round(seconds["read"], 4), "extract_seconds": round(seconds["extract"], 4)}


def remove_outputs(out, names):
    """Remove the files ``names`` (relative to DIR) that an entry says this tool wrote, and the folders that
    leaves empty. Only a name of an output's kind, inside DIR, is touched: a ledger may have been edited."""
    with writing_into(out):
        for name in names:
            remove_output(out, name)


def remove_output(out, name):
    parts = os.path.normpath(name).split(os.sep)
    if os.path.isabs(name) or ".." in parts or not name.endswith(OUTPUT_SUFFIXES):
        return
    path = os.path.join(out, name)
    if os.path.isdir(path) and not os.path.islink(path):
        return
    with contextlib.suppress(FileNotFoundError):
        os.remove(path)
    for end in range(len(parts) - 1, 0, -1):
        try:
            os.rmdir(os.path.join(out, *parts[:end]))
        except OSError:  # not empty, or gone
            break


def extract_here(todo, folder, hashes, settings, finished):
    """Each probe of ``todo`` in turn, in this process. Ctrl+C lets the probe in hand finish and be recorded,
    then stops the run (a KeyboardInterrupt inside the OpenEXR binding's calls can crash the process); a
    second Ctrl+C stops it at once."""
    pressed = []

    def press(number, frame):
        pressed.append(number)
        if len(pressed) > 1:
            raise KeyboardInterrupt

    with ctrl_c_handled_by(press):
        for probe in todo:
            path = os.path.join(folder, probe)
            finished(probe, *extract_file(path, hashes[probe], settings))
            if pressed:
                raise KeyboardInterrupt


def extract_file(path, sha256, settings):
    """(``extract_probe``'s result or {"failure": why}, the sha256 of the bytes it came from): the file is
    hashed again after it was read, and read once more where it changed since it was hashed, so that an entry
    never pairs one file's hash with another's lights."""
    for _ in range(2):
        try:
            result = extract_probe(path, path, sha256, settings)
        except ProbeError as error:
            result = {"failure": str(error)}
        except Exception as error:  # one probe's trouble must not cost the others
            result = {"failure": f"{type(error).__name__}: {error}", "bad_probe": False}
        now, why = probe_sha256(path)
        if now == sha256:
            return result, sha256
        if now is None:
            return {"failure": why}, None
        sha256 = now
    return {"failure": "changed while it was being read; run again to extract it", "bad_probe": False}, None


@contextlib.contextmanager
def cluster_of(arguments, stream):
    """The Dask client of --workers or --scheduler, its workers checked to run this client's code. A local
    cluster's worker processes are started with Ctrl+C ignored, which they keep: Ctrl+C stops this client,
    which closes them, and none of them prints a traceback (a Ctrl+C while they start is lost)."""
    with contextlib.ExitStack() as stack:
        stack.enter_context(interrupts_kept_quiet())
        with ctrl_c_handled_by(signal.SIG_IGN):
            client = stack.enter_context(cluster.connected(arguments.workers, arguments.scheduler))
        found = cluster.identities(client, cluster.worker_basics)
        cluster.require_one(found, "code", "add-on code", cluster.code_version(),
                            "start every worker and this client from one checkout")
        print(f"on {len(found)} Dask worker(s) ({arguments.scheduler or 'a local cluster'})", file=stream, flush=True)
        yield client


@contextlib.contextmanager
def interrupts_kept_quiet():
    """Ctrl+C as KeyboardInterrupt, after which the event loop's complaints about the Dask call it cut short
    are not shown: tornado logs, as an "Exception in callback", distributed's own error in cancelling it."""
    interrupted = threading.Event()

    def interrupt(number, frame):
        interrupted.set()
        raise KeyboardInterrupt

    def quiet(record):
        return not interrupted.is_set()

    event_loop = logging.getLogger("tornado.application")
    event_loop.addFilter(quiet)
    try:
        with ctrl_c_handled_by(interrupt):
            yield
    finally:
        event_loop.removeFilter(quiet)


def extract_on_cluster(client, todo, folder, settings, finished):
    """Each probe of ``todo`` one task on the cluster, given the bytes this client reads and hashes."""
    inputs = cluster.Inputs(client)
    threads = cluster.thread_shares(cluster.identities(client, cluster.worker_basics))
    hashes = {}  # probe: the sha256 of the bytes its task got

    def submit(probe):
        path = os.path.join(folder, probe)
        try:
            name, hashes[probe], data = inputs.use(path)
        except OSError as error:  # gone or changed into something unreadable since it was listed
            finished(probe, {"failure": probe_sha256(path)[1] or f"cannot be read ({error.strerror or error})"}, None)
            return None
        return client.submit(extract_task, name, hashes[probe], data, path, settings, threads, pure=False)

    def done(probe, future):
        inputs.done(os.path.join(folder, probe))
        if future.status == "finished":
            finished(probe, future.result(), hashes[probe])
        else:  # its workers died (KilledWorker), or the cluster went away: tried again next run
            error = future.exception() if future.status == "error" else None
            why = f"{type(error).__name__}: {error}" if error else f"its task was {future.status}"
            finished(probe, {"failure": why, "bad_probe": False}, hashes[probe])

    cluster.run_tasks(client, todo, submit, done)
