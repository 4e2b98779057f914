"""The LP relaxation's lower bound (issue 24) beside the exhausted levels, and why it is weak.

For each engine (synthetic, ``tests/synthetic.py``, seed 0, fmax 50 Hz, with 13, 20 and 40
delays at 5 %; the bundled ``engines/multi_chamber.yaml`` at 5 % and 2 %), both metrics:

* the relaxation (:func:`selector.selection.relaxation.relaxation_bound`): its bound, the LP
  optimum, the frequencies in the LP / where a remainder bound holds / of the grid, the highest
  of those, LPs solved, time;
* the exact level scan alone with a short limit (``--level-time``): the exhausted-level bound;
* why the relaxation cannot do more, on the cheapest combination (every delay dropped, 0
  states): its largest grid error, split into the part an LP can see (the gain *above* the
  exact one, ``(|W| - |We|)/d``) and the part it cannot (gain lost), below and above the
  highest usable frequency.

The machine may be shared: the times are wall times of this run.

Run: ``.venv/bin/python benchmarks/bench_relaxation.py [--level-time 10] [--k 13 20 40]``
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

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import numpy as np  # noqa: E402
from tabulate import tabulate  # noqa: E402

from selector.model import load_engine  # noqa: E402
from selector.selection.algorithms import LevelScan, Limits  # noqa: E402
from selector.selection.problem import Problem  # noqa: E402
from selector.selection.relaxation import relaxation_bound  # noqa: E402
from selector.spec import ScoringSpec  # noqa: E402
from synthetic import synthetic_engine  # noqa: E402

HEAD = ["engine", "delays", "tol %", "metric", "relaxation bound", "LP optimum",
        "frequencies LP / usable / grid", "usable up to Hz", "LPs", "time s",
        "levels exhausted (scan, limit)", "cheapest: max error %",
        "gain above, f <= usable %", "gain lost, f <= usable %", "gain above, f > usable %"]


def row(name, eng, tol, metric, level_time):
    spec = ScoringSpec.for_engine(eng, fmax=50.0, tolerance=tol, metric=metric)
    p = Problem(eng, spec)
    r = relaxation_bound(p)
    ev = p.evaluator
    cheapest = [int(np.argmin(c)) for c in p.costs]
    W = ev.gains(cheapest)[0]
    side = (np.abs(W) - np.abs(ev.We)) / ev.denom                 # > 0: gain above the exact
    low = ev.f_hz <= r.highest_hz
    scan = "-"
    if level_time > 0 and metric == "modulus":
        out = LevelScan().run(p, Limits(time_limit=level_time))
        scan = f"{out.lower_bound} ({level_time:g} s)"
    return [name, len(p.slots), 100 * tol, metric, r.lower_bound, f"{r.optimum:.3f}",
            f"{r.frequencies} / {r.usable} / {r.grid}", f"{r.highest_hz:.1f}", r.rounds,
            f"{r.elapsed:.1f}", scan, f"{100 * ev.max_errors(cheapest)[0][0]:.1f}",
            f"{100 * max(side[low].max(), 0):.1f}", f"{100 * max(-side[low].min(), 0):.1f}",
            f"{100 * max(side[~low].max(), 0) if (~low).any() else 0:.1f}"]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--level-time", type=float, default=10.0,
                    help="time limit of the level scan beside it, s (0: none run)")
    ap.add_argument("--k", type=int, nargs="*", default=[13, 20, 40],
                    help="delays of the synthetic engines")
    args = ap.parse_args(argv)
    print(f"bench_relaxation: {os.cpu_count()} cores, load average "
          f"{' '.join(f'{x:.1f}' for x in os.getloadavg())} at the start")
    cases = [(f"synthetic k={k}", lambda k=k: synthetic_engine(k, 0, check=False), 0.05)
             for k in args.k]
    mc = load_engine(ROOT / "engines/multi_chamber.yaml")
    cases += [("multi_chamber", lambda: mc, 0.05), ("multi_chamber", lambda: mc, 0.02)]
    rows = []
    for name, make, tol in cases:
        eng = make()
        for metric in ("modulus", "complex"):
            t = time.perf_counter()
            rows.append(row(name, eng, tol, metric, args.level_time))
            print(tabulate([rows[-1]], tablefmt="plain"), f"({time.perf_counter() - t:.1f} s)",
                  flush=True)
    print()
    print(tabulate(rows, HEAD, tablefmt="github"))
    print(f"\nload average at the end: {' '.join(f'{x:.1f}' for x in os.getloadavg())}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
