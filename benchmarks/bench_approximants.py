"""Benchmark of the approximant library (issue 2).

1. Build every family up to order 20 (cold caches) and evaluate all of them on a 2000-point
   grid with the vectorized section product, against a baseline measured in the same run:
   a Python loop of ``numpy.polyval`` per approximant.
2. Realization error at high order at tau = 1 ms: the cascade of sections versus the companion
   form (``scipy.signal.tf2ss``), frequency response on omega*tau in [0, 30] against exact
   rational evaluation, and eigenvalues against the poles, side by side.

Run: ``.venv/bin/python benchmarks/bench_approximants.py``
"""

from __future__ import annotations

import time
from fractions import Fraction

import numpy as np

from selector.approximants import candidates, evaluate
from selector.approximants import names as _names
from selector.approximants.realization import companion, frequency_response
from selector.approximants.accuracy import max_errors


def best_of(fn, repeat=5):
    ts = []
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t)
    return min(ts)


def exact_response(a, x):
    out = []
    for xv in x:
        xf = Fraction(float(xv))
        def ev(c):
            re = im = Fraction(0)
            for k, ck in enumerate(c):
                t = Fraction(float(ck)) * xf**k
                if k % 4 == 0: re += t
                elif k % 4 == 1: im += t
                elif k % 4 == 2: re -= t
                else: im -= t
            return re, im
        p, q = ev(a.num)
        r, s = ev(a.den)
        d = r * r + s * s
        out.append(complex(float((p * r + q * s) / d), float((q * r - p * s) / d)))
    return np.array(out)


def main():
    print("== build and evaluate all families up to order 20, 2000-point grid")
    t = time.perf_counter()
    _names._build.cache_clear()
    _names._candidates.cache_clear()
    aps = candidates(20)
    t_build = time.perf_counter() - t
    x = np.linspace(0, 30, 2000)
    t_vec = best_of(lambda: evaluate(aps, x))
    t_loop = best_of(lambda: [np.polyval(a.num[::-1], 1j * x) / np.polyval(a.den[::-1], 1j * x)
                              for a in aps])
    t_cached = best_of(lambda: candidates(20))
    t_max = best_of(lambda: max_errors(aps, 3.456), repeat=2)
    print(f"  {len(aps)} distinct approximants")
    print(f"  {'step':48s} {'time (s)':>10s} {'ratio':>8s}")
    print(f"  {'build all (exact coefficients, roots, sections)':48s} {t_build:10.3f}")
    print(f"  {'candidates(20) again (cached)':48s} {t_cached:10.2e}")
    print(f"  {'baseline: polyval loop per approximant':48s} {t_loop:10.4f} {1.0:8.2f}")
    print(f"  {'evaluate(): vectorized section product':48s} {t_vec:10.4f} {t_vec / t_loop:8.2f}")
    print(f"  {'max_errors(): true maxima of dA, dphi, all':48s} {t_max:10.3f}")

    print("\n== realization at tau = 1e-3 s: cascade (ours) vs companion (tf2ss)")
    print(f"  {'approximant':12s} {'FR err casc':>12s} {'FR err comp':>12s} "
          f"{'eig err casc':>13s} {'eig err comp':>13s} {'max|A| casc':>12s} {'max|A| comp':>12s}")
    tau = 1e-3
    xs = np.linspace(0, 30, 61)
    from selector.approximants import approximant
    for name in ["P10,10", "Pi10,10", "R10(T0,2)", "P15,15", "P20,20", "Pi20,20", "T0,20",
                 "R20(P1,1)"]:
        a = approximant(name)
        ref = exact_response(a, xs)
        poles = a.poles(tau)
        row = []
        for A, B, C, D in (a.state_space(tau, spectral=name.startswith("R")), companion(a, tau)):
            H = frequency_response(A, B, C, D, 1j * xs / tau)
            fr = np.max(np.abs(H - ref) / np.abs(ref))
            ev = np.linalg.eigvals(A)
            eig = np.max(np.min(np.abs(ev[:, None] - poles[None, :]), axis=1) / np.abs(ev))
            row.append((fr, eig, np.max(np.abs(A))))
        (f1, e1, m1), (f2, e2, m2) = row
        print(f"  {name:12s} {f1:12.1e} {f2:12.1e} {e1:13.1e} {e2:13.1e} {m1:12.2e} {m2:12.2e}")
    print("  (chains realized with spectral=True: exact power-of-two similarity; without it the\n"
          "   k-fold poles of a chain scatter by ~eps**(1/k) in eig, the response is unchanged)")


if __name__ == "__main__":
    import warnings
    warnings.simplefilter("ignore")      # tf2ss warns about badly conditioned coefficients
    main()
