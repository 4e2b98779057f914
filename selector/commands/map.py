"""``select-approximants map ENGINE --x NAME:FROM:TO[:N] --y NAME:FROM:TO[:N]``: the stability
map of a plane of two parameters or delays (:mod:`selector.batch.stability_map`).

The exact model's spectral abscissa on the grid (on ``--jobs`` workers, or a Dask cluster),
its stability boundary as curves with the crossing frequency along them, and the boundaries of
the selected set and the comparison sets (delays dropped, all P1,1, the preliminary choice),
with each one's displacement and the grid points where its verdict is not the exact one.
``--map-tol X`` makes the map a criterion of the selection.  With ``--sweep FILE`` the plane
may come from the sweep file's ``map:`` block (the flags win), and the sweep's robust set
(:func:`selector.batch.run_batch`) is drawn too; ``--map-tol`` then applies to the robust
search as well.

Exit codes: 0 (the selection feasible), 1 infeasible (with ``--map-tol``: no set keeps the
boundary), 2 bad input, 3 numerical trouble.
"""

from __future__ import annotations

import argparse

from ..errors import InputError
from ..files import check_output_dir, json_text, write_text
from ..model import load_engine
from ..model.checks import check_delay_band
from ..provenance import Provenance
from ..output.format import added
from ..output.report import format_map, format_selection, headline, map_rows
from ..selection import Comparisons
from ..spec import ScoringSpec
from .batch_options import add_worker_arguments
from .common import Console, add_preliminary_arguments, add_progress_arguments, \
    add_scoring_arguments, add_search_arguments, algorithm, fraction, progress_of, \
    scoring_settings, search_limits

DESCRIPTION = ("stability map of a plane of two parameters or delays: the exact boundary "
               "beside the approximated models'")


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("engine", nargs="?",
                   help="engine file (.yaml, or matrices .npz/.mat: delays only); not with "
                        "--sweep (its engine file)")
    g = p.add_argument_group("the plane")
    g.add_argument("--sweep", metavar="FILE",
                   help="sweep file: its engine, its 'map:' block as the plane (--x, --y win) "
                        "and the robust set over its variants drawn too (docs/sweep-file.md)")
    g.add_argument("--x", metavar="NAME:FROM:TO[:N]",
                   help="first axis: a parameter of the engine file's 'parameters:' or a delay; "
                        "FROM, TO numbers or percent of the file's value (tau22:80%%:120%%:21); "
                        "N grid points (default 11, at most 201)")
    g.add_argument("--y", metavar="NAME:FROM:TO[:N]", help="second axis")
    g.add_argument("--map-tol", type=fraction, metavar="X|X%",
                   help="selection criterion: the selected set's boundary within X of each "
                        "axis's range of the exact one, and its verdict the exact one at every "
                        "grid point")
    add_scoring_arguments(p, "scoring (defaults: the file's 'selection:' block)")
    g = p.add_argument_group("candidates and search")
    add_search_arguments(g)
    add_preliminary_arguments(g)
    add_progress_arguments(g)
    g = p.add_argument_group("workers")
    add_worker_arguments(g, 1, "parallel workers of the exact grid (default 1; -1 all cores)")
    g = p.add_argument_group("output")
    g.add_argument("--json", metavar="FILE",
                   help="write the selection and the block 'map' as JSON; '-': to stdout")
    g.add_argument("--plots", metavar="DIR", help="write map.png (and the selection's figures)")
    g.add_argument("--report", metavar="DIR",
                   help="write report.md and report.html with the map")


def _plane(args):
    """``(engine file, plane, sweep or None)`` of the flags and the sweep file."""
    from ..batch.stability_map import Plane, parse_axis
    sweep = None
    if args.sweep:
        if args.engine:
            raise InputError("map: give an engine file or --sweep (its engine file), not both")
        from ..batch import read_sweep
        sweep = read_sweep(args.sweep)
        args.engine = sweep.engine_file
    elif not args.engine:
        raise InputError("map: give an engine file (or --sweep FILE)")
    axes = []
    for flag in ("x", "y"):
        text = getattr(args, flag)
        if text is not None:
            axes.append(parse_axis(text, args.engine, what=f"--{flag}"))
        elif sweep is not None and sweep.map:
            axes.append(parse_axis(sweep.map[flag], args.engine,
                                   what=f"{sweep.file}: key 'map.{flag}'"))
        else:
            raise InputError(f"map: --{flag} NAME:FROM:TO[:N] is required"
                             + (f" ({sweep.file} has no 'map:' block)" if sweep else ""))
    return args.engine, Plane.of(args.engine, *axes), sweep


def run(args) -> int:
    from ..batch.stability_map import run_map
    from ..output.plots import plot_map, write_plots
    _, plane, sweep = _plane(args)
    engine = load_engine(args.engine)
    if args.map_tol is not None and not 0 < args.map_tol < 1:
        raise InputError(f"--map-tol must be a fraction in (0, 1), got {args.map_tol:g}")
    if args.scheduler and args.backend != "dask":
        raise InputError("--scheduler needs --backend dask")
    if args.json and args.json != "-":
        from ..files import check_output_path, refuse_overwriting
        check_output_path(args.json, "map JSON")
        refuse_overwriting([("--json", args.json)], [("the engine file", args.engine),
                                                     ("the sweep file", args.sweep)])
    for flag in ("plots", "report"):
        if getattr(args, flag):
            check_output_dir(getattr(args, flag), flag)
    limits = search_limits(args)
    settings = scoring_settings(args)
    batch_settings = None
    if sweep is not None:
        from ..batch import BatchSettings
        batch_settings = BatchSettings(scoring={k: v for k, v in settings.items()
                                                if v is not None},
                                       limits=limits).merged(sweep.settings, file=sweep.file)
        settings = {**sweep.settings, **{k: v for k, v in settings.items() if v is not None}}
    spec = ScoringSpec.for_engine(engine, settings)
    check_delay_band(engine, spec.fmax, fmax_given=args.fmax is not None)
    console, progress = Console(args), progress_of(args)
    smap, sel, batch = run_map(plane, spec, map_tol=args.map_tol, algorithm=algorithm(args),
                               limits=limits,
                               comparisons=Comparisons(args.phase_tol, args.amp_tol),
                               jobs=args.jobs, backend=args.backend, scheduler=args.scheduler,
                               progress=progress, sweep=sweep, batch_settings=batch_settings)
    console.report(format_selection(sel, timing=console.verbose), headline=headline(sel))
    if batch is not None:
        r = batch.robust
        console.report(f"\nrobust set over the {len(batch.variants)} variants of "
                       f"{sweep.file}: {added(r.added_states)}, max error "
                       f"{100 * r.max_error:.2f} %, {'feasible' if r.feasible else 'INFEASIBLE'}")
        console.warn(r.warnings)
    console.report("\n" + format_map(smap))
    console.warn(sel.warnings)
    console.warn(smap.exact.notes, kind="note")
    if args.json:
        doc = {**sel.to_dict(), "map": smap.to_dict(),
               "provenance": Provenance.of(engine=args.engine).to_dict()}
        write_text(args.json, json_text(doc) + "\n")
        console.wrote("selection and map JSON", args.json)
    figures = None
    if args.plots or args.report:
        from ..analysis.exhibits import exhibits
        ex = exhibits(engine, sel, None)
        if args.plots:
            figures = write_plots(ex, args.plots, progress=progress)
            figures += plot_map(smap, f"{args.plots}/map.png")
            console.wrote("figures", *figures)
        if args.report:
            from ..output.document import write_report
            header, rows = map_rows(smap)
            section = ("Stability map", format_map(smap).splitlines()[0], header,
                       [[str(c) for c in r] for r in rows])
            if figures is None:
                figures = write_plots(ex, args.report, progress=progress)
                figures += plot_map(smap, f"{args.report}/map.png")
            console.wrote("report", *write_report(
                ex, args.report, settings={f"option {k}": v for k, v in vars(args).items()
                                           if v not in (None, False)},
                provenance=Provenance.of(engine=args.engine), figures=figures,
                sections=[section], progress=progress))
    console.timings(progress)
    console.files_written()
    ok = sel.feasible and (batch is None or batch.robust.feasible)
    return 0 if ok else 1
