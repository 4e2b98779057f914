"""``select-approximants a.yaml b.yaml --fmax 50`` or ``--sweep sweep.yaml``: a batch study.

One minimal selection per engine variant plus the robust selection (the fewest-state set that
meets the tolerance on every variant at once), see :mod:`selector.batch`.  The sweep file
format is described in :mod:`selector.sweep`.

Exit codes: 0 the robust set is feasible, 1 it is not, 2 bad input (also: the Dask cluster was
lost; ``--json``/``--csv`` then hold the finished variants), 3 numerical trouble.
"""

from __future__ import annotations

import argparse
from dataclasses import replace

from ..batch import BatchResult, BatchSettings, read_sweep, run_batch, variants_from_files
from ..errors import ClusterError, InputError
from ..files import check_output_path
from ..output.report import batch_warnings, format_batch
from ..selection import Limits
from .common import Console, add_progress_arguments, add_scoring_arguments, \
    add_search_arguments, progress_of, scoring_settings, search_limits

DESCRIPTION = ("select for several engine files or a sweep of variants at once, and the robust "
               "set that meets the tolerance on all of them")

#: Options of the single-engine command that make no sense for several engines.
_SINGLE_ONLY = ("export", "lock", "check", "plots", "report", "exhaustive")


def _jobs(text: str) -> int:
    try:
        n = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not an integer: {text!r}") from None
    if n == 0 or n < -1:
        raise argparse.ArgumentTypeError(f"must be >= 1 (or -1: all cores), got {n}")
    return n


def add_batch_arguments(p: argparse.ArgumentParser) -> None:
    """The batch-only options (also offered by the default ``select`` command)."""
    g = p.add_argument_group("batch studies (several engines or --sweep)")
    g.add_argument("--sweep", metavar="FILE",
                   help="sweep file: base engine and the parameters/delays to vary "
                        "(lists, ranges, +-%% grids, random samples; see selector.sweep)")
    g.add_argument("--jobs", type=_jobs, default=None, metavar="N",
                   help="parallel workers (default all cores; 1 = serial)")
    g.add_argument("--backend", choices=("loky", "threading", "dask"), default="loky",
                   help="joblib backend (default loky processes); dask: a Dask distributed "
                        "cluster, see --scheduler")
    g.add_argument("--scheduler", metavar="ADDRESS",
                   help="Dask scheduler address (tcp://host:8786) for --backend dask")
    g.add_argument("--cache", metavar="DIR",
                   help="keep the exact-reference solves in this joblib.Memory directory "
                        "(default: a temporary one for the run)")
    g.add_argument("--csv", metavar="FILE", help="write one row per variant as CSV")


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("engines", nargs="*", metavar="ENGINE",
                   help="engine files (.yaml, .npz/.mat), one variant each")
    add_scoring_arguments(p, "scoring (defaults: the sweep's 'settings:', then each file's "
                             "'selection:' block)")
    g = p.add_argument_group("search")
    add_search_arguments(g)
    add_progress_arguments(g)
    g.add_argument("--json", metavar="FILE", help="write every selection and the robust one")
    add_batch_arguments(p)


def _engine_files(args) -> list[str]:
    """The engine files of ``batch`` (``args.engines``) or of ``select`` (``args.engine``)."""
    engines = getattr(args, "engines", None)
    if engines is None:
        engines = getattr(args, "engine", None) or []
    return [engines] if isinstance(engines, str) else list(engines)


def wants_batch(args) -> bool:
    """True when the parsed arguments of ``select`` ask for a batch (several engines, sweep)."""
    return bool(getattr(args, "sweep", None)) or len(_engine_files(args)) != 1


def run(args) -> int:
    engines = _engine_files(args)
    for opt in _SINGLE_ONLY:
        if getattr(args, opt, None):
            raise InputError(f"--{opt} works on one engine, not on a batch of variants")
    for opt, what in (("json", "batch JSON"), ("csv", "batch CSV")):
        if getattr(args, opt, None):
            check_output_path(getattr(args, opt), what)
    settings = BatchSettings(scoring_settings(args), search_limits(args))
    sweep = None
    if args.sweep:
        if engines:
            raise InputError("give engine files or --sweep, not both")
        sw = read_sweep(args.sweep)
        variants, sweep = sw.variants, sw.file
        settings = settings.merged(sw.settings, file=sw.file)
        if sw.budget is not None and args.budget is None:
            settings = replace(settings, limits=Limits(budget=sw.budget))
    elif engines:
        variants = variants_from_files(engines)
    else:
        raise InputError("no engine files and no --sweep")
    progress = progress_of(args)
    try:
        res = run_batch(variants, settings, jobs=args.jobs, backend=args.backend,
                        scheduler=args.scheduler, cache=args.cache,
                        progress=progress, sweep=sweep)
    except ClusterError as exc:
        # keep what the lost cluster finished: the variants' own selections, no robust set
        part = BatchResult.partial(exc, settings, sweep=sweep, backend=args.backend)
        written = []
        if exc.finished and args.json:
            part.to_json(args.json)
            written.append(args.json)
        if exc.finished and args.csv:
            part.to_csv(args.csv)
            written.append(args.csv)
        if written:
            raise ClusterError(f"{exc}; the finished variants are in {', '.join(written)}",
                               finished=exc.finished, pending=exc.pending) from None
        raise
    console = Console(args)
    console.report(format_batch(res), headline=format_batch(res, headline_only=True))
    console.warn(batch_warnings(res))
    console.timings(progress)
    if args.json:
        res.to_json(args.json)
    if args.csv:
        res.to_csv(args.csv)
    return 0 if res.robust.feasible else 1
