"""extract-many's runs as a user meets them: probes that cannot be read, that vanish or change during a
run, outputs left by earlier runs, Ctrl+C, a DIR that cannot take a file, and the bytes of the summaries."""

import csv
import json
import os
import re
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from addon import extract_many
from tests.conftest import REPO
from tests.core.library_runs import extract, small_probe
from tests.core.test_extract_many import brute_force_total

TIMING_FIELDS = ("seconds", "read_seconds", "extract_seconds")


def in_a_process(*arguments, timeout=300):
    return subprocess.run([sys.executable, "-m", "addon", "extract-many", *map(str, arguments)], capture_output=True,
                          text=True, timeout=timeout, cwd=REPO)


def summary(out):
    return {entry["probe"]: entry for entry in json.loads((out / "summary.json").read_text())["probes"]}


def files_in(folder):
    return sorted(str(path.relative_to(folder)) for path in folder.rglob("*") if not path.is_dir())


def test_a_dangling_link_and_a_name_that_is_not_utf8_are_bad_probes_named_and_the_others_go_on(tmp_path):
    library, out = tmp_path / "library", tmp_path / "out"
    small_probe(library / "good.exr", (3, 9))
    (library / "dangling.hdr").symlink_to(tmp_path / "nowhere.hdr")
    undecodable = os.fsencode(library) + b"/caf\xe9.exr"  # Latin-1, as an old archive may name it
    try:
        with open(undecodable, "wb") as stream:
            stream.write((library / "good.exr").read_bytes())
    except OSError:  # a file system that takes UTF-8 names only (macOS)
        undecodable = None
    status, printed = extract(library, "-n", 4, "--out", out)
    assert status == 1, printed
    lines = printed.strip().splitlines()
    named = [] if undecodable is None else [
        f"bad probe: {os.fsdecode(undecodable)}: its path is not valid UTF-8, which the image libraries, USD and "
        "Dask cannot take; rename it"]  # café sorts before dangling
    assert lines[-1 - len(named):] == [*named,
                                       f"bad probe: {library / 'dangling.hdr'}: no such file (a broken symbolic link)"]
    entries = summary(out)
    assert entries["good.exr"]["error"] is None and (out / "good.json").is_file()
    assert entries["dangling.hdr"]["bad_probe"] and entries["dangling.hdr"]["sha256"] is None
    with open(out / "summary.csv", newline="", encoding="utf-8", errors="surrogateescape") as stream:
        assert len(list(csv.DictReader(stream))) == 2 + len(named)

    (tmp_path / "nowhere.hdr").write_bytes((library / "good.exr").read_bytes())  # the link mended: tried again
    status, printed = extract(library, "-n", 4, "--out", out)
    assert f"1 of {2 + len(named)} probes to extract" in printed and summary(out)["dangling.hdr"]["error"] is None


def test_a_fifo_named_as_a_probe_is_a_bad_probe_not_a_run_that_waits_forever(tmp_path):
    library = tmp_path / "library"
    small_probe(library / "good.exr", (3, 9))
    os.mkfifo(library / "pipe.hdr")
    result = in_a_process(library, "-n", 4, "--out", tmp_path / "out", timeout=60)
    assert result.returncode == 1, result.stderr
    assert result.stderr.strip().splitlines()[-1] == f"bad probe: {library / 'pipe.hdr'}: not a regular file"


@pytest.mark.parametrize("cluster", [[], ["--workers", "1"]], ids=["sequential", "cluster"])
def test_a_probe_deleted_or_rewritten_after_the_scan_is_named_or_extracted_as_it_now_is(tmp_path, monkeypatch,
                                                                                        cluster):
    """Right after the scan hashes them, b.exr is deleted and c.exr rewritten (another sun, 4x brighter): b is a
    bad probe that names itself, c's entry and light list hold the new file's hash and lights."""
    if cluster:
        pytest.importorskip("distributed")
    library, out = tmp_path / "library", tmp_path / "out"
    for name, spot in (("a.exr", (3, 9)), ("b.exr", (5, 20)), ("c.exr", (8, 2))):
        small_probe(library / name, spot)
    scanned = extract_many.file_sha256
    changed = {}

    def scan_then_change(path):
        sha256 = scanned(path)
        if path.endswith("b.exr") and "b" not in changed:
            changed["b"] = os.remove(path)
        elif path.endswith("c.exr") and "c" not in changed:
            changed["c"] = small_probe(library / "c.exr", (12, 30), brightness=1600.0)
        return sha256

    monkeypatch.setattr(extract_many, "file_sha256", scan_then_change)
    status, printed = extract(library, "-n", 4, "--out", out, *cluster)
    assert status == 1, printed
    assert printed.strip().splitlines()[-1] == f"bad probe: {library / 'b.exr'}: no such file"
    entries = summary(out)
    assert entries["b.exr"]["sha256"] is None and entries["b.exr"]["lights"] is None and not (out / "b.json").exists()
    document = json.loads((out / "c.json").read_text())
    assert entries["c.exr"]["sha256"] == document["source"]["sha256"] == changed["c"]
    assert np.allclose(document["total_rgb"], brute_force_total(library / "c.exr"), rtol=1e-6)
    assert entries["a.exr"]["error"] is None


def test_a_probe_that_changes_whenever_it_is_read_is_failed_not_paired_with_a_hash(tmp_path, monkeypatch):
    library, out = tmp_path / "library", tmp_path / "out"
    small_probe(library / "a.exr", (3, 9))
    small_probe(library / "restless.exr", (4, 4))
    read = extract_many.extract_probe
    spots = iter(range(1, 15))

    def read_then_change(path, recorded, sha256, settings):
        result = read(path, recorded, sha256, settings)
        if path.endswith("restless.exr"):
            small_probe(library / "restless.exr", (next(spots), 7))
        return result

    monkeypatch.setattr(extract_many, "extract_probe", read_then_change)
    status, printed = extract(library, "-n", 4, "--out", out)
    assert status == 1
    assert printed.strip().splitlines()[-1] == (f"failed: {library / 'restless.exr'}: changed while it was being read; "
                                                "run again to extract it")
    assert not (out / "restless.json").exists() and summary(out)["restless.exr"]["sha256"] is None


def test_too_many_lights_for_a_probe_is_a_bad_probe_line_that_names_it(tmp_path):
    library = tmp_path / "library"
    small_probe(library / "small.exr", (3, 9))
    status, printed = extract(library, "-n", 600, "--out", tmp_path / "out")
    assert status == 1
    assert printed.strip().splitlines()[-1] == (f"bad probe: {library / 'small.exr'}: light count must be between 1 "
                                                "and 512 (the pixel count), got 600")


def test_the_summary_lists_what_dir_holds_after_probes_go_formats_change_and_names_clash(tmp_path):
    library, out = tmp_path / "library", tmp_path / "out"
    for name, spot in (("a.exr", (3, 9)), ("sub/b.exr", (5, 20)), ("sky.exr", (8, 2))):
        small_probe(library / name, spot)
    out.mkdir()
    (out / "notes.txt").write_text("mine")
    (out / "mine.json").write_text("{}")  # a user's file with an output's suffix, in no entry
    assert extract(library, "-n", 2, "--out", out, "--overlay")[0] == 0
    mine = ["mine.json", "notes.txt"]
    assert files_in(out) == sorted(["a-regions.png", "a.json", "sky-regions.png", "sky.json", "sub/b-regions.png",
                                    "sub/b.json", "summary.csv", "summary.json", *mine])

    (library / "sub" / "b.exr").unlink()
    status, printed = extract(library, "-n", 2, "--out", out, "--overlay")
    assert status == 0 and "0 of 2 probes to extract" in printed
    assert sorted(summary(out)) == ["a.exr", "sky.exr"] and not (out / "sub").exists()
    assert files_in(out) == sorted(["a-regions.png", "a.json", "sky-regions.png", "sky.json", "summary.csv",
                                    "summary.json", *mine])

    assert extract(library, "-n", 2, "--out", out, "--format", "gltf")[0] == 0
    assert files_in(out) == sorted(["a.gltf", "sky.gltf", "summary.csv", "summary.json", *mine])

    small_probe(library / "sky.hdr", (9, 9))
    status, printed = extract(library, "-n", 2, "--out", out, "--format", "gltf")
    assert status == 0 and "2 of 3 probes to extract" in printed
    assert files_in(out) == sorted(["a.gltf", "sky-exr.gltf", "sky-hdr.gltf", "summary.csv", "summary.json", *mine])
    assert {probe: entry["lights"] for probe, entry in summary(out).items()} == {
        "a.exr": "a.gltf", "sky.exr": "sky-exr.gltf", "sky.hdr": "sky-hdr.gltf"}
    with open(out / "summary.csv", newline="", encoding="utf-8") as stream:
        assert [(row["probe"], row["output"]) for row in csv.DictReader(stream)] == [
            ("a.exr", "a.gltf"), ("sky.exr", "sky-exr.gltf"), ("sky.hdr", "sky-hdr.gltf")]


def test_only_outputs_inside_dir_that_the_ledger_lists_are_removed_and_a_file_listed_twice_is_made_again(tmp_path):
    """A hand-edited ledger may list a file outside DIR or one that is no output; an old one (two probes, one
    light list, as before the naming rule) lists one file for two probes: both are made again."""
    library, out = tmp_path / "library", tmp_path / "out"
    hashes = {name: small_probe(library / name, spot) for name, spot in
              (("sky.exr", (3, 9)), ("sky.hdr", (5, 20)), ("sky-exr.hdr", (8, 2)))}
    assert extract(library, "-n", 2, "--out", out)[0] == 0
    (tmp_path / "outside.json").write_text("{}")
    (out / "notes.txt").write_text("mine")
    ledger = json.loads((out / "summary.json").read_text())
    entry = dict(ledger["probes"][0], probe="gone.exr", lights="../outside.json", overlay="notes.txt")
    for old in ledger["probes"]:
        if old["probe"] == "sky.exr":  # the old naming gave it sky-exr-2's file to share
            old["lights"] = "sky-exr.json"
    (out / "sky-exr.json").write_bytes((out / "sky-exr-2.json").read_bytes())
    (out / "sky-exr-2.json").unlink()
    (out / "summary.json").write_text(json.dumps({**ledger, "probes": ledger["probes"] + [entry]}))
    status, printed = extract(library, "-n", 2, "--out", out)
    assert status == 0 and "2 of 3 probes to extract" in printed
    assert (tmp_path / "outside.json").exists() and (out / "notes.txt").exists()
    for probe, entry in summary(out).items():
        assert json.loads((out / entry["lights"]).read_text())["source"]["sha256"] == hashes[probe]
    assert files_in(out) == ["notes.txt", "sky-exr-2.json", "sky-exr.json", "sky-hdr.json", "summary.csv",
                             "summary.json"]


def test_a_folder_of_probes_named_summary_json_in_folder_as_dir_is_one_line_and_beside_dir_is_renamed(tmp_path,
                                                                                                      capsys):
    library = tmp_path / "library"
    small_probe(library / "a.exr", (3, 9))
    small_probe(library / "summary.json" / "x.exr", (5, 20))
    before = files_in(library)
    assert extract_many.main([str(library), "-n", "2", "--out", str(library)]) == 2
    assert capsys.readouterr().err == (f"python -m addon extract-many: error: --out: {library / 'summary.json'} is a "
                                       "folder, not the file extract-many keeps there; choose another --out\n")
    assert files_in(library) == before

    out = library / "out"  # DIR inside FOLDER: its files are no probes, even one with a probe's suffix
    small_probe(out / "stray.exr", (1, 1))
    status, printed = extract(library, "-n", 2, "--out", out)
    assert status == 0, printed
    assert sorted(summary(out)) == ["a.exr", "summary.json/x.exr"]
    assert files_in(out) == ["a.json", "stray.exr", "summary.csv", "summary.json", "summary.json-folder/x.json"]


def test_a_damaged_ledger_entry_is_one_line(tmp_path, capsys):
    library, out = tmp_path / "library", tmp_path / "out"
    sha256 = small_probe(library / "a.exr", (3, 9))
    out.mkdir()
    (out / "summary.json").write_text(json.dumps({"format": "median-cut-lights-library", "folder": str(library),
                                                  "probes": [{"probe": "a.exr", "sha256": sha256}]}))
    assert extract_many.main([str(library), "--out", str(out)]) == 2
    assert capsys.readouterr().err == (f"python -m addon extract-many: error: {out / 'summary.json'} is not a summary "
                                       "of extract-many; pass --force to replace it or choose another --out\n")


def test_an_output_dir_refuses_is_that_probes_failure_and_the_others_go_on(tmp_path):
    library, out = tmp_path / "library", tmp_path / "out"
    small_probe(library / "a.exr", (3, 9))
    small_probe(library / "b.exr", (5, 20))
    (out / "a.json").mkdir(parents=True)
    status, printed = extract(library, "-n", 2, "--out", out)
    assert status == 1
    assert printed.strip().splitlines()[-1] == (f"failed: {library / 'a.exr'}: cannot write {out / 'a.json'} (Is a "
                                                "directory)")
    assert summary(out)["b.exr"]["error"] is None and (out / "b.json").is_file()
    (out / "a.json").rmdir()
    status, printed = extract(library, "-n", 2, "--out", out)
    assert status == 0 and "1 of 2 probes to extract" in printed


def test_identical_runs_write_identical_summaries_but_for_their_timings(tmp_path):
    library = tmp_path / "library"
    for name, spot in (("a.exr", (3, 9)), ("sub/b.exr", (5, 20)), ("sub/B.hdr", (8, 2))):
        small_probe(library / name, spot)
    (library / "broken.exr").write_bytes(b"\x76\x2f\x31\x01" + bytes(64))
    runs = [tmp_path / "first", tmp_path / "second"]
    for out in runs:
        assert extract(library, "-n", 3, "--out", out, "--overlay")[0] == 1

    def without_timings(out):
        document = json.loads((out / "summary.json").read_bytes())
        for entry in document["probes"]:
            for field in TIMING_FIELDS:
                assert field in entry
                entry[field] = None
        with open(out / "summary.csv", newline="", encoding="utf-8") as stream:
            table = [{**row, "seconds": None} for row in csv.DictReader(stream)]
        return json.dumps(document), table

    assert without_timings(runs[0]) == without_timings(runs[1])
    assert files_in(runs[0]) == files_in(runs[1])
    for name in files_in(runs[0]):
        if name not in ("summary.json", "summary.csv"):
            assert (runs[0] / name).read_bytes() == (runs[1] / name).read_bytes(), name


def linked_library(tmp_path, count):
    """tmp_path/library holding ``count`` probes p000.exr… , links to one small probe."""
    library = tmp_path / "library"
    library.mkdir()
    small_probe(tmp_path / "sky.exr", (3, 9))
    for k in range(count):
        (library / f"p{k:03}.exr").symlink_to(tmp_path / "sky.exr")
    return library


@pytest.mark.parametrize("cluster", [[], ["--workers", "1"]], ids=["sequential", "cluster"])
def test_ctrl_c_ends_in_one_line_and_status_130_with_the_ledger_whole_and_a_resume_finishes(tmp_path, cluster):
    """Ctrl+C goes to the whole process group, as a terminal sends it: the local cluster's workers too."""
    if cluster:
        pytest.importorskip("distributed")
    count = 120
    library, out = linked_library(tmp_path, count), tmp_path / "out"
    # Its own process group, as a terminal's foreground job, with SIGINT not ignored (as a shell without job
    # control leaves it for a background job, and so for a pytest started there and its children).
    process = subprocess.Popen([sys.executable, "-m", "addon", "extract-many", str(library), "-n", "2", "--out",
                                str(out), *cluster], cwd=REPO, stderr=subprocess.PIPE, text=True,
                               start_new_session=True, preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    deadline = time.monotonic() + 120
    while not (out / "summary.json").exists() and process.poll() is None and time.monotonic() < deadline:
        time.sleep(0.02)
    os.killpg(process.pid, signal.SIGINT)
    printed = process.communicate(timeout=120)[1]
    assert process.returncode == 130, printed
    assert "Traceback" not in printed, printed
    last = printed.strip().splitlines()[-1]
    done = re.fullmatch(rf"interrupted: (\d+) of {count} probes done; run again to go on", last)
    assert done, last
    entries = summary(out)
    assert len(entries) == int(done.group(1)) < count
    with open(out / "summary.csv", newline="", encoding="utf-8") as stream:
        assert [row["probe"] for row in csv.DictReader(stream)] == sorted(entries)
    assert files_in(out) == sorted(["summary.csv", "summary.json", *(entry["lights"] for entry in entries.values())])

    resumed = in_a_process(library, "-n", 2, "--out", out)
    assert resumed.returncode == 0, resumed.stderr
    assert f"{count - len(entries)} of {count} probes to extract" in resumed.stderr


def test_a_large_library_rewrites_its_summaries_a_few_times_and_ends_with_every_entry(tmp_path, monkeypatch):
    """Both summaries grow with the library: rewritten after every probe, 1500 tiny probes spent 38 of their 45 s
    on them. Now at most once a second (and 5 % of the run), and once more at the end."""
    count = 300
    library, out = linked_library(tmp_path, count), tmp_path / "out"
    writes = []
    real_write = extract_many.Library.write
    monkeypatch.setattr(extract_many.Library, "write",
                        lambda self, probes: writes.append(1) or real_write(self, probes))
    started = time.monotonic()
    status, printed = extract(library, "-n", 2, "--out", out)
    assert status == 0, printed
    assert len(writes) <= 2 + (time.monotonic() - started) / extract_many.SUMMARY_INTERVAL < count / 4
    entries = summary(out)
    assert sorted(entries) == [f"p{k:03}.exr" for k in range(count)]
    with open(out / "summary.csv", newline="", encoding="utf-8") as stream:
        assert [row["probe"] for row in csv.DictReader(stream)] == sorted(entries)
