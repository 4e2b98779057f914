"""``select-approximants ENGINE --fmax 50``: the minimal-order approximant set (default command).

Exit codes: 0 feasible (or lock check passed), 1 infeasible or lock check failed, 2 bad input,
3 numerical trouble.
"""

from __future__ import annotations

import argparse
import math
import sys

DESCRIPTION = ("choose, for every delay of an engine model, the approximant set with the fewest "
               "added states whose gains match the exact model on (0, fmax]")


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("engine", nargs="*", help="engine file (.yaml, or matrices .npz/.mat); "
                   "several files or --sweep: a batch study (selector.commands.batch)")
    g = p.add_argument_group("scoring (defaults: the file's 'selection:' block)")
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
    g = p.add_argument_group("candidates and search")
    g.add_argument("--max-order", type=int, help="highest candidate order per link (default 6)")
    g.add_argument("--families",
                   help="candidate families, e.g. 'P,T0,Pi0' (none, T0, P, Tn, Pi0, Pin, R(T0,1), "
                        "R(T0,2), R(P1,1)); 'none' is always a candidate.  B: band-optimal "
                        "Bm,n (m = 0, n-1, n) fitted per delay on its band 2*pi*fmax*tau: "
                        "'+B' = all families + B, 'B' = none + B only, 'P,+B' = P + B; "
                        "'+B@0.5/0.75/1' also fits on those fractions of the band (more "
                        "candidates, slower search)")
    g.add_argument("--per-link", action="store_true",
                   help="choose per delay link instead of per delay")
    g.add_argument("--exhaustive", action="store_true",
                   help="score every combination (slow; must agree with the default search)")
    g.add_argument("--budget", type=int, default=None,
                   help="give up after scoring this many combinations (default 500000)")
    g.add_argument("--phase-tol", type=float, default=15.0,
                   help="phase tolerance (deg) of the preliminary per-delay choice (default 15)")
    g.add_argument("--amp-tol", type=float, default=0.05,
                   help="amplitude tolerance of the preliminary per-delay choice (default 0.05)")
    g.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")
    g = p.add_argument_group("output")
    g.add_argument("--json", metavar="FILE", help="write the selection as JSON")
    g.add_argument("--export", metavar="FILE.npz|.mat",
                   help="write the approximated system of the chosen set")
    g.add_argument("--lock", metavar="FILE", help="write the selection as a lock file")
    g.add_argument("--plots", metavar="DIR",
                   help="write the figures (gains, gain errors, delta-f plane, Pareto, accuracy)")
    g.add_argument("--report", metavar="DIR",
                   help="write report.md and a self-contained report.html with the figures")
    g.add_argument("--plot-format", default="png", metavar="png[,svg]",
                   help="formats of --plots figures (default png)")
    g.add_argument("--check", metavar="FILE",
                   help="re-score a lock file's selection on the model; exit 1 if it no longer "
                        "meets the tolerance or a cheaper selection does")
    g = p.add_argument_group("spectrum (selector.spectrum)")
    g.add_argument("--spectrum", action="store_true",
                   help="add the tables: exact roots, approximated eigenvalues with class, "
                        "error and matched root, stability verdicts")
    g.add_argument("--band", type=float, default=1.0,
                   help="widen the spectrum band to 0..BAND*fmax (default 1)")
    g.add_argument("--modes-tol", metavar="DF,DD",
                   help="second criterion: every exact root in the band matched by a physical "
                        "eigenvalue within DF (relative) in frequency and DD in decrement, and "
                        "the stability verdicts agree")
    from .batch import add_batch_arguments
    add_batch_arguments(p)


def _modes_tol(text):
    from ..errors import InputError
    try:
        df, dd = (float(x) for x in text.split(","))
    except ValueError:
        raise InputError(f"--modes-tol expects DF,DD (two numbers), got {text!r}") from None
    if df < 0 or dd < 0:
        raise InputError(f"--modes-tol values must be >= 0, got {text!r}")
    return df, dd


def run(args) -> int:
    from . import batch
    if batch.wants_batch(args):
        return batch.run(args)
    args.engine = args.engine[0]
    from ..errors import InputError
    from ..model import load_engine
    from ..report import format_selection
    from ..search import DEFAULT_BUDGET, search

    engine = load_engine(args.engine)
    budget = DEFAULT_BUDGET if args.budget is None else args.budget
    if budget < 1:
        raise InputError(f"--budget must be >= 1, got {budget}")
    for opt, value in (("--phase-tol", args.phase_tol), ("--amp-tol", args.amp_tol)):
        if not value >= 0:                              # also rejects nan
            raise InputError(f"{opt} must be >= 0, got {value:g}")
    if not (math.isfinite(args.band) and args.band > 0):
        raise InputError(f"--band must be a positive number, got {args.band:g}")
    if args.check:
        from ..lock import check_lock, read_lock

        if args.lock:
            raise InputError("--lock and --check exclude each other")
        lock = read_lock(args.check)
        result = check_lock(engine, lock, budget=budget, overrides={
            "fmax_hz": args.fmax, "tolerance": args.tolerance, "metric": args.metric,
            "floor": args.floor, "reference": args.reference, "max_order": args.max_order,
            "families": args.families, "per_link": True if args.per_link else None})
        print(str(result))
        return 0 if result.ok else 1

    accept, roots = None, None
    if args.modes_tol:
        from ..roots import exact_roots
        from ..spectrum import analyze_spectrum, modes_match

        df, dd = _modes_tol(args.modes_tol)
        fmax = args.fmax if args.fmax is not None else engine.defaults.get("fmax")
        if fmax is None:
            raise InputError("--modes-tol needs --fmax (or 'fmax' in the file's selection: block)")
        roots = exact_roots(engine, float(fmax), band=args.band)

        def accept(selection_map):
            return modes_match(analyze_spectrum(engine, selection_map, float(fmax), band=args.band,
                                                roots=roots), df, dd)
    sel = search(engine, args.fmax, tolerance=args.tolerance, metric=args.metric,
                 floor=args.floor, reference=args.reference, max_order=args.max_order,
                 families=args.families, per_link=args.per_link, exhaustive=args.exhaustive,
                 budget=budget, progress=not args.no_progress and sys.stderr.isatty(),
                 phase_tol=args.phase_tol, amp_tol=args.amp_tol, accept=accept)
    print(format_selection(sel))
    spectrum_report = None
    if args.spectrum or accept is not None:
        from ..spectrum import analyze_spectrum, format_spectrum

        spectrum_report = analyze_spectrum(engine, sel.selection_map, sel.fmax_hz, band=args.band,
                                           roots=roots)
        if args.spectrum:
            print()
            print(format_spectrum(spectrum_report))
    if args.json:
        sel.to_json(args.json, extra=None if spectrum_report is None
                    else {"spectrum": spectrum_report.to_dict()})
    if args.plots or args.report:
        from ..document import write_report
        from ..plots import spectrum_for, write_plots

        notes: list[str] = []
        spectrum = spectrum_for(engine, sel, notes, spectrum_report)
        if args.plots:
            write_plots(engine, sel, args.plots, spectrum=spectrum, notes=notes,
                        compute_spectrum=False,
                        formats=tuple(f for f in args.plot_format.split(",") if f))
        if args.report:
            write_report(engine, sel, args.report, spectrum, compute_spectrum=False,
                         settings={f"option {k}": v for k, v in vars(args).items()
                                   if v not in (None, False)})
        for n in dict.fromkeys(notes):
            print(f"note: {n}", file=sys.stderr)
    if args.export:
        from ..system import assemble

        assemble(engine, sel.selection_map).save(args.export)
    if args.lock:
        if sel.feasible:
            from ..lock import write_lock

            write_lock(sel, args.lock)
        else:
            print(f"no lock written to {args.lock}: the selection is infeasible", file=sys.stderr)
    return 0 if sel.feasible else 1
