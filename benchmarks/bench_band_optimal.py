"""Band-optimal approximants Bm,n against Padé and Paynter of the same order (issue 8).

For (omega tau)max = 1..12 and orders n = 1..6 prints the max phase error (deg) of the all-pass
members Bn,n, Pn,n, Pin,n and the max amplitude / phase errors of the low-pass members B0,n,
P0,n, Pi0,n, all on the band; then the lowest order each all-pass family needs for 1 deg and
10 deg; then the fit time against a baseline measured in the same run (building and scoring
the closed-form Padé row of the same order).

    .venv/bin/python benchmarks/bench_band_optimal.py [--bands 1,2,...] [--orders 6]
"""

from __future__ import annotations

import argparse
import time

from selector.approximants.band import compare_band, fit_band, _pade, _row

ALLPASS = ("B", "P", "Pi")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--bands", default=",".join(str(b) for b in range(1, 13)))
    ap.add_argument("--orders", type=int, default=6)
    args = ap.parse_args(argv)
    bands = [float(b) for b in args.bands.split(",")]
    orders = range(1, args.orders + 1)

    fit_band(1, 1, 0.123)                  # import cvxpy, compile one shape: not timed
    t_fit = t_base = 0.0
    nfit = 0
    table = {}
    for band in bands:
        for n in orders:
            t0 = time.perf_counter()
            rows = compare_band(n, band, ms=(0, n))
            t_fit += time.perf_counter() - t0
            nfit += 2
            t0 = time.perf_counter()
            for m in (0, n):               # baseline: the same rows for closed-form Padé
                _row(f"P{m},{n}", "P", m, n, band, *_pade(m, n))
            t_base += time.perf_counter() - t0
            table[band, n] = {(r.family, r.m): r for r in rows}

    head = (f"{'band':>5} {'n':>2} | {'phase deg, all-pass':^26} | "
            f"{'low-pass m=0: amplitude / phase deg':^59}")
    sub = (f"{'':>5} {'':>2} | {'Bn,n':>8} {'Pn,n':>8} {'Pin,n':>8} | "
           f"{'B0,n':>19} {'P0,n':>19} {'Pi0,n':>19}")
    print(head)
    print(sub)
    print("-" * len(sub))
    beats = cells = 0
    for (band, n), r in table.items():
        ap_ = [r[f, n].phase_deg if (f, n) in r else float("nan") for f in ALLPASS]
        lp = [(r[f, 0].amplitude, r[f, 0].phase_deg) if (f, 0) in r else (float("nan"),) * 2
              for f in ALLPASS]
        best = min(v for v in ap_[1:] if v == v)
        if ap_[1] > 0.01:                  # outside Padé's accurate range
            cells += 1
            beats += ap_[0] < best
        mark = "*" if ap_[0] < best * (1 - 1e-3) else " "
        print(f"{band:5g} {n:2d} | {ap_[0]:8.3g}{mark}{ap_[1]:8.3g} {ap_[2]:8.3g} | "
              + " ".join(f"{a:8.3g} /{p:9.3g}" for a, p in lp))
    print(f"(* = Bn,n below the best of Pn,n and Pin,n by > 0.1 %; where Padé's error exceeds "
          f"0.01 deg, B wins in {beats} of {cells} cells)")

    print()
    print("lowest all-pass order for a phase tolerance (max 6 tried; '>' = none)")
    print(f"{'band':>5} | " + " | ".join(f"{tol:>4g} deg: {'B':>3} {'P':>3} {'Pi':>3}"
                                          for tol in (1, 10)))
    for band in bands:
        cols = []
        for tol in (1.0, 10.0):
            need = []
            for f in ALLPASS:
                ok = [n for n in orders if (f, n) in table[band, n]
                      and table[band, n][f, n].phase_deg <= tol]
                need.append(str(min(ok)) if ok else ">")
            cols.append(f"{'':>9}{need[0]:>3} {need[1]:>3} {need[2]:>3}")
        print(f"{band:5g} | " + " | ".join(cols))

    print()
    t0 = time.perf_counter()
    for band in bands:
        for n in orders:
            fit_band(n, n, band)
            fit_band(0, n, band)
    t_hit = time.perf_counter() - t0
    print(f"{'what':<44} {'total s':>9} {'per item ms':>12} {'ratio':>9}")
    print(f"{'baseline: Padé rows (closed form + errors)':<44} {t_base:9.3f} "
          f"{1e3 * t_base / nfit:12.3f} {1.0:9.1f}")
    print(f"{'B fits, cold (SK + trust region, Clarabel)':<44} {t_fit:9.3f} "
          f"{1e3 * t_fit / nfit:12.3f} {t_fit / t_base:9.1f}")
    print(f"{'B fits, cached (lru_cache hit)':<44} {t_hit:9.4f} "
          f"{1e3 * t_hit / nfit:12.4f} {t_hit / t_base:9.3f}")


if __name__ == "__main__":
    main()
