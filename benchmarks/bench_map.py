"""Benchmark of stability maps (issue 25) on the staged-combustion engine.

The plane: the GG (preburner) pressure ``p22b`` -- a throttle quantity of
``engines/staged_combustion.yaml`` (85 .. 115 % of the file's 32 MPa) -- against the GG
conversion delay ``tau22`` (80 .. 200 % of its 11 ms; ``--x``, ``--y`` change them), ``N x N``
grid points (21 by default, 7 with ``--quick``).  The exact boundary's crossings are at
65-90 Hz: give ``--fmax 100`` to put them in the band the sets are scored on.  In one run:

1. the exact grid (roots, verdicts, abscissae) and its boundary curves on 1 loky worker and on
   2 (the same answer is checked: verdicts and curves);
2. the map of the selection the gains alone choose (``select`` at ``--fmax``) and of the
   comparison sets: all P1,1, delays dropped, the preliminary choice -- the displacement of each
   boundary from the exact one (fraction of the axes' ranges, the max-norm of the unit square)
   and the grid points whose verdict differs;
3. the selection with ``--map-tol`` (default 0.01) as a criterion (the exact grid of step 1
   reused): its set, states and displacement, and whether delays-dropped's is within it.

The machine may be shared: the times are what they are under that load (the ratio 1 -> 2
workers is measured in the same run).

Run: ``.venv/bin/python benchmarks/bench_map.py [--quick] [--n N] [--fmax F] [--map-tol X]``
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

# one BLAS thread, as the CLI (selector.cli._single_threaded_blas) and the tests: BLAS threads
# on small systems only add contention (set before numpy loads; the loky workers have one too)
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import numpy as np                                                      # noqa: E402

from selector.executor import JoblibPool                          # noqa: E402
from selector.batch.stability_map import Plane, exact_map, parse_axis, run_map   # noqa: E402
from selector.model import load_engine                                  # noqa: E402
from selector.selection import Limits                                   # noqa: E402
from selector.spec import ScoringSpec                                   # noqa: E402

ENGINE = str(ROOT / "engines" / "staged_combustion.yaml")


def _disp(m) -> str:
    d = m.displacement
    if d is None or d.distance is None:
        return "no boundary"
    return f"{100 * d.distance:.2f} % (x {100 * d.x_fraction:.2f} %, y {100 * d.y_fraction:.2f} %)"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="7 x 7 grid")
    ap.add_argument("--n", type=int, default=None, help="grid points per axis (default 21)")
    ap.add_argument("--fmax", type=float, default=None, help="band, Hz (default the file's)")
    ap.add_argument("--map-tol", type=float, default=0.01)
    ap.add_argument("--time-limit", type=float, default=600.0,
                    help="of the --map-tol selection's search (s)")
    ap.add_argument("--plots", metavar="DIR", help="also write map.png and map_tol.png there")
    ap.add_argument("--x", default="p22b:85%:115%", metavar="NAME:FROM:TO",
                    help="first axis (default p22b:85%%:115%%)")
    ap.add_argument("--y", default="tau22:80%:200%", metavar="NAME:FROM:TO",
                    help="second axis (default tau22:80%%:200%%)")
    args = ap.parse_args(argv)
    n = args.n or (7 if args.quick else 21)
    plane = Plane.of(ENGINE, parse_axis(f"{args.x}:{n}", ENGINE),
                     parse_axis(f"{args.y}:{n}", ENGINE))
    eng = load_engine(ENGINE)
    spec = ScoringSpec.for_engine(eng, {} if args.fmax is None else {"fmax": args.fmax})
    print(f"plane {plane.x.name} {plane.x.lo:.4g}..{plane.x.hi:.4g} x {plane.y.name} "
          f"{plane.y.lo:.4g}..{plane.y.hi:.4g}, {n} x {n} points, fmax {spec.fmax:g} Hz")
    times, maps = {}, {}
    for jobs in (1, 2):
        with JoblibPool(jobs, "loky") as pool:
            t0 = time.perf_counter()
            maps[jobs] = exact_map(plane, spec.fmax, pool)
            times[jobs] = time.perf_counter() - t0
        print(f"exact map on {jobs} worker(s): {times[jobs]:.1f} s (grid {maps[jobs].grid_s:.1f} s "
              f"on the workers, boundary curves {maps[jobs].boundary_s:.1f} s here)")
    a, b = maps[1], maps[2]
    same = np.array_equal(a.verdicts, b.verdicts) and len(a.curves) == len(b.curves) and all(
        np.allclose(p.y, q.y) for p, q in zip(a.curves, b.curves))
    print(f"speed-up 1 -> 2 workers: {times[1] / times[2]:.2f}x (the grid alone "
          f"{a.grid_s / b.grid_s:.2f}x); same answer: {same}")
    ex = maps[2]
    v = np.asarray(ex.verdicts)
    print(f"exact: {int((v == 1).sum())} stable, {int((v == 0).sum())} unstable, "
          f"{int((v == -1).sum())} not decided; {len(ex.curves)} boundary curve(s), crossings "
          + ", ".join(f"{c.f_hz.min():.1f}..{c.f_hz.max():.1f} Hz" for c in ex.curves))
    t0 = time.perf_counter()
    smap, sel, _ = run_map(plane, spec, jobs=2, exact=ex)
    print(f"maps of the sets: {time.perf_counter() - t0:.1f} s")
    for m in smap.approximated:
        print(f"  {m.label:15s} {m.added_states:3d} states  displacement {_disp(m)}; "
              f"{len(m.disagreements)} of {n * n} verdicts differ  "
              + ", ".join(f"{k}={s}" for k, s in m.selection.items()))
    if args.plots:
        from selector.output.plots import plot_map
        plot_map(smap, Path(args.plots) / "map.png")
    t0 = time.perf_counter()
    held, hsel, _ = run_map(plane, spec, jobs=2, exact=ex, map_tol=args.map_tol,
                         limits=Limits(time_limit=args.time_limit))
    kept, dropped = held.model("selected"), held.model("delays dropped")
    print(f"--map-tol {args.map_tol:g}: {time.perf_counter() - t0:.1f} s; feasible "
          f"{hsel.feasible}, {kept.added_states} states, displacement {_disp(kept)}, "
          f"{len(kept.disagreements)} verdicts differ  "
          + ", ".join(f"{k}={s}" for k, s in kept.selection.items()))
    within = kept.displacement.within(args.map_tol) and not kept.disagreements
    dropped_within = dropped.displacement.within(args.map_tol) and not dropped.disagreements
    print(f"map-tol set within {100 * args.map_tol:g} %: {within}; delays dropped within: "
          f"{dropped_within}")
    if not hsel.feasible:
        print("  " + hsel.failure)
    if args.plots:
        plot_map(held, Path(args.plots) / "map_tol.png")
    return 0


if __name__ == "__main__":
    sys.exit(main())
