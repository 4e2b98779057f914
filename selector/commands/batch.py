"""``select-approximants a.yaml b.yaml --fmax 50`` or ``--sweep sweep.yaml``: a batch study.

One minimal selection per engine variant plus the robust selection (the fewest-state set that
meets the tolerance on every variant at once), see :mod:`selector.batch`.  The sweep file
format is described in ``docs/sweep-file.md``.  The robust set gets a single run's outputs on
the nominal engine (computed by :mod:`selector.batch.outputs`, drawn by
:mod:`selector.output.batch`): ``--plots``, ``--report`` (with the variants table),
``--export``, ``--spectrum`` (and a worst-case summary over the variants), ``--lock`` and
``--check``.  Options of ``select`` that a batch cannot honour are errors naming the flag, never
ignored.

Exit codes: 0 the robust set is feasible, 1 it is not, 2 bad input (also: the Dask cluster was
lost; ``--json``/``--csv`` then hold the finished variants), 3 numerical trouble.
"""

from __future__ import annotations

import argparse
from dataclasses import replace
from pathlib import Path

from ..batch import BatchResult, BatchSettings, outputs, read_sweep, run_batch, \
    variants_from_files
from ..executor import JoblibPool
from ..batch.sweep import batch_provenance
from ..errors import ClusterError, InputError
from ..lock import check_variants, read_lock, write_lock
from ..files import refuse_overwriting
from ..lock.check import NOT_SEARCHED
from ..model import load_engine
from ..output.batch import format_spectrum_summary, write_batch_plots, write_batch_report
from ..output.plots import check_formats
from ..output.format import added, pct
from ..output.report import batch_warnings, format_batch, format_spectrum
from ..output.step_text import format_step_responses
from ..selection import Comparisons, Limits
from ..analysis.exhibits import exhibits, step_responses
from ..spec import MODES_MAX_DECREMENT
from .batch_options import add_batch_arguments, engine_files, wants_batch  # noqa: F401
from .common import Console, add_outputs_argument, add_preliminary_arguments, \
    add_progress_arguments, add_scoring_arguments, add_search_arguments, \
    check_comparison_options, check_outputs, export_outputs, write_export, progress_of, \
    scoring_settings, search_limits

DESCRIPTION = ("select for several engine files or a sweep of variants at once, and the robust "
               "set that meets the tolerance on all of them")

#: Options of the single-engine command that do not apply to a batch (flag, why): errors,
#: never silently ignored.  ``default`` is the value when not given.
_NOT_FOR_BATCH = (
    ("exhaustive", False, "--exhaustive", "the robust search is the auto search over the "
                                          "variants"),
    ("algorithm", "auto", "--algorithm", "a batch searches every variant and the robust set "
                                         "with auto"),
    ("modes_tol", None, "--modes-tol", "the modes criterion is not applied over variants"),
    ("modes_max_decrement", MODES_MAX_DECREMENT, "--modes-max-decrement",
     "the modes criterion is not applied over variants"),
    ("step_tol", None, "--step-tol", "the step criterion is not applied over variants"),
    ("resume", None, "--resume", "a recorded proof is of one engine file's search: resume "
                                 "each engine on its own"),
)


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("engines", nargs="*", metavar="ENGINE",
                   help="engine files (.yaml, .npz/.mat) of one model, one variant each (the "
                        "first is the nominal engine)")
    add_scoring_arguments(p, "scoring (defaults: the sweep's 'settings:', then each file's "
                             "'selection:' block)")
    g = p.add_argument_group("search")
    add_search_arguments(g)
    add_preliminary_arguments(g, "each variant's")
    add_progress_arguments(g)
    g = p.add_argument_group("output (the robust set on the nominal engine: the sweep's engine "
                             "file, or the first engine file)")
    g.add_argument("--json", metavar="FILE", help="write every selection and the robust one")
    g.add_argument("--plots", metavar="DIR",
                   help="figures: DIR/robust/ (the robust set) and DIR/variants/NAME/ (each "
                        "variant's own selection)")
    g.add_argument("--report", metavar="DIR",
                   help="report.md and report.html of the robust set, with the variants table "
                        "and the robust set's figures")
    g.add_argument("--plot-format", default="png", metavar="png[,svg]",
                   help="formats of --plots figures (default png)")
    g.add_argument("--export", metavar="FILE.npz|.mat",
                   help="write the approximated system of the robust set on the nominal engine")
    add_outputs_argument(g)
    g.add_argument("--lock", metavar="FILE", help="write the robust selection as a lock file")
    g.add_argument("--check", metavar="FILE",
                   help="check a lock file over the variants; exit 1 if the locked set fails "
                        "on one of them")
    g.add_argument("--spectrum", action="store_true",
                   help="the robust set's spectrum on the nominal engine, and a worst-case "
                        "summary over the variants")
    g.add_argument("--band", type=float, default=1.0,
                   help="widen the --spectrum band to 0..BAND*fmax (default 1)")
    add_batch_arguments(p)


def _refuse_not_applicable(args) -> None:
    """Options of ``select`` that a batch cannot honour: an error naming the flag."""
    for dest, default, flag, why in _NOT_FOR_BATCH:
        value = getattr(args, dest, default)
        if value is not None and value != default:
            raise InputError(f"{flag} does not apply to a batch of variants ({why})")
    if getattr(args, "t_end", None) is not None and not getattr(args, "step", False):
        raise InputError("--t-end sets the end time of the step responses: give --step with it "
                         "(the step criterion is not applied over variants)")
    if getattr(args, "band", 1.0) != 1.0 and not getattr(args, "spectrum", False):
        raise InputError("--band applies to --spectrum (the spectrum band), which is not given")
    if getattr(args, "plot_format", "png") != "png" and not getattr(args, "plots", None) \
            and not getattr(args, "report", None):
        raise InputError("--plot-format applies to --plots, which is not given")


def _check_outputs(args) -> None:
    """Every output path and format, before any variant is run."""
    check_outputs(args, {"json": "batch JSON", "csv": "batch CSV", "lock": "lock file",
                         "export": "exported system"})
    if args.lock and args.check:
        raise InputError("--lock and --check exclude each other")
    check_comparison_options(args)


def _outputs(args, res, nominal, console: Console, progress) -> dict:
    """The robust set's spectrum, step responses, figures, report and export (after the
    tables); returns the JSON blocks (``spectrum``, ``time_domain``) of those asked for."""
    want = [getattr(args, k, None) for k in ("spectrum", "step", "plots", "report", "export")]
    if not any(want):
        return {}
    # the robust set as a Selection on the nominal engine (a problem, the comparisons): only for
    # what draws or simulates it
    sel = outputs.robust_on(nominal, res.robust, res.settings.spec(nominal),
                            comparisons=res.settings.comparisons) \
        if getattr(args, "step", False) or args.plots or args.report else None
    rep, block = None, {}
    if getattr(args, "spectrum", False):
        with progress.task("spectrum", unit="variants"):
            rep = outputs.nominal_spectrum(res, nominal, band=args.band)
            with JoblibPool(res.jobs) as pool:
                summary = outputs.spectrum_summary(res, band=args.band, pool=pool)
        console.report(f"\nrobust set on the nominal engine {nominal.name} ({nominal.source}):\n"
                       f"{format_spectrum(rep)}\n\n{format_spectrum_summary(summary)}")
        block["spectrum"] = {"nominal": rep.to_dict(),
                             "variants": [r.to_dict() for r in summary]}
    steps = None
    if getattr(args, "step", False):     # the robust set on the nominal engine
        steps = step_responses(nominal, sel, t_end=args.t_end,
                               roots=None if rep is None else rep.exact, progress=progress)
        console.report(f"\nrobust set on the nominal engine {nominal.name}:\n"
                       + format_step_responses(steps, notes=False))
        console.warn([f"step responses: {n}" for n in steps.notes], kind="note")
        block["time_domain"] = steps.to_dict()
    # the figures and the report show the same exhibits: computed once
    ex = None
    if args.plots or args.report:
        with progress.task("curves", unit="sets"):
            ex = exhibits(nominal, sel, rep, step=steps)
    figures = None
    if getattr(args, "plots", None):
        figures = write_batch_plots(ex, outputs.variant_exhibits(res), args.plots,
                                    n_variants=len(res.variants),
                                    formats=check_formats(args.plot_format), progress=progress)
        console.wrote("figures", *figures)
    if getattr(args, "report", None):
        robust_dir = Path(args.plots) / "robust" if figures else None
        console.wrote("report", *write_batch_report(
            res, ex, args.report, settings={f"option {k}": v for k, v in vars(args).items()
                                            if v not in (None, False)},
            figures=[f for f in figures if f.parent == robust_dir] if figures else None,
            progress=progress))
    if getattr(args, "export", None):           # the same file as select --export
        write_export(args, nominal, outputs.robust_map(nominal, res.robust),
                     export_outputs(args, nominal), console, nominal.source)
    return block


def run(args) -> int:
    engines = engine_files(args)
    _refuse_not_applicable(args)
    _check_outputs(args)
    settings = BatchSettings(scoring_settings(args), search_limits(args),
                             comparisons=Comparisons(getattr(args, "phase_tol", 15.0),
                                                     getattr(args, "amp_tol", 0.05)))
    sweep = None
    if args.sweep:
        if engines:
            raise InputError("give engine files or --sweep, not both")
        sw = read_sweep(args.sweep)
        refuse_overwriting([(f"--{opt}", getattr(args, opt, None))
                            for opt in ("json", "csv", "lock", "export")],
                           [("the sweep's engine file", sw.engine_file)])
        variants, sweep = sw.variants, sw.file
        settings = settings.merged(sw.settings, file=sw.file)
        if sw.budget is not None and args.budget is None:
            settings = replace(settings, limits=Limits(budget=sw.budget))
        nominal_of = (lambda: next(v for v in variants if v.name == sw.nominal).engine()) \
            if sw.nominal is not None else (lambda: load_engine(sw.engine_file))
    elif engines:
        variants = variants_from_files(engines)
        nominal_of = variants[0].engine
    else:
        raise InputError("no engine files and no --sweep")
    if getattr(args, "outputs", None) is not None or \
            getattr(args, "export_form", "auto") != "auto":
        export_outputs(args, nominal_of())      # the names, before any variant runs
    progress = progress_of(args)
    if getattr(args, "check", None):
        return _check(args, variants, settings, progress)
    try:
        res = run_batch(variants, settings, jobs=args.jobs, backend=args.backend,
                        scheduler=args.scheduler, cache=args.cache,
                        progress=progress, sweep=sweep)
    except ClusterError as exc:
        # keep what the lost cluster finished: the variants' own selections, no robust set
        part = BatchResult.partial(exc, settings, sweep=sweep, backend=args.backend,
                                   provenance=batch_provenance(variants, sweep))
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
    if args.sweep and sw.map:
        console.warn([f"{sw.file}: the 'map:' block is the plane of a stability map "
                      f"(select-approximants map --sweep {sw.file}); a batch study does not "
                      "draw it"], kind="note")
    blocks = _outputs(args, res, nominal_of(), console, progress)
    if args.json:
        res.to_json(args.json, extra=blocks)
        console.wrote("batch JSON", args.json)
    if args.csv:
        res.to_csv(args.csv)
        console.wrote("batch CSV", args.csv)
    if getattr(args, "lock", None):
        _write_lock(args, res, console)
    console.timings(progress)             # after the outputs: their phases are timed too
    console.files_written()
    return 0 if res.robust.feasible else 1


def _write_lock(args, res, console: Console) -> None:
    """The robust set's lock (with every variant's own selection and settings, and the input
    files' digests)."""
    if not res.robust.feasible:
        console.warn([f"no lock written to {args.lock}: the robust selection is infeasible"])
        return
    console.wrote("lock file", write_lock(res.robust, args.lock,
                                          variants=[v.selection for v in res.variants],
                                          provenance=res.provenance))


def _check(args, variants, settings, progress) -> int:
    """``--check LOCK`` over the batch's variants: the locked robust set re-scored on every
    variant (no refit), then the batch itself (in parallel) for a cheaper robust set."""
    lock = read_lock(args.check)
    engines = [v.engine() for v in variants]
    overrides = {k: v for k, v in settings.scoring.items() if v is not None}
    result = check_variants(engines, lock, names=[v.name for v in variants],
                            limits=settings.limits, overrides=overrides, cheaper=False)
    lines, ok = list(result.messages), result.ok
    if ok:
        res = run_batch(variants, settings, jobs=args.jobs, backend=args.backend,
                        scheduler=args.scheduler, cache=args.cache,
                        progress=progress)
        r = res.robust
        if r.feasible and r.added_states < lock.added_states:
            ok = False
            lines = [f"{args.check}: a robust set with fewer states now meets the tolerance "
                     "on every variant: " + ", ".join(f"{k}={v}" for k, v in r.names.items())
                     + f" ({added(r.added_states)}, max error {pct(r.max_error)}) "
                     f"instead of the locked {lock.added_states}"]
        else:                # the robust search bounds nothing from below: "found", not "exists"
            # the check's "not searched" is answered by this search
            lines[0] = lines[0].removesuffix(NOT_SEARCHED)
            lines.append(f"{args.check}: no robust set with fewer states was found on every "
                         f"variant (the batch's search: {added(r.added_states)}"
                         + (")" if r.feasible else ", none feasible)"))
    console = Console(args)
    console.report("\n".join(lines), headline=lines[0])
    console.warn(result.notes, kind="note")
    return 0 if ok else 1
