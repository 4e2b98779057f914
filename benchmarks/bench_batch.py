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

A second part times **stage 2 alone** (the robust search, issue 12) like for like: a Monte Carlo
sweep of the staged-combustion engine (``--mc N`` random variants, +-10 % on tau22, tau26,
tau22r; tolerance 4 %), stage 1 run once, then stage 2 from the same cache: the full search
(every variant's problem built here, the robust search with every variant active,
:func:`selector.selection.robust_active.select_robust`; serially: the baseline, measured in this
run) against the active-set search that :func:`run_batch` runs
(:func:`selector.batch.stage2.robust_stage`: a few variants searched, the answer verified on
all, serially or on 2 loky workers); ``--full-parallel`` adds the full search's rows on 2
threads (:class:`~selector.executor.JoblibPool`).  The answers must have the same cost, proof
and first level (the sets may differ between ties), and the same errors when the sets agree;
the ratios are printed.  The machine may be shared: the ratio is what it is under that load.

A third part (``--dask-scale N ...``) runs random sweeps of the gas-generator engine of those
sizes on a 2-worker ``distributed.LocalCluster`` (the ``--backend dask`` path): time per
variant, the robust stage's time and the client's memory growth as the sweep grows.

Run: ``.venv/bin/python benchmarks/bench_batch.py [--variants N] [--mc N] [--dask-scale N ...]``
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import tempfile
import textwrap
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from selector.batch import BatchSettings, CachedSolve, run_batch  # noqa: E402
from selector.executor import JoblibPool                     # noqa: E402
from selector.batch.stage2 import robust_stage                     # noqa: E402
from selector.batch.sweep import read_sweep                        # noqa: E402
from selector.selection.robust_active import select_robust        # noqa: E402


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


def mc_sweep(directory: Path, samples: int) -> Path:
    p = directory / "bench_mc.yaml"
    p.write_text(textwrap.dedent(f"""\
        engine: {ROOT / 'engines' / 'staged_combustion.yaml'}
        combine: random
        samples: {samples}
        seed: 1
        delays:
          tau22: {{percent: 10}}
          tau26: {{percent: 10}}
          tau22r: {{percent: 10}}
        settings: {{fmax: 50, tolerance: 0.04}}
        """))
    return p


def proven(r) -> bool:
    return r.feasible and (r.searched_up_to is None or r.searched_up_to >= r.added_states - 1)


def stage2(samples: int, repeats: int = 2, full_parallel: bool = False):
    """Stage 2 like for like, the same variants and cache, best of ``repeats``: the full search
    (every variant's problem built here, :func:`select_robust`) serially -- the baseline -- and
    the active-set search (:func:`selector.batch.stage2.robust_stage`, what :func:`run_batch` runs)
    with its verification serial and on 2 loky workers; with ``full_parallel`` also the full
    search's rows on 2 threads."""
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        sw = read_sweep(mc_sweep(tmp, samples))
        st = BatchSettings(compare=False).merged(sw.settings)
        t = time.perf_counter()
        first = run_batch(sw.variants, st, jobs=2, cache=tmp / "c", stage2_jobs=1)
        t1 = time.perf_counter() - t
        solve = CachedSolve(tmp / "c")
        res = first.variants
        names, own = [r.name for r in res], [r.selection for r in res]

        def full(make):
            with make() as pool:
                t = time.perf_counter()
                problems = pool.map(lambda r: st.problem(r.engine(), solve=solve), res)
                t_build = time.perf_counter() - t
                rob = select_robust(problems, names, own, limits=st.limits, pool=pool)
            return rob, t_build

        def active(jobs):
            return robust_stage(res, st, solve, jobs, "loky", None, 1, False), math.nan

        runs = {"full, serial (baseline)": lambda: full(lambda: JoblibPool(1)),
                "active set, verify serially": lambda: active(1),
                "active set, verify on 2 loky": lambda: active(2)}
        if full_parallel:
            runs["full, 2 threads"] = lambda: full(lambda: JoblibPool(2))
        times, answers = {}, {}
        for _ in range(repeats):
            for label, run in runs.items():
                t, c = time.perf_counter(), time.process_time()
                rob, t_build = run()
                dt, cpu = time.perf_counter() - t, time.process_time() - c
                old = times.get(label)
                if old is None or dt < old[0]:
                    times[label] = (dt, t_build, cpu)
                answers[label] = rob
        ref = answers["full, serial (baseline)"]
        for label, got in answers.items():
            same = (got.added_states, got.feasible, proven(got), got.searched_from) == \
                (ref.added_states, ref.feasible, proven(ref), ref.searched_from)
            if not same:
                raise SystemExit(f"stage 2: the answer of '{label}' differs from the full "
                                 "search's")
            for g, h in zip(got.gaps, ref.gaps):
                if got.names == ref.names and abs(g.max_error - h.max_error) > 1e-12:
                    raise SystemExit(f"stage 2: '{label}' scores variant {g.name} otherwise")
    act = answers["active set, verify serially"]
    fmt = lambda r: ", ".join(f"{k}={v}" for k, v in r.names.items())
    print(f"\nstage 2 (robust search) alone: {samples} random variants of "
          f"engines/staged_combustion.yaml, tolerance 4 %; stage 1 (2 loky jobs, once) "
          f"{t1:.1f} s")
    print(f"full search: {fmt(ref)} ({ref.added_states} states, proven {proven(ref)}, "
          f"{ref.evaluated} combinations scored)")
    print(f"active set:  {fmt(act)} ({act.added_states} states, proven {proven(act)}, "
          f"{act.evaluated} combinations scored over the rounds)")
    print(f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores (a shared machine: "
          "the ratios are under that load); cpu/wall: cores this process kept busy (not its "
          "worker processes)")
    print(f"{'stage 2':32s} {'wall (s)':>9s} {'build (s)':>10s} {'cpu/wall':>9s} {'speed-up':>9s}")
    base = times["full, serial (baseline)"][0]
    for label, (dt, build, cpu) in times.items():
        b = "" if math.isnan(build) else f"{build:.2f}"
        print(f"{label:32s} {dt:9.2f} {b:>10s} {cpu / dt:9.2f} {base / dt:8.2f}x")
    print("(build: every variant's problem, in the full search; the active set builds only the "
          "problems of its variants, inside its time)")


def gg_random(directory: Path, samples: int) -> Path:
    p = directory / f"bench_gg_{samples}.yaml"
    p.write_text(textwrap.dedent(f"""\
        engine: {ROOT / 'engines' / 'gas_generator.yaml'}
        combine: random
        samples: {samples}
        seed: 2
        parameters:
          k22: {{percent: 20}}
        delays:
          tau22: {{percent: 10}}
          tau22r: {{percent: 10}}
        settings: {{fmax: 50, tolerance: 0.05}}
        """))
    return p


def dask_scale(sizes):
    """Random sweeps of the gas-generator engine of the given sizes on one in-process
    ``distributed.LocalCluster`` (2 worker processes): what ``--backend dask`` does on a real
    cluster, at 2 workers.  Per size: wall time, variants/s, the robust stage's time, and the
    client's resident memory growth (stage-1 results and the stage-2 frame live there; the
    searched variants' evaluators only)."""
    import resource

    from distributed import Client, LocalCluster
    from selector.batch.sweep import read_sweep as _read

    print(f"\ndask LocalCluster, 2 workers ({os.cpu_count()} cores, load average "
          f"{os.getloadavg()[0]:.1f}): random variants of engines/gas_generator.yaml")
    print(f"{'variants':>9s} {'wall (s)':>9s} {'variants/s':>11s} {'stage 2 (s)':>12s} "
          f"{'searched':>9s} {'client RSS growth (MB)':>23s}")
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                      dashboard_address=None) as cluster, Client(cluster), \
            tempfile.TemporaryDirectory() as tmp:
        rates = []
        for k, n in enumerate(sizes):
            sw = _read(gg_random(Path(tmp), n))
            st = BatchSettings(compare=False).merged(sw.settings)
            rss0 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
            t = time.perf_counter()
            # a cache of its own per run: a size run twice (before and after a larger one, to
            # bracket the machine's drift) computes everything again
            res = run_batch(sw.variants, st, backend="dask", scheduler=cluster.scheduler_address,
                            cache=Path(tmp) / f"c{k}-{n}")
            dt = time.perf_counter() - t
            rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024 - rss0
            r = res.robust
            rates.append((n, n / dt))
            print(f"{n:9d} {dt:9.1f} {n / dt:11.1f} {r.elapsed_s:12.2f} "
                  f"{r.searched_variants or n:9d} {rss:23.0f}", flush=True)
        small = min(n for n, _ in rates)
        base = [v for n, v in rates if n == small]
        ref = sum(base) / len(base)
        for n, v in rates:
            if n != small:
                print(f"rate of {n} variants / mean rate of the {len(base)} run(s) of {small}: "
                      f"{v / ref:.2f}")


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--variants", type=int, default=27, choices=(12, 27, 48, 75),
                    help="3 k22 values x n x n delay values (default 27)")
    ap.add_argument("--mc", type=int, default=40, metavar="N",
                    help="random variants of the stage-2 timing (default 40; 0: skip it)")
    ap.add_argument("--stage2-only", action="store_true", help="only the stage-2 timing")
    ap.add_argument("--repeats", type=int, default=2, help="stage-2 runs of each kind (best)")
    ap.add_argument("--full-parallel", action="store_true",
                    help="also the full search's rows on 2 threads")
    ap.add_argument("--dask-scale", type=int, nargs="*", metavar="N",
                    help="only the Dask scaling part: random sweeps of these sizes, in this "
                         "order (e.g. 2000 10000 2000: the small size before and after brackets "
                         "the machine's drift; the larger ones' rates are compared with the "
                         "mean of its runs)")
    a = ap.parse_args()
    if a.dask_scale:
        return dask_scale(a.dask_scale)
    if a.stage2_only:
        return stage2(a.mc, a.repeats, a.full_parallel)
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
    if a.mc:
        stage2(a.mc, a.repeats, a.full_parallel)


if __name__ == "__main__":
    main()
