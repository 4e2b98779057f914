"""``select-approximants map ENGINE --x NAME:FROM:TO[:N] --y NAME:FROM:TO[:N]``: the stability
map of a plane of two parameters or delays (:mod:`selector.batch.stability_map`).

The exact model's spectral abscissa on the grid (on ``--jobs`` workers, or a Dask cluster),
its stability boundary as curves with the crossing frequency along them, and the boundaries of
the selected set and the comparison sets (delays dropped, all P1,1, the preliminary choice),
with each one's displacement and the grid points where its verdict is not the exact one.
``--map-tol X`` makes the map a criterion of the selection.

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
from ..output.report import format_map, format_selection, headline, map_rows
from ..selection import Comparisons
from ..spec import ScoringSpec
from .batch_options import _jobs
from .common import Console, add_progress_arguments, add_scoring_arguments, \
    add_search_arguments, algorithm, fraction, progress_of, scoring_settings, search_limits

DESCRIPTION = ("stability map of a plane of two parameters or delays: the exact boundary "
               "beside the approximated models'")


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("engine", help="engine file (.yaml, or matrices .npz/.mat: delays only)")
    g = p.add_argument_group("the plane")
    g.add_argument("--x", required=True, metavar="NAME:FROM:TO[:N]",
                   help="first axis: a parameter of the engine file's 'parameters:' or a delay; "
                        "FROM, TO numbers or percent of the file's value (tau22:80%%:120%%:21); "
                        "N grid points (default 11, at most 201)")
    g.add_argument("--y", required=True, metavar="NAME:FROM:TO[:N]", help="second axis")
    g.add_argument("--map-tol", type=fraction, metavar="X|X%",
                   help="selection criterion: the selected set's boundary within X of each "
                        "axis's range of the exact one, and its verdict the exact one at every "
                        "grid point")
    add_scoring_arguments(p, "scoring (defaults: the file's 'selection:' block)")
    g = p.add_argument_group("candidates and search")
    add_search_arguments(g)
    g.add_argument("--phase-tol", type=float, default=15.0,
                   help="phase tolerance (deg) of the preliminary per-delay choice (default 15)")
    g.add_argument("--amp-tol", type=fraction, default=0.05, metavar="X|X%",
                   help="amplitude tolerance of the preliminary per-delay choice (default 5%%)")
    add_progress_arguments(g)
    g = p.add_argument_group("workers")
    g.add_argument("--jobs", type=_jobs, default=1, metavar="N",
                   help="parallel workers of the exact grid (default 1; -1 all cores)")
    g.add_argument("--backend", choices=("loky", "threading", "dask"), default="loky",
                   help="joblib backend (default loky processes); dask: a Dask distributed "
                        "cluster, see --scheduler")
    g.add_argument("--scheduler", metavar="ADDRESS",
                   help="Dask scheduler address (tcp://host:8786) for --backend dask")
    g = p.add_argument_group("output")
    g.add_argument("--json", metavar="FILE",
                   help="write the selection and the block 'map' as JSON; '-': to stdout")
    g.add_argument("--plots", metavar="DIR", help="write map.png (and the selection's figures)")
    g.add_argument("--report", metavar="DIR",
                   help="write report.md and report.html with the map")


def run(args) -> int:
    from ..batch.stability_map import Plane, parse_axis, run_map
    from ..output.plots import plot_map, write_plots
    engine = load_engine(args.engine)
    x = parse_axis(args.x, args.engine, what="--x")
    y = parse_axis(args.y, args.engine, what="--y")
    plane = Plane.of(args.engine, x, y)
    if args.map_tol is not None and not 0 < args.map_tol < 1:
        raise InputError(f"--map-tol must be a fraction in (0, 1), got {args.map_tol:g}")
    if args.scheduler and args.backend != "dask":
        raise InputError("--scheduler needs --backend dask")
    if args.json and args.json != "-":
        from ..files import check_output_path
        check_output_path(args.json, "map JSON")
    for flag in ("plots", "report"):
        if getattr(args, flag):
            check_output_dir(getattr(args, flag), flag)
    limits = search_limits(args)
    spec = ScoringSpec.for_engine(engine, scoring_settings(args))
    check_delay_band(engine, spec.fmax)
    console, progress = Console(args), progress_of(args)
    smap, sel = run_map(plane, spec, map_tol=args.map_tol, algorithm=algorithm(args),
                        limits=limits, comparisons=Comparisons(args.phase_tol, args.amp_tol),
                        jobs=args.jobs, backend=args.backend, scheduler=args.scheduler,
                        progress=progress)
    console.report(format_selection(sel, timing=console.verbose), headline=headline(sel))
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
    return 0 if sel.feasible else 1
