"""Speed of the low-rank evaluator against the naive solve, like for like (same rows, same
frequencies, same error), measured in the same run.

For each bundled engine (fmax 50 Hz, its own tolerance), the same random combination rows are
scored three ways on the same frequencies and must give the same errors:

* *naive*: the full ``M(jω)`` assembled per combination and an ``N x N`` solve per frequency
  (:func:`selector.selection.evaluate.naive_gains`), then the error with the evaluator's
  denominators;
* *low-rank*: :meth:`~selector.selection.evaluate.LowRankEvaluator.max_errors`, the rank-L
  update ``W = X_o - P_o Δ (I + G Δ)^{-1} Y`` (one ``L x L`` solve per frequency and row);
* *sparse*: :meth:`~selector.selection.evaluate.LowRankEvaluator.screen_max_errors`, the update
  of the delays-dropped reference on the links a row approximates (``k x k``), which the scans
  use to screen on witness frequencies.

Frequencies: the full scoring grid, and a 12-point subset (the level scan's witness count);
rows: random ones, and rows of a low level (two slots approximated, the others ``none``: where
the sparse update pays).  Each ratio divides rows/s by the naive rows/s *on the same
frequencies and rows*.  (An earlier version
of this script divided the search's screened rows/s -- most rows decided on one to twelve
witness frequencies -- by the naive full-grid rows/s, a "1811x" that compared different work.)
The search's own rows/s and the CLI's wall time are printed beside, without a ratio.

Run: ``.venv/bin/python benchmarks/bench_search.py``; exit 1 if the evaluators disagree.
"""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

# one BLAS thread, as the CLI (selector.cli._single_threaded_blas) and the tests: BLAS threads
# on small batched systems only add contention (set before numpy loads)
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import numpy as np  # noqa: E402

from tabulate import tabulate  # noqa: E402

from selector.model import load_engine  # noqa: E402
from selector.selection import Problem, select  # noqa: E402
from selector.selection.evaluate import naive_gains  # noqa: E402
from selector.spec import ScoringSpec, relative_error  # noqa: E402

#: Naive rows per measurement (each an N x N solve per frequency), low-rank rows.
N_NAIVE, N_FAST = 20, 400

#: The level scan's number of witness frequencies.
N_WITNESS = 12


def naive_errors(P: Problem, rows: np.ndarray, idx) -> tuple[np.ndarray, float]:
    """Max error of each row by the naive solve on ``P.f_hz[idx]``, and the rows/s."""
    ev = P.evaluator
    f, We, den = P.f_hz[idx], ev.We[idx], ev.denom[idx]
    out = np.empty(len(rows))
    t = time.perf_counter()
    for r, row in enumerate(rows):
        Wa = naive_gains(P.engine, f, P.selection_map(row), channels=ev.channels)
        out[r] = relative_error(Wa, We, den, ev.metric).max()
    return out, len(rows) / (time.perf_counter() - t)


def timed(fn, rows, idx) -> tuple[np.ndarray, float]:
    """``fn(rows, idx)[0]`` and the rows/s (best of three)."""
    best = np.inf
    for _ in range(3):
        t = time.perf_counter()
        m = fn(rows, idx)[0]
        best = min(best, time.perf_counter() - t)
    return m, len(rows) / best


def main() -> int:
    rng = np.random.default_rng(0)
    print(f"bench_search: {os.cpu_count()} cores, load average "
          f"{' '.join(f'{x:.1f}' for x in os.getloadavg())}")
    table, ok = [], True
    for path in sorted((ROOT / "engines").glob("*.yaml")):
        eng = load_engine(path)
        P = Problem(eng, ScoringSpec.for_engine(eng, fmax=50.0))
        ev = P.evaluator
        sizes = np.array([len(c) for c in P.slot_candidates])
        rand = rng.integers(0, sizes, (N_FAST, len(sizes)))
        nf = len(P.f_hz)
        witness = np.unique(np.linspace(0, nf - 1, N_WITNESS).astype(int))
        # a low level: two slots approximated, the others "none" (what the scans screen first)
        none = np.array([[a.name for a in c].index("none") for c in P.slot_candidates])
        low = np.repeat(none[None], N_FAST, axis=0)
        for r in low:
            two = rng.choice(len(sizes), size=min(2, len(sizes)), replace=False)
            r[two] = rng.integers(0, sizes[two])
        for label, rows, idx in (("full grid", rand, np.arange(nf)),
                                 ("12 witnesses", rand, witness),
                                 ("12 witnesses, 2 slots", low, witness)):
            mn, rn = naive_errors(P, rows[:N_NAIVE], idx)
            ml, rl = timed(ev.max_errors, rows, idx)
            ms, rs = timed(ev.screen_max_errors, rows, idx)
            agree = np.allclose(ml[:N_NAIVE], mn, rtol=1e-6, atol=1e-12) and \
                np.allclose(ms[:N_NAIVE], mn, rtol=1e-6, atol=1e-12)
            ok &= agree
            table.append([eng.name, eng.n_variables, eng.n_links, label, len(idx), f"{rn:.0f}",
                          f"{rl:.0f}", f"{rl / rn:.1f}", f"{rs:.0f}", f"{rs / rn:.1f}",
                          "yes" if agree else "NO"])
        print(tabulate(table[-3:], tablefmt="plain"), flush=True)

    print("\nRows/s on the same frequencies (ratios against the naive solve there):")
    print(tabulate(table, ["engine", "N", "L", "rows, frequencies", "nf", "naive rows/s",
                           "low-rank rows/s", "low-rank / naive", "sparse rows/s",
                           "sparse / naive", "same errors"], tablefmt="github"))

    # the search and the CLI as they run (no ratio: different work per row)
    runs = []
    for path in sorted((ROOT / "engines").glob("*.yaml")):
        if path.stem == "multi_chamber":
            continue                      # bench_scale.py covers it
        eng = load_engine(path)
        spec = ScoringSpec.for_engine(eng, fmax=50.0)
        t = time.perf_counter()
        sel = select(eng, spec, comparisons=None)
        ts = time.perf_counter() - t
        t = time.perf_counter()
        subprocess.run([sys.executable, "-m", "selector.cli", str(path), "--fmax", "50",
                        "--no-progress"], cwd=ROOT, stdout=subprocess.DEVNULL,
                       stderr=subprocess.DEVNULL)
        tc = time.perf_counter() - t
        runs.append([eng.name, sel.added_states if sel.feasible else "none", sel.proven,
                     sel.evaluated, f"{ts:.2f}", f"{sel.evaluated / ts:.0f}", f"{tc:.2f}"])
    print("\nThe search (auto, default settings) and the whole CLI run, wall time:")
    print(tabulate(runs, ["engine", "states", "proven", "rows scored", "search s",
                          "search rows/s", "CLI s"], tablefmt="github"))
    if not ok:
        print("the evaluators disagree (see 'same errors')")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
