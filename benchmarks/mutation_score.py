"""Mutation score of addon/core: how many deliberately broken copies of the core its tests catch.

    .venv/bin/python benchmarks/mutation_score.py            # a fresh run: about 30 min on 2 busy cores
    .venv/bin/python benchmarks/mutation_score.py --resume   # go on from an interrupted run
    .venv/bin/python benchmarks/mutation_score.py --retest   # after changing tests: rerun the other survivors
    .venv/bin/python benchmarks/mutation_score.py --report   # only print the last run's score

mutmut (configured in pyproject.toml, [tool.mutmut]) makes every small mutation of every function
in addon/core - an operator, a constant, a comparison, a slice bound, a dropped argument - and runs
the tests of tests/core that call that function against each one, with ../shared/hdri hidden
(MEDIAN_CUT_LIGHTS_NO_SHARED=1) and Hypothesis on its derandomised profile (the same examples
every run). A mutant is killed when a test fails or it hangs past mutmut's timeout.

Survivors that cannot change what the core computes (equivalent mutants) are listed, each with
its reason, in benchmarks/equivalent_mutants.txt, matched by function and mutated line so that
the list outlives renumbering. The score is killed / (all - equivalent); every other survivor is
printed with its diff. Exits 1 below 95 %.
"""

import argparse
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
EQUIVALENTS = Path(__file__).resolve().parent / "equivalent_mutants.txt"
TARGET = 0.95
KILLED = {1, 3, 36, -24, 24, 152, 255, -11, -9}  # a failing test, a pytest error, a timeout or a crash


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    mode = parser.add_mutually_exclusive_group()
    mode.add_argument("--resume", action="store_true", help="keep mutants/ and test only what is left")
    mode.add_argument("--retest", action="store_true",
                      help="keep mutants/ and rerun only the survivors not listed as equivalent")
    mode.add_argument("--report", action="store_true", help="run nothing; score the results in mutants/")
    parser.add_argument("--max-children", type=int, default=os.cpu_count() or 2, help="mutants tested at once")
    arguments = parser.parse_args()
    os.chdir(REPO)
    mutmut = Path(sys.executable).with_name("mutmut")
    if not mutmut.exists():
        sys.exit(f"error: mutmut is not installed in {sys.prefix}: {sys.executable} -m pip install 'mutmut==3.8.1'"
                 " (pyproject.toml's 'mutation' extra)")
    if not arguments.report:
        if not (arguments.resume or arguments.retest):
            shutil.rmtree(REPO / "mutants", ignore_errors=True)
        names = unexplained_survivors() if arguments.retest else []
        if arguments.retest:
            # mutmut links tests to the functions they call once, and afterwards only for new test
            # names: a changed test (one that no longer skips without ../shared, say) would still be
            # missing from the functions it now reaches. Linking all tests again takes a minute.
            (REPO / "mutants" / "mutmut-stats.json").unlink(missing_ok=True)
        environment = dict(os.environ, MEDIAN_CUT_LIGHTS_NO_SHARED="1", HYPOTHESIS_PROFILE="mutation")
        subprocess.run([str(mutmut), "run", "--max-children", str(arguments.max_children), *names], env=environment,
                       stdout=subprocess.DEVNULL, check=False)
    sys.exit(report())


def load_results():
    """{mutant name: mutmut's exit code} of the last run (None where not yet tested)."""
    results = {}
    for meta in sorted((REPO / "mutants" / "addon" / "core").glob("*.py.meta")):
        results.update(json.loads(meta.read_text())["exit_code_by_key"])
    return results


def unexplained_survivors():
    equivalents = load_equivalents()
    return [name for name, code in load_results().items()
            if code not in KILLED and (function_of(name), mutated_line(mutant_diff(name))) not in equivalents]


def report():
    results = load_results()
    if not results:
        print("no results in mutants/: run without --report first")
        return 1
    equivalents = load_equivalents()
    untested = [name for name, code in results.items() if code is None]
    results = {name: code for name, code in results.items() if code is not None}
    killed = [name for name, code in results.items() if code in KILLED]
    survivors = [name for name, code in results.items() if code not in KILLED]
    explained, unexplained = [], []
    for name in sorted(survivors, key=sort_key):
        diff = mutant_diff(name)
        reason = equivalents.get((function_of(name), mutated_line(diff)))
        (explained if reason and results[name] == 0 else unexplained).append((name, diff, reason))
    judged = len(results) - len(explained)
    score = len(killed) / judged if judged else 1.0
    print(f"addon/core: {len(results)} mutants tested, {len(killed)} killed, {len(explained)} equivalent, "
          f"{len(unexplained)} other survivors")
    print(f"mutation score {score:.1%} of the {judged} non-equivalent mutants (target {TARGET:.0%})")
    if untested:
        print(f"INCOMPLETE: {len(untested)} mutants not tested yet (--resume tests them), left out of the score")
    for name, diff, reason in explained:
        print(f"  equivalent  {name}: {mutated_line(diff)}  -- {reason}")
    for name, diff, _ in unexplained:
        print(f"\nSURVIVED ({status(results[name])}) {name}\n{diff}")
    return 0 if score >= TARGET and not untested else 1


def load_equivalents():
    """{(module.function, mutated line): reason} from lines 'module.function | mutated line | reason'."""
    equivalents = {}
    for line in EQUIVALENTS.read_text(encoding="utf-8").splitlines():
        if line.strip() and not line.startswith("#"):
            function, mutated, reason = (part.strip() for part in line.split(" | ", 2))
            equivalents[(function, mutated)] = reason
    return equivalents


def function_of(mutant_name):
    """'addon.core.median_cut.x_most_even_cut__mutmut_3' -> 'median_cut.most_even_cut'
    (methods: 'variance_cut.RegionVariance.best_split')."""
    module, _, function = mutant_name.rpartition("__mutmut_")[0].partition("addon.core.")[2].partition(".")
    return f"{module}.{function.replace('xǁ', '').replace('ǁ', '.').removeprefix('x_')}"


def mutated_line(diff):
    """The mutant's changed line(s), stripped and joined: how equivalent_mutants.txt names it."""
    return " / ".join(line[1:].strip() for line in diff.splitlines() if line.startswith("+") and not line.startswith("+++"))


def mutant_diff(mutant_name):
    """The unified diff of a mutant against the original function (what `mutmut show` prints)."""
    from mutmut.mutation.diff_apply import get_diff_for_mutant

    return get_diff_for_mutant(mutant_name)


def status(code):
    return {0: "no test failed", 33: "no test calls it", 5: "no test calls it", None: "not run"}.get(code, f"exit {code}")


def sort_key(name):
    stem, _, number = name.rpartition("_")
    return stem, int(number) if number.isdigit() else 0


if __name__ == "__main__":
    main()
