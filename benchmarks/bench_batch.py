"""Benchmark of batch studies (issue 7): variants per second, serial vs 2 cores vs Dask.

A sweep of the gas-generator engine (``engines/gas_generator.yaml``, paper eqs. 1-3):
+-10 % on both delays and 3 values of the mixture ratio k22, ``N`` variants in all.  The same
sweep runs

* serially (``jobs=1``): the baseline, measured in this run;
* on 2 loky worker processes (``jobs=2``);
* on joblib's dask backend with an in-process ``distributed.LocalCluster`` of 2 worker
  processes (what ``--backend dask --scheduler ADDRESS`` does against a real cluster);
* serially again with the cache of the first run (the exact-reference solves are read back).

Each run starts from an empty ``joblib.Memory`` cache (except the last) and includes the robust
search of stage 2, which runs in the parent process (shown separately).  Process start-up is
part of the parallel times: with few, short variants it eats the gain -- use ``--variants`` to
see the steady state.  Results must agree exactly; the script checks it.

Run: ``.venv/bin/python benchmarks/bench_batch.py [--variants N]``
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import textwrap
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from selector.batch import BatchSettings, run_batch  # noqa: E402
from selector.batch.sweep import read_sweep                # noqa: E402


def sweep_file(directory: Path, n_k: int, n_pct: int) -> Path:
    p = directory / "bench_sweep.yaml"
    p.write_text(textwrap.dedent(f"""\
        engine: {ROOT / 'engines' / 'gas_generator.yaml'}
        parameters:
          k22: {{percent: 20, num: {n_k}}}
        delays:
          tau22: {{percent: 10, num: {n_pct}}}
          tau22r: {{percent: 10, num: {n_pct}}}
        settings: {{fmax: 50, tolerance: 0.05}}
        """))
    return p


def strip(d):
    if isinstance(d, dict):
        return {k: strip(v) for k, v in d.items() if k not in ("elapsed_s", "jobs", "backend")}
    if isinstance(d, list):
        return [strip(v) for v in d]
    return d


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--variants", type=int, default=27, choices=(12, 27, 48, 75),
                    help="3 k22 values x n x n delay values (default 27)")
    a = ap.parse_args()
    n_pct = int(round((a.variants / 3) ** 0.5))
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        sw = read_sweep(sweep_file(tmp, 3, n_pct))
        st = BatchSettings().merged(sw.settings)
        n = len(sw.variants)
        rows, ref = [], None

        def run(label, **kw):
            nonlocal ref
            t = time.perf_counter()
            res = run_batch(sw.variants, st, **kw)
            dt = time.perf_counter() - t
            d = strip(res.to_dict())
            if ref is None:
                ref = d
            elif d != ref:
                raise SystemExit(f"{label}: results differ from the serial run")
            rows.append((label, dt, res.robust.elapsed_s))
            return res

        res = run("serial (jobs=1)", jobs=1, cache=tmp / "c1")
        run("loky, jobs=2", jobs=2, cache=tmp / "c2")
        try:
            from distributed import Client, LocalCluster
        except ImportError:
            print("dask.distributed not installed: no dask row", file=sys.stderr)
        else:
            with LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                              dashboard_address=None) as cluster, Client(cluster):
                run("dask LocalCluster, 2 workers", jobs=2, backend="dask",
                    scheduler=cluster.scheduler_address, cache=tmp / "c3")
        run("serial, warm cache", jobs=1, cache=tmp / "c1")

    base = rows[0][1]
    print(f"batch: {n} variants of engines/gas_generator.yaml, fmax 50 Hz, "
          f"{os.cpu_count()} cores; robust set "
          f"{', '.join(f'{k}={v}' for k, v in res.robust.names.items())} "
          f"({res.robust.added_states} states)")
    print(f"{'run':32s} {'wall (s)':>9s} {'variants/s':>11s} {'speed-up':>9s} {'stage 2 (s)':>12s}")
    for label, dt, robust_s in rows:
        print(f"{label:32s} {dt:9.2f} {n / dt:11.2f} {base / dt:8.2f}x {robust_s:12.2f}")


if __name__ == "__main__":
    main()
