"""Band-optimal fits: speed and quality of the ``+B`` / ``+Bw`` candidate sets, old against new.

Baseline, measured in the same run: the code path before this change (the single module
``selector/approximants/band.py`` of commit :data:`BASELINE_REF`, loaded from git; cvxpy with
Clarabel on the full fitting grid, every fit from its Padé/Paynter starts, in-memory cache
only).  For each engine and family set the same fits -- the keys ``(m, n, band, weights)`` the
search asks for, in its order -- are made by both:

- *cold*: empty caches (new: an empty persistent cache folder);
- *warm, disk*: new code, memory caches cleared, the folder filled by the cold run (a new
  process);
- *warm, memory*: a second request in the same process (both);
- the whole ``Problem(engine, spec)`` construction of the new code, cold and warm (what a
  search pays before it starts).

Quality: the fitted objective (max phase error rad for ``Bn,n``, ``max |F - e^{-jx}|``
otherwise, times ``w`` for ``Bw``) of old and new on the same fine grid, from their
coefficients; how many fits are better / equal / worse (relative 1e-6) and the worst
relative changes.  Then the table of ``Bn,n`` / ``B0,n`` against Padé and Paynter on
``(omega tau)max = 1..12``.

    .venv/bin/python benchmarks/bench_band_optimal.py [--engines a.yaml,b.yaml] [--no-baseline]
"""

from __future__ import annotations

import argparse
import importlib.util
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
os.environ["SELECTOR_CACHE_DIR"] = ""        # the baseline reads it at import: no joblib cache

import selector.approximants.band as band                            # noqa: E402
from selector.approximants.band import api, compare_band            # noqa: E402
from selector.approximants.band.metrics import fine_grid, objective  # noqa: E402
from selector.approximants.band.weights import normalize_weights, weight_on  # noqa: E402
from selector.model import load_engine                               # noqa: E402
from selector.selection import Problem                               # noqa: E402
from selector.selection.candidates import sensitivity_weights        # noqa: E402
from selector.spec import ScoringSpec                                # noqa: E402

#: The commit whose ``selector/approximants/band.py`` is the baseline.
BASELINE_REF = "075149f"
ENGINES = ("engines/staged_combustion.yaml", "engines/multi_chamber.yaml")
ALLPASS = ("B", "P", "Pi")


def load_baseline():
    """The pre-change module, or None (no git, or the commit is not in this repository)."""
    try:
        src = subprocess.run(["git", "-C", str(ROOT), "show",
                              f"{BASELINE_REF}:selector/approximants/band.py"],
                             capture_output=True, text=True, check=True).stdout
    except (OSError, subprocess.CalledProcessError):
        return None
    name = "selector.approximants._band_baseline"
    spec = importlib.util.spec_from_loader(name, loader=None)
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod
    exec(compile(src, f"{BASELINE_REF}:selector/approximants/band.py", "exec"), mod.__dict__)
    return mod


def fit_keys(eng, families):
    """The fits ``(m, n, band, weights)`` the search's candidate lists ask for, in order."""
    spec = ScoringSpec.for_engine(eng, families=families)
    P = Problem(eng, spec)
    fam, keys = spec.families, []
    orders = range(1, min(spec.max_order, band.MAX_ORDER) + 1)
    seen_tau = set()
    for s in P.slots:
        x_max = 2 * np.pi * spec.fmax * s.tau
        if fam.band_fractions and s.tau not in seen_tau:
            seen_tau.add(s.tau)
            keys += [(m, n, band.round_band(f * x_max), None) for n in orders
                     for f in fam.band_fractions for m in sorted({0, n - 1, n})]
    if fam.weighted:
        for i, s in enumerate(P.slots):
            x_max = 2 * np.pi * spec.fmax * s.tau
            w = normalize_weights(sensitivity_weights(P.evaluator, i, x_max))
            keys += [(m, n, band.round_band(x_max), w) for n in orders
                     for m in sorted({0, n - 1, n})]
    return spec, list(dict.fromkeys(keys))


def new_fit(key):
    m, n, b, w = key
    return band.fit_band(m, n, b) if w is None else band.fit_weighted(m, n, b, w)


def old_fit(old, key):
    m, n, b, w = key
    return old.fit_band(m, n, b) if w is None else old.fit_weighted(m, n, b, w)


def timed(fn, keys):
    t0, c0 = time.perf_counter(), time.process_time()
    fits = [fn(k) for k in keys]
    return fits, time.perf_counter() - t0, time.process_time() - c0


def true_error(key, fit):
    m, n, b, w = key
    x = fine_grid(b)
    return objective(fit.num, fit.den, m == n, x, None if w is None else weight_on(w, x, b))


def run_engine(path, old, out):
    eng = load_engine(path)
    for families in ("+B", "+Bw"):
        spec, keys = fit_keys(eng, families)
        tag = f"{eng.name} {families} ({len(keys)} fits, {len(eng.delays)} delays)"
        rows = []
        with tempfile.TemporaryDirectory(prefix="bench-band-") as tmp:
            os.environ["SELECTOR_CACHE_DIR"] = tmp
            api.clear_caches()
            new, t_cold, c_cold = timed(new_fit, keys)
            counts = band.fit_counts()
            api.clear_caches()
            _, t_disk, c_disk = timed(new_fit, keys)
            _, t_mem, c_mem = timed(new_fit, keys)
            api.clear_caches()
            t0 = time.perf_counter()
            Problem(eng, spec)
            p_disk = time.perf_counter() - t0
            with tempfile.TemporaryDirectory(prefix="bench-band-") as tmp2:
                os.environ["SELECTOR_CACHE_DIR"] = tmp2
                api.clear_caches()
                t0 = time.perf_counter()
                Problem(eng, spec)
                p_cold = time.perf_counter() - t0
        os.environ["SELECTOR_CACHE_DIR"] = "off"
        if old is not None:
            old.fit_band.cache_clear()
            olds, o_cold, oc_cold = timed(lambda k: old_fit(old, k), keys)
            _, o_mem, oc_mem = timed(lambda k: old_fit(old, k), keys)
            rows.append(("baseline cold (pre-change code)", o_cold, oc_cold, o_cold))
            rows.append(("baseline warm (memory)", o_mem, oc_mem, o_cold))
        base = rows[0][1] if rows else None
        rows += [("new cold (empty caches)", t_cold, c_cold, base),
                 ("new warm (disk, memory cleared)", t_disk, c_disk, base),
                 ("new warm (memory)", t_mem, c_mem, base),
                 ("new Problem(engine, spec), cold", p_cold, None, base),
                 ("new Problem(engine, spec), warm (disk)", p_disk, None, base)]
        print(f"\n{tag}: {counts.fitted} fits computed, {counts.solves} convex solves")
        print(f"  {'what':<42} {'wall s':>8} {'cpu s':>8} {'baseline/this':>14}")
        for what, wall, cpu, ref in rows:
            ratio = f"{ref / wall:14.1f}" if ref else f"{'-':>14}"
            cpu_s = f"{cpu:8.2f}" if cpu is not None else f"{'-':>8}"
            print(f"  {what:<42} {wall:8.3f} {cpu_s} {ratio}")
        out.append((tag, t_cold))
        if old is not None:
            quality(keys, olds, new)


def quality(keys, olds, new):
    e_old = np.array([true_error(k, f) for k, f in zip(keys, olds)])
    e_new = np.array([true_error(k, f) for k, f in zip(keys, new)])
    rel = (e_new - e_old) / np.maximum(e_old, 1e-300)
    tiny = np.maximum(e_old, e_new) < 1e-12                 # rounding level of the error
    worse = (rel > 1e-6) & ~tiny
    print(f"  quality (fine grid): new better in {np.sum(rel < -1e-6)}, equal (1e-6) in "
          f"{np.sum(np.abs(rel) <= 1e-6)}, worse in {np.sum(worse)} "
          f"(+{np.sum((rel > 1e-6) & tiny)} both below 1e-12) of {len(keys)}; "
          f"median change {np.median(rel):+.1e}")
    for i in np.argsort(-np.where(worse, rel, -np.inf))[:min(5, int(np.sum(worse)))]:
        m, n, b, w = keys[i]
        print(f"    worse: {'Bw' if w else 'B'}{m},{n}@{b:g}  old {e_old[i]:.6e}  "
              f"new {e_new[i]:.6e}  ({rel[i]:+.1e})")
    for i in np.argsort(rel)[:3]:
        m, n, b, w = keys[i]
        print(f"    better: {'Bw' if w else 'B'}{m},{n}@{b:g}  old {e_old[i]:.6e}  "
              f"new {e_new[i]:.6e}  ({rel[i]:+.1e})")


def accuracy_table(bands, orders):
    table = {(b, n): {(r.family, r.m): r for r in compare_band(n, b, ms=(0, n))}
             for b in bands for n in orders}
    sub = (f"{'band':>5} {'n':>2} | {'Bn,n':>8} {'Pn,n':>8} {'Pin,n':>8} | "
           f"{'B0,n':>19} {'P0,n':>19} {'Pi0,n':>19}")
    print("\nmax phase error (deg) of the all-pass members; amplitude / phase deg of m = 0")
    print(sub)
    print("-" * len(sub))
    beats = cells = 0
    for (b, n), r in table.items():
        ap = [r[f, n].phase_deg if (f, n) in r else float("nan") for f in ALLPASS]
        lp = [(r[f, 0].amplitude, r[f, 0].phase_deg) if (f, 0) in r else (float("nan"),) * 2
              for f in ALLPASS]
        best = min(v for v in ap[1:] if v == v)
        if ap[1] > 0.01:
            cells += 1
            beats += ap[0] < best * (1 - 1e-3)
        mark = "*" if ap[0] < best * (1 - 1e-3) else " "
        print(f"{b:5g} {n:2d} | {ap[0]:8.3g}{mark}{ap[1]:8.3g} {ap[2]:8.3g} | "
              + " ".join(f"{a:8.3g} /{p:9.3g}" for a, p in lp))
    print(f"(* = Bn,n below the best of Pn,n and Pin,n by > 0.1 %; where Padé's error exceeds "
          f"0.01 deg, B wins in {beats} of {cells} cells)")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--engines", default=",".join(e for e in ENGINES if (ROOT / e).exists()))
    ap.add_argument("--no-baseline", action="store_true", help="new code only")
    ap.add_argument("--bands", default=",".join(str(b) for b in range(1, 13)))
    ap.add_argument("--orders", type=int, default=6)
    args = ap.parse_args(argv)
    old = None if args.no_baseline else load_baseline()
    if old is None and not args.no_baseline:
        print(f"baseline {BASELINE_REF} not available (git): new code only")
    os.environ["SELECTOR_CACHE_DIR"] = "off"     # the new code never touches the user's cache
    new_fit((1, 1, 0.123, None))           # imports and first calls are not timed
    api.clear_caches()
    if old is not None:
        old.fit_band(1, 1, 0.123)          # import cvxpy, compile one shape: not timed
        old.fit_band.cache_clear()
    out = []
    for e in filter(None, args.engines.split(",")):
        run_engine(ROOT / e, old, out)
    with tempfile.TemporaryDirectory(prefix="bench-band-") as tmp:
        os.environ["SELECTOR_CACHE_DIR"] = tmp
        accuracy_table([float(b) for b in args.bands.split(",")], range(1, args.orders + 1))


if __name__ == "__main__":
    main()
