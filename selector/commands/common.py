"""Arguments every command shares: the scoring settings and the search limits, declared once.

:func:`add_scoring_arguments` adds the flags of :data:`selector.spec.SETTINGS`;
:func:`scoring_settings` turns parsed arguments into the mapping of *given* settings (None for a
flag not given) that :meth:`selector.spec.ScoringSpec.for_engine` lays over an engine file's
``selection:`` block.  :data:`FLAGS` is how the CLI names a setting in an error message.
"""

from __future__ import annotations

import argparse

import math

from ..errors import InputError
from ..selection.algorithms import ALGORITHMS, DEFAULT_TIME_LIMIT, Limits, make

__all__ = ["FLAGS", "add_scoring_arguments", "add_search_arguments", "scoring_settings",
           "search_limits", "algorithm"]

#: Setting or option name -> command-line flag.
FLAGS = {"fmax": "--fmax", "tolerance": "--tolerance", "metric": "--metric", "floor": "--floor",
         "reference": "--reference", "max_order": "--max-order", "families": "--families",
         "per_link": "--per-link", "budget": "--budget", "time_limit": "--time-limit"}


def add_scoring_arguments(p: argparse.ArgumentParser, title: str) -> None:
    """The scoring settings (defaults: each engine file's ``selection:`` block)."""
    g = p.add_argument_group(title)
    g.add_argument("--fmax", type=float, help="band top, Hz: errors are scored on (0, fmax]")
    g.add_argument("--tolerance", type=float,
                   help="max gain error on every channel (default 0.05)")
    g.add_argument("--metric", choices=("modulus", "complex"),
                   help="modulus: ||Wa|-|We||/|We| (default, the paper's); complex: |Wa-We|/|We|")
    g.add_argument("--floor", type=float,
                   help="divide by max(|We|, FLOOR*max|We|) so that a deep notch cannot dominate "
                        "(default 0)")
    g.add_argument("--reference", metavar="exact|pade:N",
                   help="score against the exact delayed model (default) or all-PN,N")
    g.add_argument("--max-order", type=int, help="highest candidate order per link (default 6)")
    g.add_argument("--families",
                   help="candidate families, e.g. 'P,T0,Pi0' (none, T0, P, Tn, Pi0, Pin, R(T0,1), "
                        "R(T0,2), R(P1,1)); 'none' is always a candidate.  B: band-optimal "
                        "Bm,n (m = 0, n-1, n) fitted per delay on its band 2*pi*fmax*tau: "
                        "'+B' = all families + B, 'B' = none + B only, 'P,+B' = P + B; "
                        "'+B@0.5/0.75/1' also fits on those fractions of the band (more "
                        "candidates, slower search); '+Bw': fits weighted by the engine's "
                        "sensitivity to each delay")
    g.add_argument("--per-link", action="store_true",
                   help="choose per delay link instead of per delay")


def add_search_arguments(g) -> None:
    """The search algorithm and its limits (added to an existing argument group)."""
    g.add_argument("--algorithm", default="auto", choices=tuple(ALGORITHMS),
                   help="auto (default): the exact level scan where it can finish, else an "
                        "upper-bound search (milp) beside the exact tree scan, bounds shared; "
                        "levels: the exact scan of every combination level by level; tree: the "
                        "same levels with subtrees cut by a rigorous bound; milp: the "
                        "upper-bound search only (proves nothing)")
    g.add_argument("--time-limit", type=float, default=DEFAULT_TIME_LIMIT, metavar="SECONDS",
                   help=f"wall-time limit of a search (default {DEFAULT_TIME_LIMIT:g} s); the "
                        "answer found by then is reported with its lower bound and gap")
    g.add_argument("--budget", type=int, default=None,
                   help="also stop after the exact scan has scored this many combinations "
                        "(default: no cap)")


def scoring_settings(args) -> dict:
    """The scoring settings given on the command line (None: not given)."""
    return {"fmax": args.fmax, "tolerance": args.tolerance, "metric": args.metric,
            "floor": args.floor, "reference": args.reference, "max_order": args.max_order,
            "families": args.families, "per_link": True if args.per_link else None}


def search_limits(args) -> Limits:
    """The search limits of the command line."""
    if args.budget is not None and args.budget < 1:
        raise InputError(f"--budget must be >= 1, got {args.budget}")
    t = args.time_limit
    if not (math.isfinite(t) and t > 0):
        raise InputError(f"--time-limit must be a positive number of seconds, got {t:g}")
    return Limits(time_limit=t, budget=args.budget)


def algorithm(args):
    """The search algorithm of the command line (``--exhaustive``: the exact scan of every
    combination)."""
    if getattr(args, "exhaustive", False):
        if args.algorithm not in ("auto", "levels"):
            raise InputError(f"--exhaustive is the exact level scan; it excludes --algorithm "
                             f"{args.algorithm}")
        return make("levels", exhaustive=True)
    return make(args.algorithm)
