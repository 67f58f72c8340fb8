"""The bugs of issue 15, planted one at a time in a copy of the core: tests/core must catch each
without ../shared and without any Hypothesis test, so on every Hypothesis seed.

    .venv/bin/python benchmarks/planted_bugs.py      # about a minute a bug on 2 busy cores

Each bug is a one-line edit of addon/core. Where another change has rewritten that line, the bug
is reported as 'not planted' (update its pattern here) rather than silently passed. Exits 1 when a
bug is missed or cannot be planted.
"""

import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent

BUGS = {
    "an off-by-one in a region's cumulative energy across its columns": (
        "energy.py", "block = self.energy[y0:y1, x0:x1]\n        if row_weights is None:",
        "block = self.energy[y0:y1 - 1, x0:x1]\n        if row_weights is None:"),
    "an off-by-one in a region's cumulative energy down its rows": (
        "energy.py", "block = self.energy[y0:y1, x0:x1]\n        if column_weights is None:",
        "block = self.energy[y0:y1, x0:x1 - 1]\n        if column_weights is None:"),
    "an off-by-one in a rectangle's energy": (
        "energy.py", "return float(self.column_profile(x0, y0, x1, y1).sum())",
        "return float(self.column_profile(x0, y0, x1 - 1, y1).sum())"),
    "a variance cut that only tries the longest side": (
        "variance_cut.py", "            axes.reverse()\n",
        "            axes.reverse()\n        axes = axes[:1] if axes[0][1].size else axes[1:]\n"),
    "the irradiance error divided per normal instead of by the mean": (
        "irradiance.py", "error = (lights - probe) / mean if mean > 0.0",
        "error = (lights - probe) / np.maximum(probe, 1e-300) if mean > 0.0"),
    "a Y-rotation sign error": (
        "sphere.py", "return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])",
        "return np.array([[c, 0.0, -s], [0.0, 1.0, 0.0], [s, 0.0, c]])"),
}


def main():
    missed = 0
    for name, (module, original, planted) in BUGS.items():
        with tempfile.TemporaryDirectory() as folder:
            copy = Path(folder)
            for part in ("addon", "tests", "pyproject.toml"):
                source = REPO / part
                (shutil.copytree if source.is_dir() else shutil.copy)(source, copy / part)
            target = copy / "addon" / "core" / module
            code = target.read_text(encoding="utf-8")
            if original not in code:
                print(f"NOT PLANTED  {name}: addon/core/{module} no longer has {original.strip()!r}")
                missed += 1
                continue
            target.write_text(code.replace(original, planted, 1), encoding="utf-8")
            result = subprocess.run(
                [sys.executable, "-m", "pytest", "tests/core", "-q", "-x", "-m", "not hypothesis", "-p", "no:cacheprovider"],
                cwd=copy, capture_output=True, text=True, env=dict(os.environ, MEDIAN_CUT_LIGHTS_NO_SHARED="1"))
            failed = [line.split(" ")[1] for line in result.stdout.splitlines() if line.startswith("FAILED ")]
            if result.returncode == 1 and failed:
                print(f"caught       {name}: {failed[0]}")
            else:
                print(f"MISSED       {name} (pytest exit {result.returncode})")
                missed += 1
    sys.exit(1 if missed else 0)


if __name__ == "__main__":
    main()
