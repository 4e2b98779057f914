"""Speed of the exact step responses (method of steps) against the approximated ones.

For the staged-combustion engine (and the other example engines for scale): the end time ``T``
of :func:`selector.timedomain.default_end_time`, then on the same ``[0, T]``

- exact, one run: :func:`selector.timedomain.integrate` at the step the adaptive run ends with
  (all inputs at once);
- exact, adaptive: :func:`selector.timedomain.exact_step_response` (step halving to 1e-4, every
  run it needs);
- approximated, the selected set and ``all P1,1``: :func:`control.step_response` on the assembled
  ODE (:func:`selector.timedomain.approximate_step_response`), on the same grid as the exact
  run, and on the 1001 output points only (exact for a step input at any spacing).

Times are the best of 3; ratios are exact time / approximated time, measured in the same run.

Run: ``.venv/bin/python benchmarks/bench_timedomain.py``
"""

from __future__ import annotations

import os
import sys
import time
from pathlib import Path

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")      # as the CLI: small matrices, BLAS threads only contend

import numpy as np                                         # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from selector.analysis import timedomain as td                    # noqa: E402
from selector.model import load_engine                    # noqa: E402
from selector.analysis.roots import exact_roots                    # noqa: E402
from selector.analysis.system import assemble                      # noqa: E402

FMAX = 50.0
SELECTIONS = {   # the search's choice at 5 % (engine file comments); P2,2 elsewhere
    "staged-combustion": {"tau22r": "P1,1", "tau22": "Pi3,3", "tau26": "T0,1",
                          "taukcr": "none", "taukc": "P1,1"},
}


def best(fn, repeat=3):
    out, t = None, np.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        t = min(t, time.perf_counter() - t0)
    return t, out


def main() -> None:
    paths = [ROOT / "engines/staged_combustion.yaml"] + sorted(
        p for p in (ROOT / "engines").glob("*.yaml") if p.name != "staged_combustion.yaml")
    head = (f"{'engine':18} {'T s':>6} {'h s':>8} {'steps':>6} {'est':>8} | {'exact 1 run':>11} "
            f"{'adaptive':>9} | {'approx grid':>11} {'ratio':>6} | {'approx 1001':>11} "
            f"{'ratio':>6} | {'P1,1 grid':>9} {'ratio':>6}")
    print("step responses, exact (SDIRK2, method of steps) vs approximated (python-control); "
          "seconds, best of 3; ratio = exact 1 run / approximated")
    print(head)
    print("-" * len(head))
    td.approximate_step_response(assemble(load_engine(paths[0]), SELECTIONS["staged-combustion"]),
                                 np.linspace(0, 0.1, 11),
                                 list(load_engine(paths[0]).channels.values()))   # imports
    for path in paths:
        eng = load_engine(path)
        end = td.default_end_time(eng, FMAX, exact_roots(eng, FMAX))
        T = end.t_end
        chans = list(eng.channels.values())
        t_adapt, ex = best(lambda: td.exact_step_response(eng, None, T), repeat=1)
        h = ex.accuracy.h
        outs = list(dict.fromkeys(c.output for c in chans))
        t_run, tr = best(lambda: td.integrate(eng, h, T, None, outs))
        sel = SELECTIONS.get(eng.name, {d: "P2,2" for d in eng.delays if eng.links_of(d)})
        sys_sel = assemble(eng, sel, outs)
        sys_p11 = assemble(eng, {d: "P1,1" for d in sel}, outs)
        t_grid, _ = best(lambda: td.approximate_step_response(sys_sel, tr.t, chans))
        pts = np.linspace(0.0, tr.t[-1], 1001)
        t_pts, _ = best(lambda: td.approximate_step_response(sys_sel, pts, chans))
        t_p11, _ = best(lambda: td.approximate_step_response(sys_p11, tr.t, chans))
        est = max(ex.accuracy.estimate.values())
        print(f"{eng.name[:18]:18} {T:6.3f} {h:8.2e} {tr.steps:>6} {est:8.1e} | "
              f"{t_run:11.4f} {t_adapt:9.4f} | {t_grid:11.4f} {t_run / t_grid:6.2f} | "
              f"{t_pts:11.4f} {t_run / t_pts:6.2f} | {t_p11:9.4f} {t_run / t_p11:6.2f}")
    print("\nest = estimated relative error of the exact responses (step halving); adaptive = "
          "every run of the step-size control (h and h/2 at least)")


if __name__ == "__main__":
    main()
