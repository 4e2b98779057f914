"""Benchmark of the command's start (issue 22): what a selection costs beyond numpy and scipy.

Wall time of fresh processes, measured in the same run and interleaved (so a busy machine
slows every row alike):

- baseline: ``python -c "import numpy, scipy.linalg"`` (what any tool of this kind pays);
- ``import selector.commands.select`` (the command's imports alone);
- ``select-approximants engines/staged_combustion.yaml --fmax 50`` (the whole selection:
  imports, engine file, search, comparisons, spectrum, text report);
- the same with selector's bytecode neither there nor written (a copy of ``selector/`` never
  compiled, ``PYTHONDONTWRITEBYTECODE`` set; numpy's and scipy's as installed): what every run
  costs where nothing byte-compiled selector, e.g. an editable install in a container that sets
  that variable (``make`` byte-compiles it, as pip does an installed package).

Each row is the best of ``--repeat`` runs (and the median), with its difference from and ratio
to the baseline, and the best CPU time (user + system: steadier than the wall time on a shared
machine, but the goal is the wall time).  Goal: the selection at most 0.3 s above the baseline.  The command runs as
``python -m selector.cli`` from the repository root with this checkout first on ``sys.path``,
BLAS single-threaded in every process (as the CLI sets it), bytecode cached (in a temporary
folder) as for an installed package, one warm-up run of each case first.

Run: ``.venv/bin/python benchmarks/bench_startup.py [--repeat 7]``
"""

from __future__ import annotations

import argparse
import os
import resource
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
ENGINE = "engines/staged_combustion.yaml"

SELECT = ["-m", "selector.cli", ENGINE, "--fmax", "50", "--no-progress"]
#: (label, argv, compiled): ``compiled`` False runs with no bytecode cache at all
CASES = [
    ("baseline: import numpy, scipy.linalg", ["-c", "import numpy, scipy.linalg"], True),
    ("import selector.commands.select", ["-c", "import selector.commands.select"], True),
    (f"select-approximants {ENGINE} --fmax 50", SELECT, True),
    ("  the same, nothing byte-compiled", SELECT, False),
]
#: the row the goal is on
GOAL_ROW = 2


def _env() -> dict:
    env = dict(os.environ)
    # bytecode cached as an installed package has it (in a folder of its own, not the tree):
    # without it every run compiles selector's 22,000 lines again
    env.pop("PYTHONDONTWRITEBYTECODE", None)
    env["PYTHONPYCACHEPREFIX"] = os.path.join(tempfile.gettempdir(), "selector-bench-pycache")
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT), *filter(None, [env.get("PYTHONPATH")])])
    for var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        env[var] = "1"
    env.setdefault("MPLBACKEND", "Agg")
    return env


def _wall(argv, env, cwd=ROOT) -> tuple[float, float]:
    """Wall time and CPU time (user + system) of one fresh process."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t = time.perf_counter()
    subprocess.run([sys.executable, *argv], cwd=cwd, env=env, check=True,
                   stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    wall = time.perf_counter() - t
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    return wall, (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)


def measure(repeat: int) -> list[tuple[str, float, float, float]]:
    """``(label, best, median, best CPU)`` of each case, the runs interleaved case by case."""
    env = _env()
    with tempfile.TemporaryDirectory() as bare:
        # ``python -m`` looks in its working folder first: the copy's, with the engines beside it
        shutil.copytree(ROOT / "selector", Path(bare) / "selector",
                        ignore=shutil.ignore_patterns("__pycache__"))
        (Path(bare) / "engines").symlink_to(ROOT / "engines")
        bare_env = {**env, "PYTHONDONTWRITEBYTECODE": "1", "PYTHONPATH": bare}
        bare_env.pop("PYTHONPYCACHEPREFIX")
        runs = [(env, ROOT) if compiled else (bare_env, bare) for _, _, compiled in CASES]
        for (_, argv, _), run in zip(CASES, runs):    # warm the file cache and the bytecode once
            _wall(argv, *run)
        times = {label: [] for label, _, _ in CASES}
        for _ in range(repeat):
            for (label, argv, _), run in zip(CASES, runs):
                times[label].append(_wall(argv, *run))
    return [(label, min(w for w, _ in ts), statistics.median(w for w, _ in ts),
             min(c for _, c in ts)) for label, ts in times.items()]


def table(rows) -> str:
    base, base_cpu = rows[0][1], rows[0][3]
    lines = [f"{'':46s} {'best (s)':>9s} {'median (s)':>11s} {'- baseline (s)':>15s} "
             f"{'/ baseline':>11s} {'CPU (s)':>8s} {'- baseline':>11s}"]
    for label, best, med, cpu in rows:
        lines.append(f"{label:46s} {best:9.3f} {med:11.3f} {best - base:15.3f} "
                     f"{best / base:11.2f} {cpu:8.3f} {cpu - base_cpu:11.3f}")
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=7, help="runs of each case (best of)")
    args = ap.parse_args(argv)
    print(f"== start-up wall time, best of {args.repeat} (python {sys.version.split()[0]}, "
          f"{os.cpu_count()} cores)")
    rows = measure(max(1, args.repeat))
    print(table(rows))
    over = rows[GOAL_ROW][1] - rows[0][1]
    print(f"selection above the baseline: {over:.3f} s (goal <= 0.3 s: "
          f"{'met' if over <= 0.3 else 'NOT met'})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
