"""Selection at scale (issue 12): ``auto`` against the level scan alone, 2 to 40 delays.

One run measures, each with the same wall-time limit for both algorithms:

* synthetic engines (``tests/synthetic.py`` :func:`synthetic_engine`, seed 0, fmax 50 Hz, 5 %) with
  k = 2, 3, 5, 8, 13, 20, 30, 40 delays;
* the bundled 13-delay multi-chamber engine (``engines/multi_chamber.yaml``) at 20, 5 and 2 %;
* the selection of ``make demo`` (``engines/staged_combustion.yaml``, fmax 50, default
  settings, through :func:`selector.selection.select`): its wall time (best of three) is the
  baseline, and the
  multi-chamber engine is run once more so that the whole selection takes 10x that baseline
  (the issue's goal: a verified answer at 5 % and 2 % in under 10x the demo's time): auto's
  time limit is 10x the baseline less 1.5x what ``select`` adds outside the algorithm
  (building the problem, the comparisons, the stability verdict), measured in the runs with
  the common limit.

Every run goes through ``select`` with its default comparisons (as the demo does), so the times
are like for like.  Columns: wall time (s), the answer (added states, max error), the lower
bound and what proved it, the gap, ``proven`` (the answer is minimal), ``stopped_by``, rows
scored, and the LP relaxation's bound alone (:func:`selector.selection.relaxation.
relaxation_bound` on the same problem, with its time; ``auto`` reports it when it beats the
exhausted levels; ``benchmarks/bench_relaxation.py`` shows why it rarely does).  A run without a feasible set shows its best set's error.  The machine may be shared:
the times are wall times of this run, the ratios the ones to read.

Run: ``.venv/bin/python benchmarks/bench_scale.py [--time-limit 20] [--k 2 3 5 ...]``
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests"))           # the synthetic engine family

# one BLAS thread, as the CLI (selector.cli._single_threaded_blas) and the tests: BLAS threads
# on small batched systems only add contention (set before numpy loads)
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

from tabulate import tabulate  # noqa: E402

from selector.model import load_engine  # noqa: E402
from selector.selection import select  # noqa: E402
from selector.selection.algorithms import Auto, Limits, LevelScan  # noqa: E402
from selector.selection.problem import Problem  # noqa: E402
from selector.selection.relaxation import relaxation_bound  # noqa: E402
from selector.spec import ScoringSpec  # noqa: E402
from synthetic import synthetic_engine  # noqa: E402

HEAD = ["engine", "delays", "tol %", "algorithm", "limit s", "time s", "states", "error %",
        "lower bound", "gap", "proven", "stopped by", "rows scored", "relaxation bound"]


def relaxation(eng, spec) -> str:
    """The relaxation's bound on the problem of ``eng`` and ``spec``, with its time."""
    r = relaxation_bound(Problem(eng, spec))
    return "-" if r is None else f"{r.lower_bound} ({r.elapsed:.1f} s)"


def run(eng, spec, algorithm, time_limit):
    """One selection through the library; its table row (without the engine columns)."""
    t = time.perf_counter()
    sel = select(eng, spec, algorithm, limits=Limits(time_limit=time_limit))
    dt = time.perf_counter() - t
    return sel, [algorithm.name, f"{time_limit:g}", f"{dt:.1f}",
                 sel.added_states if sel.feasible else "none",
                 f"{100 * sel.max_error:.2f}" + ("" if sel.feasible else " (best)"),
                 f"{sel.lower_bound} ({sel.lower_bound_reason})",
                 sel.gap if sel.feasible else "-", sel.proven, sel.stopped_by, sel.evaluated], dt


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--time-limit", type=float, default=20.0,
                    help="wall-time limit of every run, s (default 20)")
    ap.add_argument("--k", type=int, nargs="*", default=[2, 3, 5, 8, 13, 20, 30, 40],
                    help="delays of the synthetic engines")
    ap.add_argument("--tolerances", type=float, nargs="*", default=[0.2, 0.05, 0.02],
                    help="tolerances on the multi-chamber engine")
    args = ap.parse_args(argv)
    T = args.time_limit
    print(f"bench_scale: {os.cpu_count()} cores, load average "
          f"{' '.join(f'{x:.1f}' for x in os.getloadavg())} at the start; time limit {T:g} s")

    # the baseline: make demo's selection
    demo = load_engine(ROOT / "engines/staged_combustion.yaml")
    dspec = ScoringSpec.for_engine(demo, fmax=50.0)
    select(demo, dspec)                                        # warm-up (imports, caches)
    t_demo = float("inf")
    for _ in range(3):                   # the best of three: the stricter baseline
        t = time.perf_counter()
        dsel = select(demo, dspec)
        t_demo = min(t_demo, time.perf_counter() - t)
    print(f"\nmake demo's selection (staged_combustion, fmax 50, default settings): "
          f"{t_demo:.2f} s, {dsel.added_states} states, {100 * dsel.max_error:.2f} %, "
          f"proven {dsel.proven}")

    rows = []
    for k in args.k:
        eng = synthetic_engine(k, 0, check=False)
        spec = ScoringSpec.for_engine(eng, fmax=50.0, tolerance=0.05)
        relax = relaxation(eng, spec)
        for alg in (Auto(), LevelScan()):
            _, r, _ = run(eng, spec, alg, T)
            rows.append([f"synthetic k={k}", len(eng.delays), 5.0] + r + [relax])
            print(tabulate([rows[-1]], tablefmt="plain"), flush=True)

    mc = load_engine(ROOT / "engines/multi_chamber.yaml")
    mc_rows, goal = [], []
    for tol in args.tolerances:
        spec = ScoringSpec.for_engine(mc, fmax=50.0, tolerance=tol)
        overhead = 0.0
        relax = relaxation(mc, spec)
        for alg in (Auto(), LevelScan()):
            _, r, dt = run(mc, spec, alg, T)
            mc_rows.append(["multi_chamber", len(mc.delays), 100 * tol] + r + [relax])
            print(tabulate([mc_rows[-1]], tablefmt="plain"), flush=True)
            # what select adds to the algorithm's limit (the problem, the comparisons), from
            # the runs that used all of it
            overhead = max(overhead, dt - T)
        # the goal run: the whole selection in 10x the demo's time (what select adds varies
        # from run to run: a margin of half of it)
        limit = max(10 * t_demo - 1.5 * overhead, 0.1 * t_demo)
        sel, r, dt = run(mc, spec, Auto(), limit)
        mc_rows.append(["multi_chamber", len(mc.delays), 100 * tol] + r + [relax])
        print(tabulate([mc_rows[-1]], tablefmt="plain"), flush=True)
        goal.append([100 * tol, f"{limit:.1f}", f"{dt:.1f}", f"{dt / t_demo:.1f}",
                     sel.added_states if sel.feasible else "none",
                     f"{100 * sel.max_error:.2f}", sel.lower_bound,
                     sel.gap if sel.feasible else "-", sel.proven])

    print("\nSynthetic engines (seed 0, fmax 50 Hz, tolerance 5 %), same time limit for both:")
    print(tabulate(rows, HEAD, tablefmt="github"))
    print("\nMulti-chamber engine (13 delays, fmax 50 Hz):")
    print(tabulate(mc_rows, HEAD, tablefmt="github"))
    print(f"\nGoal (issue 12): a verified answer on the multi-chamber engine in under 10x make "
          f"demo's selection ({t_demo:.2f} s in this run): auto with a time limit of 10x that "
          f"less 1.5x what select adds (measured in the runs above):")
    print(tabulate(goal, ["tol %", "limit s", "time s", "time / demo", "states", "error %",
                          "lower bound", "gap", "proven"], tablefmt="github"))
    print(f"\nload average at the end: {' '.join(f'{x:.1f}' for x in os.getloadavg())}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
