"""One engine's exact search on 1 and 2 local workers and on a 2-worker Dask ``LocalCluster``,
like for like, in one run (issue 24).

The bundled 13-delay engine (``engines/multi_chamber.yaml``, fmax 50 Hz) at 5 % and 2 %; the
problem (grid, candidates, reference solve) is built once per tolerance and every
configuration searches that same object, so the frequencies and the work are the same; each
ratio divides by the 1-worker figure measured in the same run.

1. *Bounds after T seconds* (``--time-limit``, default 60 s): the default search (``auto``)
   with 1 worker (the three steps in turn), 2 local workers (the upper bound beside the tree
   scan) and the Dask cluster: the levels proven, the lower bound, the upper bound.
2. *Exact-scan speed*: every row of one fixed level (``--level``, default 7: 7,471,332 rows)
   scored by the level scan on 1 and 2 local workers and on the cluster: rows per second, the
   speedup, the per-worker rate, and the time of that level on 32 workers projected from the
   measured rates (Amdahl: the serial share ``s = 2 T2 / T1 - 1`` measured on 2 workers,
   with the CPU seconds of the driver and its local workers, start-up included, beside it:
   what the parallel run spent beyond the serial one is its overhead, the rest idle cores),
   ``T32 = T1 (s + (1 - s) / 32)``).  The local workers' start-up (spawn, import, the scan's
   state read) is inside their time, the cluster's workers are up before: hence a large level.
3. *Time to a proven minimum* at 5 % on 2 workers, or the lower bound reached within
   ``--prove-limit`` (default 900 s).

The machine must be quiet: the ratios are only as good as the cores are free (the run prints
the load average before and after).  ``--quick``: 8 s searches, level 5, a 30 s proof (a smoke
test of the script, not a measurement).

Run: ``.venv/bin/python benchmarks/bench_parallel.py [--quick] [--parts 1 2 3]``; exit 1 if the answers of the
fixed level differ between the configurations (they must be identical, bit for bit).
"""

from __future__ import annotations

import argparse
import os
import resource
import tempfile
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")
# the workers' bytecode cached as an installed package has it (in a folder of its own, not the
# tree), as bench_startup.py does: without it every worker process compiles selector's modules
# again at its start (0.7-1.2 s instead of 0.3 s here, where PYTHONDONTWRITEBYTECODE is set)
os.environ.pop("PYTHONDONTWRITEBYTECODE", None)
os.environ.setdefault("PYTHONPYCACHEPREFIX", os.path.join(tempfile.gettempdir(),
                                                          "selector-bench-pycache"))

import numpy as np  # noqa: E402
from tabulate import tabulate  # noqa: E402

from selector.model import load_engine  # noqa: E402
from selector.selection import Problem  # noqa: E402
from selector.selection.algorithms import Auto, LevelScan, Limits, Workers  # noqa: E402
from selector.spec import ScoringSpec  # noqa: E402

ENGINE = ROOT / "engines" / "multi_chamber.yaml"


def _load() -> str:
    return " ".join(f"{x:.2f}" for x in os.getloadavg())


def _problem(tol: float) -> Problem:
    eng = load_engine(ENGINE)
    return Problem(eng, ScoringSpec.for_engine(eng, fmax=50.0, tolerance=tol))


class _Cluster:
    """The 2-worker ``LocalCluster``, started when its first row asks for it: the local rows
    run before it exists (an idle cluster and its client in this process cost the loky rows
    8-9 s of CPU on level 7: 1.42x instead of 1.87x in one run), its workers are up before its
    own rows (their start is not timed)."""

    def __init__(self, wanted: bool):
        self.wanted, self.cluster, self.client = wanted, None, None

    def get(self):
        if self.client is None and self.wanted:
            try:
                from distributed import Client, LocalCluster
            except ImportError:
                print("distributed not installed: no Dask rows")
                self.wanted = False
                return None
            self.cluster = LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                        dashboard_address=":0")
            self.client = Client(self.cluster)
        return self.client

    def close(self):
        if self.client is not None:
            self.client.close()
            self.cluster.close()


def _configs(cluster: _Cluster):
    """``(name, workers)`` rows, local ones first; the Dask row's workers made on use."""
    out = [("1 worker", lambda: Workers(1)), ("2 local workers", lambda: Workers(2))]
    if cluster.wanted:
        out.append(("Dask LocalCluster, 2 workers",
                    lambda: Workers(backend="dask", client=cluster.get())))
    return out


def _busy(client) -> float:
    """Seconds until the cluster runs no task (a time-limited search's tasks must not overlap
    the next measurement); 0 without a cluster."""
    t = time.perf_counter()
    while client is not None and any(client.processing().values()):
        time.sleep(0.2)
    return time.perf_counter() - t


def bounds(problems, configs, seconds: float, cluster=None) -> list:
    rows = []
    for name, make in configs:                  # every local row before the cluster starts
        for tol, P in problems.items():
            w = make()
            if w.client is None and w.backend == "dask":
                continue
            t = time.perf_counter()
            o = Auto(workers=w).run(P, Limits(time_limit=seconds))
            dt = time.perf_counter() - t
            late = _busy(w.client)
            if late > 0.5:
                print(f"({name}: the cluster ran tasks {late:.1f} s after the search returned)")
            rows.append([f"{tol:.0%}", name, o.searched_up_to if o.searched_up_to is not None
                         else "all", o.lower_bound,
                         P.cost(o.row) if o.feasible else "-", o.lower_bound_reason,
                         f"{dt:.1f}"])
    rows.sort(key=lambda r: r[0], reverse=True)         # by tolerance, as before
    return rows


def _cpu() -> float:
    """CPU seconds (user + system) of this process and of its ended children (the local
    workers, once their pool is shut)."""
    me, kids = (resource.getrusage(w) for w in (resource.RUSAGE_SELF, resource.RUSAGE_CHILDREN))
    return me.ru_utime + me.ru_stime + kids.ru_utime + kids.ru_stime


def scan_speed(P, configs, level: int):
    rows, outs, t1 = [], [], None
    for name, make in configs:
        w = make()
        if w.client is None and w.backend == "dask":
            continue
        w = Workers(w.jobs, w.backend, w.scheduler, w.client, pool_rows=0)
        t, c = time.perf_counter(), _cpu()
        o = LevelScan(start=level, stop_at=level, workers=w).run(P)
        dt = time.perf_counter() - t
        cpu = _cpu() - c if w.backend != "dask" else None
        outs.append(o)
        n = w.n_jobs if w.backend != "dask" else len(w.client.scheduler_info()["workers"])
        t1 = dt if t1 is None else t1
        serial = max(0.0, min(1.0, 2 * dt / t1 - 1)) if n == 2 else None
        t32 = t1 * (serial + (1 - serial) / 32) if serial is not None else None
        rows.append([name, o.evaluated, f"{dt:.1f}", "-" if cpu is None else f"{cpu:.1f}",
                     f"{o.evaluated / dt:,.0f}",
                     f"{t1 / dt:.2f}x", f"{o.evaluated / dt / n:,.0f}",
                     "-" if serial is None else f"{serial:.2f}",
                     "-" if t32 is None else f"{t32:.1f} s"])
    same = all(np.array_equal(o.per_channel, outs[0].per_channel) and
               o.evaluated == outs[0].evaluated and o.pareto == outs[0].pareto for o in outs)
    return rows, same


def prove(P, seconds: float):
    t = time.perf_counter()
    o = Auto(workers=Workers(2)).run(P, Limits(time_limit=seconds))
    dt = time.perf_counter() - t
    ub = P.cost(o.row) if o.feasible else None
    return [["5%", "2 local workers", ub, o.lower_bound, "yes" if ub == o.lower_bound else
             f"no (gap {ub - o.lower_bound})" if ub is not None else "no", f"{dt:.1f}",
             o.lower_bound_reason]]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="8 s searches, level 5, a 30 s proof")
    ap.add_argument("--time-limit", type=float, default=None)
    ap.add_argument("--level", type=int, default=None)
    ap.add_argument("--prove-limit", type=float, default=None)
    ap.add_argument("--no-dask", action="store_true", help="local workers only")
    ap.add_argument("--parts", nargs="+", type=int, choices=(1, 2, 3), default=(1, 2, 3),
                    help="which parts to run (default all: 1 bounds, 2 scan speed, 3 proof)")
    a = ap.parse_args(argv)
    seconds = a.time_limit or (8.0 if a.quick else 60.0)
    level = a.level if a.level is not None else (5 if a.quick else 7)
    prove_s = a.prove_limit or (30.0 if a.quick else 900.0)
    print(f"load average before: {_load()} (cpus: {os.cpu_count()})")
    problems = {tol: _problem(tol) for tol in (0.05, 0.02)}
    cluster = _Cluster(not a.no_dask)
    try:
        configs = _configs(cluster)
        same = True
        if 1 in a.parts:
            print(f"\n1. bounds after {seconds:g} s (auto)\n")
            print(tabulate(bounds(problems, configs, seconds, cluster),
                           headers=["tol", "workers", "levels proven up to", "lower bound",
                                    "upper bound", "how", "wall s"], tablefmt="github"))
        if 2 in a.parts:
            print(f"\n2. exact-scan speed: every row of level {level} (level scan, 5 %)\n")
            rows, same = scan_speed(problems[0.05], configs, level)
            print(tabulate(rows, headers=["workers", "rows", "wall s", "CPU s", "rows/s",
                                          "speedup", "rows/s per worker", "serial share",
                                          "level on 32 workers (projected)"],
                           tablefmt="github"))
            print("answers of the level identical in every configuration: "
                  f"{'yes' if same else 'NO'}")
        if 3 in a.parts:
            print(f"\n3. proof at 5 % on 2 local workers, within {prove_s:g} s\n")
            print(tabulate(prove(problems[0.05], prove_s),
                           headers=["tol", "workers", "upper bound", "lower bound", "proven",
                                    "wall s", "how"], tablefmt="github"))
    finally:
        cluster.close()
    print(f"\nload average after: {_load()}")
    return 0 if same else 1


if __name__ == "__main__":
    sys.exit(main())
