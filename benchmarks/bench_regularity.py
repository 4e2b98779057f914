"""Benchmark of the regularity check of a loaded model (``selector.model.checks.check_regular``).

Chain models of N first-order lags with a delay every 500 links and an algebraic mixing row every
700 (the generator of tests/test_hardening.py).  Baseline, measured in the same run: the dense
test the tool used before -- the SVD of the equilibrated ``M(s)`` at the same four points -- up
to N = 1000 (at N = 3000 it took 273 s and 3 GB in ``show``).  Also the whole ``load_engine``
(YAML, equations, matrices, every check) per size.

Run: ``.venv/bin/python benchmarks/bench_regularity.py``
"""

from __future__ import annotations

import os
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")     # as the CLI runs

import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))

from selector.model import load_engine  # noqa: E402
from selector.model.checks import check_regular  # noqa: E402
from test_hardening import chain_model  # noqa: E402


def dense_check(engine) -> float:
    """The former test: SVD of equilibrated M(s) at the same four points; returns min ratio."""
    rng = np.random.default_rng(20170101)
    mags = np.array([0.1, 3.0, 60.0, 1000.0]) * rng.uniform(0.7, 1.4, 4)
    s = mags * np.exp(1j * rng.uniform(0.2, 1.4, 4))
    M = engine.characteristic_matrix(s)
    M = M / np.abs(M).max(axis=2, keepdims=True)
    M = M / np.abs(M).max(axis=1, keepdims=True)
    sv = np.linalg.svd(M, compute_uv=False)
    return float((sv[:, -1] / sv[:, 0]).max())


def best_of(fn, repeat=3) -> float:
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def main() -> None:
    print(f"{'N':>6} {'load (s)':>9} {'sparse check (s)':>17} {'dense SVD (s)':>14} {'ratio':>8}")
    with tempfile.TemporaryDirectory() as d:
        for n in (100, 300, 1000, 3000):
            path = Path(d) / f"chain{n}.yaml"
            path.write_text(chain_model(n))
            load = best_of(lambda: load_engine(path), repeat=1 if n > 1000 else 3)
            eng = load_engine(path)
            sparse_t = best_of(lambda: check_regular(eng))
            if n <= 1000:
                dense_t = best_of(lambda: dense_check(eng), repeat=1)
                print(f"{n:6d} {load:9.3f} {sparse_t:17.4f} {dense_t:14.3f} "
                      f"{dense_t / sparse_t:8.0f}x")
            else:
                print(f"{n:6d} {load:9.3f} {sparse_t:17.4f} {'(skipped)':>14} {'':>8}")


if __name__ == "__main__":
    main()
