"""Speed of the selection engine, against the naive evaluator measured in the same run.

Prints, for each example engine:
- combinations/second of the naive evaluator (assemble the full M(jw) per combination and
  solve N x N at every grid frequency), of the raw low-rank evaluator on the full grid, and of
  the search as it runs (low-rank + screening on witness frequencies), with ratios;
- the whole CLI run (``select-approximants ENGINE --fmax 50``) wall time, in a subprocess.

Goals (issue 4): search >= 100x naive combinations/second; CLI on staged_combustion < 2 s.
"""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from selector.selection.evaluate import naive_gains                 # noqa: E402
from selector.model import load_engine                     # noqa: E402
from selector.search import search                         # noqa: E402
from selector.selection import Problem                     # noqa: E402
from selector.spec import ScoringSpec                      # noqa: E402


def naive_rate(P: Problem, rows: np.ndarray) -> float:
    eng, f = P.engine, P.f_hz
    We = np.abs(naive_gains(eng, f))
    t = time.perf_counter()
    for row in rows:
        Wa = naive_gains(eng, f, P.selection_map(row))
        float(np.max(np.abs(np.abs(Wa) - We) / We))
    return len(rows) / (time.perf_counter() - t)


def lowrank_rate(P: Problem, rows: np.ndarray) -> float:
    t = time.perf_counter()
    P.evaluator.max_errors(rows)
    return len(rows) / (time.perf_counter() - t)


def main() -> int:
    rng = np.random.default_rng(0)
    print(f"{'engine':20s} {'N':>3s} {'L':>3s} {'naive c/s':>10s} {'low-rank c/s':>13s} "
          f"{'ratio':>6s} {'search c/s':>11s} {'ratio':>7s} {'evaluated':>10s} "
          f"{'search s':>9s} {'CLI wall s':>10s}")
    ok = True
    for path in sorted((ROOT / "engines").glob("*.yaml")):
        eng = load_engine(path)
        P = Problem(eng, ScoringSpec.for_engine(eng, fmax=50.0))
        rows = rng.integers(0, len(P.common), (20, len(P.slots)))
        rn = naive_rate(P, rows)
        rows = rng.integers(0, len(P.common), (400, len(P.slots)))
        rl = lowrank_rate(P, rows)
        t = time.perf_counter()
        s = search(eng, 50.0, compare=False, budget=300_000)
        ts = time.perf_counter() - t
        rs = s.evaluated / ts
        t = time.perf_counter()
        subprocess.run([sys.executable, "-m", "selector.cli", str(path), "--fmax", "50",
                        "--no-progress"], cwd=ROOT, stdout=subprocess.DEVNULL,
                       stderr=subprocess.DEVNULL)
        tc = time.perf_counter() - t
        print(f"{eng.name:20s} {eng.n_variables:3d} {eng.n_links:3d} {rn:10.0f} {rl:13.0f} "
              f"{rl / rn:6.1f} {rs:11.0f} {rs / rn:7.1f} {s.evaluated:10d} {ts:9.2f} {tc:10.2f}")
        if path.stem == "staged_combustion":
            ok &= rs / rn >= 100 and tc < 2.0
            print(f"  goals on {path.stem}: search/naive >= 100x: {rs / rn >= 100}; "
                  f"CLI < 2 s: {tc < 2.0}" + ("" if s.feasible else
                                               "  (model infeasible at its tolerance: the "
                                               "search ran to its budget)"))
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
