"""The batch options of the command line, light enough for the default ``select`` command to
offer them without loading the batch machinery (:mod:`selector.commands.batch`, imported only
when a batch is asked for)."""

from __future__ import annotations

import argparse

from ..executor import MAX_JOBS

__all__ = ["add_batch_arguments", "add_worker_arguments", "engine_files", "wants_batch",
           "jobs_count"]


def jobs_count(text: str) -> int:
    try:
        n = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not an integer: {text!r}") from None
    if n == 0 or n < -1 or n > MAX_JOBS:
        raise argparse.ArgumentTypeError(f"must be 1..{MAX_JOBS} (or -1: all cores), got {n}")
    return n


def add_worker_arguments(g, jobs: int | None, jobs_help: str, scope: str = "") -> None:
    """``--jobs`` (default ``jobs``), ``--backend`` and ``--scheduler``: where the parallel
    work of a command runs (``scope``: what runs there, added to the backend's help)."""
    g.add_argument("--jobs", type=jobs_count, default=jobs, metavar="N", help=jobs_help)
    g.add_argument("--backend", choices=("loky", "threading", "dask"), default="loky",
                   help="joblib backend (default loky processes); dask: a Dask distributed "
                        "cluster, see --scheduler" + scope)
    g.add_argument("--scheduler", metavar="ADDRESS",
                   help="Dask scheduler address (tcp://host:8786) for --backend dask")


def add_batch_arguments(p: argparse.ArgumentParser) -> None:
    """The batch-only options (also offered by the default ``select`` command)."""
    g = p.add_argument_group("batch studies (several engines or --sweep) and parallel work "
                             "(--jobs, --backend, --scheduler: also for one engine)")
    g.add_argument("--sweep", metavar="FILE",
                   help="sweep file: base engine and the parameters/delays to vary "
                        "(percent of nominal, lists, ranges, +-%% grids, random samples; see "
                        "docs/sweep-file.md)")
    add_worker_arguments(g, None, "parallel workers (default all cores; 1 = serial): the "
                         "variants of a batch, or the blocks of one engine's exact scan (and its "
                         "upper-bound search beside them); the answer is the same with any number",
                         " (a batch's variants, or one engine's exact scan)")
    g.add_argument("--cache", metavar="DIR",
                   help="keep the exact-reference solves in this joblib.Memory directory "
                        "(default: a temporary one for the run)")
    g.add_argument("--csv", metavar="FILE", help="write one row per variant as CSV")


def engine_files(args) -> list[str]:
    """The engine files of ``batch`` (``args.engines``) or of ``select`` (``args.engine``)."""
    engines = getattr(args, "engines", None)
    if engines is None:
        engines = getattr(args, "engine", None) or []
    return [engines] if isinstance(engines, str) else list(engines)


def wants_batch(args) -> bool:
    """True when the parsed arguments of ``select`` ask for a batch (several engines, sweep)."""
    return bool(getattr(args, "sweep", None)) or len(engine_files(args)) != 1
