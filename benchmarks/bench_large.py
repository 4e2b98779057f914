"""Large sparse engines (issue 23): N = 50 ... 500 variables, 10 ... 30 delays, bounded memory.

Each engine is a set of propellant feed lines discretized into lumped segments (one inertance
and one compliance per segment: a flow and a pressure variable), each ending in an injector
(an algebraic flow equation) that feeds a combustion chamber through the line's own conversion
delay (paper eqs. 1-3: the chamber pressure follows the injected flow ``tau`` later).  Every
equation touches two or three variables: ``M(s)`` is sparse (under 1 % of its entries at
N = 500).  Feed lines per chamber: 5; delays: one per line; channels: each chamber's pressure
over the tank pressure.

Numbers (assumptions, normalized deviations): segment inertance time ``T_L`` 1.5-3 ms,
compliance time ``T_C`` 1-2 ms, friction ``r`` 0.6-1.2, injector conductance ``b`` 0.5, chamber
time ``T_K`` 2-4 ms, flow weight ``w`` = 0.8 / (lines of the chamber), delays 2-12 ms.  The loop
gain through any chamber is below ``b * 0.8 = 0.4`` at every frequency, so the exact delayed
engine is stable for every delay (small gain): the benchmark measures size, not a borderline
model.

One run: for each N, the engine is written as a ``.npz`` matrix model and the command

    python -m selector.cli ENGINE.npz --time-limit LIMIT -v

is run twice as a child process -- the default (blocked, sparse LU where ``M`` is sparse) and
the dense baseline (``SELECTOR_SPARSE=0``: every block of frequencies one dense batched solve,
within the same memory budget) --
recording the wall time, the peak resident memory of the child (``ru_maxrss`` from
``os.wait4``) and the exit code.  The fixed set-up cost (start-up and import of the tool, run
on a 2-variable engine) is measured once and printed; the goal is every row within 1.5x the
limit plus that cost, and peak memory under 1 GB at N = 500.  The dense baseline is stopped
at ``--dense-cap`` seconds (default 120) or a 4 GB address space, whichever comes first.

A second table measures, in this process, the peak memory (``tracemalloc``) of the reference
solve the evaluator makes (the rows it keeps: channel outputs and delayed variables) against
N, links and frequencies, beside the ``frequencies x N x N`` stack the unstreamed solve built.

Run: ``.venv/bin/python benchmarks/bench_large.py [--n 50 150 300 500] [--time-limit 10]``
"""

from __future__ import annotations

import argparse
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

#: delays (= feed lines) per engine size
DELAYS = {50: 10, 150: 20, 300: 25, 500: 30}

#: feed lines per chamber
PER_CHAMBER = 5


def feed_line_engine(n: int, delays: int, seed: int = 0):
    """A sparse feed-line engine with about ``n`` variables (exactly ``n`` when the parity of
    ``n - delays - chambers`` allows) and ``delays`` delays (module docstring).

    Returns
    -------
    selector.model.Engine
    """
    from selector.model import Channel, Engine, Link

    rng = np.random.default_rng([seed, n, delays])
    nc = -(-delays // PER_CHAMBER)
    free = n - nc - delays                      # 2 variables per segment
    if free % 2:
        nc += 1                                 # one more (smaller) chamber keeps n exact
        free -= 1
    segs = np.full(delays, free // 2 // delays)
    segs[: (free // 2) % delays] += 1
    if segs.min() < 1:
        raise ValueError(f"{n} variables are too few for {delays} feed lines")
    chamber = np.arange(delays) % nc
    names, rows = [], {}

    def var(name):
        rows[name] = len(names)
        names.append(name)

    for i, m in enumerate(segs):
        for k in range(1, m + 1):
            var(f"G{i}_{k}")
            var(f"p{i}_{k}")
        var(f"Gi{i}")
    for c in range(nc):
        var(f"pK{c}")
    N = len(names)
    D, B, E = np.zeros((N, N)), np.zeros((N, N)), np.zeros((N, 1))
    links, cols = [], []
    taus = {}
    for i, m in enumerate(segs):
        TL, TC = rng.uniform(1.5e-3, 3e-3), rng.uniform(1e-3, 2e-3)
        r = rng.uniform(0.6, 1.2)
        for k in range(1, m + 1):
            g, p = rows[f"G{i}_{k}"], rows[f"p{i}_{k}"]
            D[g, g], B[g, g], B[g, p] = TL, r, 1.0          # TL G' + r G = p_{k-1} - p_k
            if k == 1:
                E[g, 0] = 1.0                               # p_0: the tank pressure (input)
            else:
                B[g, rows[f"p{i}_{k - 1}"]] = -1.0
            nxt = rows[f"G{i}_{k + 1}"] if k < m else rows[f"Gi{i}"]
            D[p, p], B[p, g], B[p, nxt] = TC, -1.0, 1.0     # TC p' = G_k - G_{k+1}
        gi, pm, pk = rows[f"Gi{i}"], rows[f"p{i}_{m}"], rows[f"pK{chamber[i]}"]
        B[gi, gi], B[gi, pm], B[gi, pk] = 1.0, -0.5, 0.5    # Gi = b (p_m - pK)
        taus[f"tau{i}"] = round(float(rng.uniform(2e-3, 12e-3)), 6)
        links.append(Link(f"Gi{i}", f"tau{i}"))
        cols.append((pk, -0.8 / np.sum(chamber == chamber[i])))
    C = np.zeros((N, len(links)))
    for l, (row, w) in enumerate(cols):
        C[row, l] = w                                       # TK pK' + pK = sum w Gi(t - tau)
    for c in range(nc):
        k = rows[f"pK{c}"]
        D[k, k], B[k, k] = rng.uniform(2e-3, 4e-3), 1.0
    channels = {f"W_K{c}": Channel(f"W_K{c}", f"pK{c}", "p_tank") for c in range(nc)
                if np.any(chamber == c)}
    used = [c for c in range(nc) if np.any(chamber == c)]
    if len(used) < nc:                                      # the parity chamber has no line
        k = rows[f"pK{nc - 1}"]
        B[k, rows[f"pK{used[-1]}"]] = -0.5                  # it follows the last one
        channels[f"W_K{nc - 1}"] = Channel(f"W_K{nc - 1}", f"pK{nc - 1}", "p_tank")
    return Engine(name=f"feed_lines_{N}", variables=names, inputs=("p_tank",),
                  equations=[f"eq_{x}" for x in names], D=D, B=B, C=C, E=E, links=links,
                  delays=taus, channels=channels,
                  defaults={"fmax": 50.0, "tolerance": 0.02})


def memory_growth(sizes=((150, 10), (150, 30), (300, 30), (500, 10), (500, 30)),
                  grids=(373, 747)):
    """Peak memory (``tracemalloc``: numpy's allocations) of the evaluator's reference solve
    (the rows it keeps) against N, links and frequencies, beside the dense stack it replaces
    (``nf x N x N`` complex); each with its wall time."""
    import tracemalloc

    from selector.selection.evaluate import reference_solve
    rows = []
    for n, d in sizes:
        eng = feed_line_engine(n, d)
        need = np.unique(np.r_[eng.link_variable_index,
                               [eng.variables.index(c.output) for c in eng.channels.values()]])
        for nf in grids:
            f = np.linspace(50.0 / nf, 50.0, nf)
            tracemalloc.start()
            t0 = time.perf_counter()
            XP = reference_solve(eng, f, rows=need)
            dt = time.perf_counter() - t0
            _, peak = tracemalloc.get_traced_memory()
            tracemalloc.stop()
            rows.append([eng.n_variables, eng.n_links, nf, f"{peak / 2 ** 20:.1f}",
                         f"{XP.nbytes / 2 ** 20:.1f}", f"{nf * n * n * 16 / 2 ** 20:,.0f}",
                         f"{dt:.2f}"])
    return rows


def run_child(args, env, cap_s, as_bytes=None):
    """Run ``args``; (wall s, peak RSS MB, exit code, last stderr lines)."""
    def limit():
        if as_bytes:
            resource.setrlimit(resource.RLIMIT_AS, (as_bytes, as_bytes))
    t0 = time.perf_counter()
    with tempfile.TemporaryFile() as err:
        p = subprocess.Popen(args, env=env, stdout=subprocess.DEVNULL, stderr=err,
                             preexec_fn=limit, cwd=ROOT)
        killed = False
        while True:
            pid, status, usage = os.wait4(p.pid, os.WNOHANG)
            if pid:
                break
            if time.perf_counter() - t0 > cap_s:
                p.kill()
                killed = True
                pid, status, usage = os.wait4(p.pid, 0)
                break
            time.sleep(0.05)
        wall = time.perf_counter() - t0
        p.returncode = os.waitstatus_to_exitcode(status)
        err.seek(0)
        tail = err.read().decode(errors="replace").strip().splitlines()[-12:]
    code = "killed" if killed else p.returncode
    return wall, usage.ru_maxrss / 1024.0, code, tail


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--n", type=int, nargs="+", default=sorted(DELAYS))
    ap.add_argument("--time-limit", type=float, default=10.0)
    ap.add_argument("--dense-cap", type=float, default=120.0)
    ap.add_argument("--no-dense", action="store_true", help="skip the dense baseline")
    ap.add_argument("--show", action="store_true", help="print each run's -v phase times")
    ap.add_argument("--no-growth", action="store_true", help="skip the memory-growth table")
    a = ap.parse_args(argv)
    from tabulate import tabulate

    from selector.model.matrices import save_matrices
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1", MKL_NUM_THREADS="1")
    env.pop("SELECTOR_SPARSE", None)
    py = sys.executable
    rows = []
    with tempfile.TemporaryDirectory(prefix="bench-large-") as tmp:
        small = save_matrices(feed_line_engine(8, 2), Path(tmp) / "small.npz")
        setup, setup_mb, _, _ = run_child([py, "-m", "selector.cli", str(small), "--time-limit",
                                           "1"], env, 60)
        for n in a.n:
            d = DELAYS.get(n, max(10, min(30, n // 17)))
            eng = feed_line_engine(n, d)
            path = save_matrices(eng, Path(tmp) / f"feed_{n}.npz")
            nnz = np.count_nonzero(eng.D + eng.B + np.abs(eng.C) @ eng.S)
            cmd = [py, "-m", "selector.cli", str(path), "--time-limit", f"{a.time_limit:g}", "-v"]
            modes = [("blocked/sparse", env)]
            if not a.no_dense:
                modes.append(("dense", dict(env, SELECTOR_SPARSE="0")))
            for label, e in modes:
                wall, mb, code, tail = run_child(cmd, e, a.dense_cap if label == "dense"
                                                 else 10 * a.time_limit + 120,
                                                 4 << 30 if label == "dense" else None)
                goal = 1.5 * a.time_limit + setup
                rows.append([eng.n_variables, len(eng.delays), f"{100 * nnz / eng.n_variables ** 2:.2f}",
                             label, f"{wall:.1f}", f"{mb:.0f}", code,
                             "yes" if wall <= goal and code in (0, 1) else "no"])
                if a.show or code not in (0, 1):
                    print(f"--- N = {n} {label}: exit {code}", *tail, sep="\n  ", file=sys.stderr)
    print(f"fixed set-up (start-up, import, a 2-delay engine): {setup:.1f} s, {setup_mb:.0f} MB; "
          f"time limit {a.time_limit:g} s; goal: wall <= {1.5 * a.time_limit + setup:.1f} s")
    print(tabulate(rows, headers=["N", "delays", "nnz %", "solve", "wall s", "peak MB", "exit",
                                  "within goal"]))
    if not a.no_growth:
        print("\nreference solve (the evaluator's rows), in this process:")
        print(tabulate(memory_growth(), headers=["N", "links", "frequencies", "peak MB",
                                                 "result MB", "dense stack MB", "time s"]))


if __name__ == "__main__":
    main()
