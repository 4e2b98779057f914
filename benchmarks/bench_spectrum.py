"""Benchmark of the exact characteristic roots (issue 5).

For the example engines and a random 100-variable, 10-link delay system: time of
:func:`selector.roots.exact_roots` in the band (fmax = 50 Hz), whether the argument-principle
count is certified and matches, the number of roots and the largest backward error.  Baseline,
measured in the same run: the peers' method alone (TRACE-DDE / DDE-BIFTOOL style: eigenvalues of
the Chebyshev collocation, no refinement, no count) at the same degree, with its own largest
backward error over the eigenvalues in the box; and the argument-principle count with the
dense-LU evaluator instead of the low-rank one (N >= 16 only).

Second table: the ``--modes-tol 0.05,0.2`` search on the staged-combustion engine against the
gain-only search of the same run (like for like: same spec, limits, no comparisons), with the
number of spectrum checks the search asked for and the cost of one check (the exact test
without tracking, as the search uses it, against the full report with the paper's tracking).

Run: ``.venv/bin/python benchmarks/bench_spectrum.py``
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from selector.analysis import roots as R
from selector.analysis.spectrum import analyze_spectrum, modes_check
from selector.analysis.roots import characteristic, counting
from selector.model import Engine, load_engine

ROOT = Path(__file__).resolve().parents[1]
FMAX = 50.0


def random_engine(n=100, L=10, seed=1) -> Engine:
    """A stable-ish random model: time constants 2-50 ms, delays 1-30 ms, sparse delayed coupling."""
    rng = np.random.default_rng(seed)
    D = np.diag(rng.uniform(0.002, 0.05, n))
    B = np.eye(n) + 0.3 * rng.standard_normal((n, n)) / np.sqrt(n)
    C = np.zeros((n, L))
    for l in range(L):
        C[rng.choice(n, 5, replace=False), l] = 0.5 * rng.standard_normal(5)
    names = tuple(f"x{i}" for i in range(n))
    links = [(names[i], f"t{l}") for l, i in enumerate(rng.choice(n, L, replace=False))]
    delays = {f"t{l}": float(rng.uniform(0.001, 0.03)) for l in range(L)}
    return Engine(name=f"random-{n}x{L}", variables=names, inputs=(), equations=names, D=D, B=B,
                  C=C, E=np.zeros((n, 0)), links=links, delays=delays)


def main() -> None:
    engines = [load_engine(p) for p in sorted((ROOT / "engines").glob("*.yaml"))]
    engines.append(random_engine())
    head = (f"{'engine':22} {'N':>4} {'L':>3} {'time s':>8} {'count':>6} {'match':>6} "
            f"{'roots':>6} {'max resid':>10} | {'colloc s':>8} {'ratio':>6} {'resid':>9} "
            f"| {'dense AP s':>10} {'lowrank AP s':>12}")
    print(f"exact roots in the band 0..1.2*{FMAX:g} Hz (box Re s >= -20 fmax)")
    print(head)
    print("-" * len(head))
    for e in engines:
        t0 = time.perf_counter()
        rs = R.exact_roots(e, FMAX)
        t_exact = time.perf_counter() - t0
        # baseline: collocation eigenvalues only, same degree
        radius = max(rs.box[2], abs(rs.box[0]))
        t0 = time.perf_counter()
        lam = R.collocation_eigenvalues(e, None, radius=radius)
        t_col = time.perf_counter() - t0
        box = lam[(lam.real >= rs.box[0]) & (np.abs(lam.imag) <= rs.box[2])]
        col_res = R.backward_error(e, box).max() if box.size else np.nan
        vert = counting.box_vertices((rs.box[0], rs.box[1], -rs.box[2], rs.box[2]))
        if e.n_variables >= characteristic.FAST_MIN_N:
            t0 = time.perf_counter()
            R.winding_number(e, vert, fast=False)
            t_dense = f"{time.perf_counter() - t0:10.2f}"
            t0 = time.perf_counter()
            R.winding_number(e, vert)
            t_low = f"{time.perf_counter() - t0:12.2f}"
        else:
            t_dense, t_low = f"{'-':>10}", f"{'-':>12}"
        cnt = "-" if rs.certified_count is None else str(rs.certified_count)
        res = rs.residuals.max() if rs.residuals.size else 0.0
        print(f"{e.name[:22]:22} {e.n_variables:>4} {e.n_links:>3} {t_exact:8.2f} {cnt:>6} "
              f"{str(rs.count_matches):>6} {len(rs.roots):>6} {res:10.1e} | {t_col:8.2f} "
              f"{t_exact / max(t_col, 1e-9):6.1f} {col_res:9.1e} | {t_dense} {t_low}")
    print("\nratio = exact_roots time / collocation-only time; resid = backward error "
          "sigma_min(M)/scale (collocation eigenvalues: unrefined, may include spurious ones)")


def modes_search() -> None:
    from selector.selection import LevelScan, select
    from selector.spec import ScoringSpec
    e = load_engine(ROOT / "engines" / "staged_combustion.yaml")
    spec = ScoringSpec.for_engine(e)
    rs = R.exact_roots(e, spec.fmax)
    print(f"\n--modes-tol 0.05,0.2 on {e.name} (fmax {spec.fmax:g} Hz)")
    head = (f"{'search':34} {'time s':>8} {'ratio':>6} {'checks':>7} {'feasible':>9} "
            f"{'states':>7}")
    print(head)
    print("-" * len(head))
    t0 = time.perf_counter()
    base = select(e, spec, LevelScan(), comparisons=None)
    t_gain = time.perf_counter() - t0
    print(f"{'gain only':34} {t_gain:8.2f} {1.0:6.2f} {0:>7} {str(base.feasible):>9} "
          f"{base.added_states:>7}")
    for cap in (3.0, 10.0):
        check = modes_check(e, spec.fmax, 0.05, 0.2, max_decrement=cap, roots=rs)
        calls = [0]

        def accept(m, check=check):
            calls[0] += 1
            return check(m)
        t0 = time.perf_counter()
        sel = select(e, spec, LevelScan(), comparisons=None, accept=accept)
        t = time.perf_counter() - t0
        print(f"{f'modes, decrement <= {cap:g}':34} {t:8.2f} {t / t_gain:6.2f} {calls[0]:>7} "
              f"{str(sel.feasible):>9} {sel.added_states:>7}")
    m = base.selection_map
    n = 10
    t0 = time.perf_counter()
    for _ in range(n):
        analyze_spectrum(e, m, spec.fmax, roots=rs, tracking=False)
    t_fast = (time.perf_counter() - t0) / n
    t0 = time.perf_counter()
    analyze_spectrum(e, m, spec.fmax, roots=rs, tracking=True)
    t_full = time.perf_counter() - t0
    print(f"one check: exact test {1e3 * t_fast:.1f} ms; full report with tracking "
          f"{1e3 * t_full:.1f} ms (ratio {t_full / t_fast:.1f})")


if __name__ == "__main__":
    main()
    modes_search()
