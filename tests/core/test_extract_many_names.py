"""extract-many's output names: no two probes' outputs (light lists in every format, overlays), the
folders that hold them and the run's own files (summary.json, summary.csv, the lock) ever share a name,
even on a file system that ignores case and Unicode normalization; a probe keeps its plain name where
nothing clashes with it. Checked on random sets of names and on disk."""

import json
import unicodedata

from hypothesis import given
from hypothesis import strategies as st

from addon.extract_many import output_stems
from tests.core.library_runs import extract, small_probe

# Every name an output may end in and the run's own files, written out here rather than taken from the
# module: a new format or file must be added to the rule and to this test.
SUFFIXES = (".json", ".usda", ".gltf", "-regions.png")
RUN_FILES = ("summary.json", "summary.csv", ".compare.lock")
# Names that clash in every way the rule must see: case, a kept suffix, a summary's name, an overlay's
# name, ß and SS, é composed and decomposed, the Kelvin sign and k.
WORDS = ("sky", "Sky", "SKY", "sky-exr", "sky-hdr", "Sky-HDR", "sky-exr-2", "sky.json", "sky-regions",
         "sky-regions.png", "sky.json-folder", "summary", "Summary", "summary.json", "SUMMARY.CSV", ".compare",
         ".compare.lock", "summary.json-folder", "stra\u00dfe", "STRASSE", "\u00e9", "e\u0301", "\u212a", "k", "a")
PROBE_SUFFIXES = (".exr", ".hdr", ".pic", ".HDR", ".Exr")


def folds(name):
    """Every way a file system may see ``name``: as it is, in lower case, case-folded, each before and after
    Unicode normalization (NFC and NFD)."""
    seen = set()
    for form in (None, "NFC", "NFD"):
        normalized = unicodedata.normalize(form, name) if form else name
        for fold in (str, str.lower, str.casefold):
            folded = fold(normalized)
            seen.add(unicodedata.normalize("NFD", folded) if form else folded)
    return seen


def same_name(one, other):
    """Whether some file system sees ``one`` and ``other`` as one name (canonical caseless matching
    compared afresh: NFD, case-fold, NFD)."""
    key = lambda name: unicodedata.normalize("NFD", unicodedata.normalize("NFD", name).casefold())  # noqa: E731
    return key(one) == key(other) or bool(folds(one) & folds(other))


def paths_of(stems):
    """Every file a run may write for ``stems`` (all formats, overlays) and its own files; and every folder
    above them."""
    files = [stem + suffix for stem in stems.values() for suffix in SUFFIXES] + list(RUN_FILES)
    folders = {"/".join(path.split("/")[:end]) for path in files for end in range(1, path.count("/") + 1)}
    return files, folders


probe_paths = st.lists(st.tuples(st.lists(st.sampled_from(WORDS), max_size=2), st.sampled_from(WORDS),
                                 st.sampled_from(PROBE_SUFFIXES)).map(lambda p: "/".join([*p[0], p[1] + p[2]])),
                       unique=True, max_size=10)


@given(probe_paths)
def test_no_two_outputs_folders_or_run_files_share_a_name_whatever_the_probes_are_called(probes):
    stems = output_stems(probes)
    assert sorted(stems) == sorted(probes)
    files, folders = paths_of(stems)
    for index, path in enumerate(files):
        assert not any(same_name(path, other) for other in files[index + 1:]), path
        assert not any(same_name(path, folder) for folder in folders), path
    assert output_stems(list(reversed(probes))) == stems  # the same names, whatever order the probes come in


@given(probe_paths)
def test_a_probe_keeps_its_plain_name_where_nothing_clashes_with_it_and_its_folder_always(probes):
    """Its plain name: its relative path less its suffix, a top folder named as a run file renamed."""
    stems = output_stems(probes)
    folders, plain = {}, {}
    for probe in probes:
        folder, _, name = probe.rpartition("/")
        top = folder.split("/")[0]
        if folder and any(same_name(top, run_file) for run_file in RUN_FILES):
            folder = top + "-folder" + folder[len(top):]
        folders[probe], plain[probe] = folder, f"{folder}/{name[:-4]}".lstrip("/")
    run_files_and_folders = list(RUN_FILES) + [
        "/".join(folder.split("/")[:end]) for folder in folders.values() if folder
        for end in range(1, folder.count("/") + 2)]
    for probe in probes:
        mine = [plain[probe] + suffix for suffix in SUFFIXES]
        others = [plain[other] + suffix for other in probes if other != probe for suffix in SUFFIXES]
        if not any(same_name(path, other) for path in mine for other in others + run_files_and_folders):
            assert stems[probe] == plain[probe]
        name = probe.rpartition("/")[2]
        stem_folder, _, stem_name = stems[probe].rpartition("/")
        assert stem_folder == folders[probe]
        kept = name[:-4] + "-" + name[-3:]
        assert stem_name == name[:-4] or stem_name == kept or (
            stem_name.startswith(kept + "-") and stem_name[len(kept) + 1:].isdigit())


def test_the_names_of_three_probes_that_shared_a_light_list():
    """sky.exr and sky.hdr keep their suffix; sky-exr.hdr, whose plain name is free, keeps it, so sky.exr
    takes the next free one. By hand: sky -> taken twice; sky-exr -> once."""
    assert output_stems(["sky-exr.hdr", "sky.exr", "sky.hdr"]) == {
        "sky-exr.hdr": "sky-exr", "sky.exr": "sky-exr-2", "sky.hdr": "sky-hdr"}
    assert output_stems(["Sky.hdr", "sky.exr", "sky.json/x.hdr", "summary.json/x.hdr", "SUMMARY.hdr"]) == {
        "Sky.hdr": "Sky-hdr", "sky.exr": "sky-exr", "sky.json/x.hdr": "sky.json/x",
        "summary.json/x.hdr": "summary.json-folder/x", "SUMMARY.hdr": "SUMMARY-hdr"}
    assert output_stems(["sky.hdr", "sky.json/x.hdr"]) == {"sky.hdr": "sky-hdr", "sky.json/x.hdr": "sky.json/x"}


def test_three_probes_that_shared_a_light_list_each_have_their_own_and_a_rerun_does_nothing(tmp_path):
    library, out = tmp_path / "library", tmp_path / "out"
    hashes = {name: small_probe(library / name, (2 + k, 5 * k)) for k, name in  # EXR bytes, whatever the suffix
              enumerate(["sky.exr", "sky.hdr", "sky-exr.hdr", "summary.json/x.exr"])}
    status, printed = extract(library, "-n", 2, "--out", out, "--overlay")
    assert status == 0, printed
    summary = json.loads((out / "summary.json").read_text())
    outputs = {entry["probe"]: entry for entry in summary["probes"]}
    assert {probe: (entry["lights"], entry["overlay"]) for probe, entry in outputs.items()} == {
        "sky-exr.hdr": ("sky-exr.json", "sky-exr-regions.png"), "sky.exr": ("sky-exr-2.json", "sky-exr-2-regions.png"),
        "sky.hdr": ("sky-hdr.json", "sky-hdr-regions.png"),
        "summary.json/x.exr": ("summary.json-folder/x.json", "summary.json-folder/x-regions.png")}
    for probe, entry in outputs.items():
        assert json.loads((out / entry["lights"]).read_text())["source"]["sha256"] == hashes[probe] == entry["sha256"]
        assert (out / entry["overlay"]).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert len(set(hashes.values())) == 4 and (out / "summary.json").is_file()
    again = extract(library, "-n", 2, "--out", out, "--overlay")
    assert again[0] == 0 and "0 of 4 probes to extract" in again[1]
