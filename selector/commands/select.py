"""``select-approximants ENGINE --fmax 50``: the minimal-order approximant set (default command).

Exit codes: 0 feasible (or lock check passed), 1 infeasible or lock check failed, 2 bad input,
3 numerical trouble, 4 internal error (:mod:`selector.cli`).
"""

from __future__ import annotations

import argparse
import math

from ..analysis.roots import exact_roots
from ..analysis.spectrum import analyze_spectrum
from ..spec import MODES_MAX_DECREMENT
from ..errors import ClusterError, InputError
from ..files import json_text, write_text
from ..model import load_engine
from ..model.checks import check_delay_band
from ..output.report import format_selection, format_spectrum, headline
from ..selection import Comparisons, select
from ..selection.algorithms import make
from ..spec import ScoringSpec
from . import batch_options
from .common import Console, add_outputs_argument, add_preliminary_arguments, \
    add_progress_arguments, add_scoring_arguments, add_search_arguments, algorithm, cluster, \
    check_batch_only, check_comparison_options, check_outputs, export_outputs, write_export, \
    fraction, fraction_pair, progress_of, scoring_settings, search_limits

DESCRIPTION = ("choose, for every delay of an engine model, the approximant set with the fewest "
               "added states whose gains match the exact model on (0, fmax]")


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("engine", nargs="*", help="engine file (.yaml, or matrices .npz/.mat; '-': "
                   "YAML from stdin); several files or --sweep: a batch study "
                   "(selector.commands.batch)")
    add_scoring_arguments(p, "scoring (defaults: the file's 'selection:' block)")
    g = p.add_argument_group("candidates and search")
    g.add_argument("--exhaustive", action="store_true",
                   help="score every combination (slow; must agree with the default search)")
    add_search_arguments(g)
    g.add_argument("--resume", metavar="FILE",
                   help="continue the proof recorded in the selection JSON FILE of an earlier "
                        "run (--json) on the same engine file and settings: its proven levels "
                        "are not scanned again, its set is the upper bound to prove")
    add_preliminary_arguments(g)
    add_progress_arguments(g)
    g = p.add_argument_group("output")
    g.add_argument("--json", metavar="FILE",
                   help="write the selection as JSON; '-': to stdout, and the text report "
                        "goes to stderr instead")
    g.add_argument("--export", metavar="FILE.npz|.mat",
                   help="write the approximated system of the chosen set: an explicit state "
                        "space A, B, C, D with state/input/output names (form 'ss'), or the "
                        "descriptor E, A, B, C, D (form 'dss') when the algebraic part does not "
                        "allow an explicit one (docs/export.md)")
    add_outputs_argument(g)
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
    g = p.add_argument_group("spectrum (selector.analysis.spectrum)")
    g.add_argument("--spectrum", action="store_true",
                   help="add the tables: exact roots, approximated eigenvalues with class, "
                        "error and matched root, stability verdicts")
    g.add_argument("--band", type=float, default=1.0,
                   help="widen the spectrum band to 0..BAND*fmax (default 1)")
    g.add_argument("--modes-tol", metavar="DF,DD", type=fraction_pair,
                   help="second criterion: every exact mode in the band with decrement <= "
                        "--modes-max-decrement matched by an eigenvalue within DF (relative) in "
                        "frequency and DD (absolute) in decrement (each a fraction or a "
                        "percentage: 0.05 or 5%%), the stability verdicts agree and the root "
                        "count is certified")
    g.add_argument("--modes-max-decrement", type=float, default=MODES_MAX_DECREMENT,
                   metavar="DELTA",
                   help="the modes --modes-tol applies to: decrement <= DELTA (default "
                        f"{MODES_MAX_DECREMENT:g}: the lightly damped modes, which decide "
                        "stability; real roots are not checked)")
    g = p.add_argument_group("time domain (selector.analysis.timedomain)")
    g.add_argument("--step-tol", type=fraction, metavar="X|X%",
                   help="further criterion: every channel's step response within X (fraction of "
                        "the exact response's range) of the exact delayed model's on [0, T]")
    g.add_argument("--step", action="store_true",
                   help="step responses per channel: the exact delayed model (method of steps, "
                        "accuracy by step halving) against the selected set and the comparison "
                        "sets; their time-domain errors in the text, JSON ('time_domain'), "
                        "report and step.png")
    g.add_argument("--t-end", type=float, metavar="T",
                   help="end time of the step responses, s (default: 5 time constants of "
                        "the slowest in-band exact root, at least 5 tau_max and 5/fmax, at "
                        "most 100/fmax)")
    batch_options.add_batch_arguments(p)


def _step(args):
    """The step criterion of ``--step-tol`` (None: off)."""
    if args.step_tol is None:
        return None
    return {"tolerance": args.step_tol, "t_end": args.t_end}


def _modes(args):
    """The modes criterion of ``--modes-tol DF,DD`` and ``--modes-max-decrement`` (None: off)."""
    if not args.modes_tol:
        return None
    df, dd = args.modes_tol                         # parsed by common.fraction_pair
    if not (df >= 0 and dd >= 0):                   # also rejects nan
        raise InputError(f"--modes-tol values must be >= 0, got {args.modes_tol!r}")
    if not args.modes_max_decrement > 0:
        raise InputError(f"--modes-max-decrement must be > 0, got {args.modes_max_decrement:g}")
    return [df, dd, args.modes_max_decrement]


def _refuse_unused(args) -> None:
    """Options that would change nothing without the one they qualify: errors naming both."""
    if args.plot_format != "png" and not (args.plots or args.report):
        raise InputError("--plot-format applies to --plots, which is not given")
    if args.band != 1.0 and not (args.spectrum or args.modes_tol):
        raise InputError("--band widens the band of --spectrum (and of --modes-tol), neither "
                         "of which is given")
    if args.modes_max_decrement != MODES_MAX_DECREMENT and not args.modes_tol:
        raise InputError("--modes-max-decrement qualifies --modes-tol, which is not given")
    if args.algorithm == "milp" and not args.check:
        for flag, given in (("--jobs", args.jobs is not None),
                            ("--backend", args.backend != "loky"),
                            ("--scheduler", args.scheduler)):
            if given:
                raise InputError(f"{flag} sets the workers of the exact scans; --algorithm milp "
                                 "has none (it runs in this process)")


def resume_proof(args, spec):
    """The proof of ``--resume FILE``, checked against this run (``selector.selection.resume``;
    None without ``--resume``)."""
    if not args.resume:
        return None
    from ..provenance import file_sha256
    from ..selection.resume import read_proof
    if args.algorithm == "milp" or getattr(args, "exhaustive", False):
        raise InputError(f"--resume continues the exact scan of a proof; --algorithm "
                         f"{'levels --exhaustive' if args.exhaustive else 'milp'} proves "
                         "nothing it could continue")
    return read_proof(args.resume, file_sha256(args.engine), spec)


def resumed(args, search, proof):
    """The search of ``--resume FILE`` (its ``proof``): the exact scans start above the levels
    the file's run proved, ``auto`` takes its set as the upper bound."""
    options = {"start": proof.start, "excluded_by": proof.excluded_by,
               "workers": search.workers}
    if args.algorithm == "auto":
        options["incumbent"] = proof.incumbent
    return make(args.algorithm, **options)


def _comparisons(args) -> Comparisons | None:
    """The comparison choices to score, or None where nothing shows them: ``-q`` prints the
    headline only, and neither the JSON, the report, the figures nor the step responses are
    asked for (a gate's quiet run does not pay for them)."""
    shown = not args.quiet or args.json or args.report or args.plots or args.step
    return Comparisons(args.phase_tol, args.amp_tol) if shown else None


def _check_end_time(args, engine, spec) -> None:
    """The step responses' end time, before the search (they would fail after it): one given
    (``--t-end``, the file's ``step: t_end``) within what the integrator can take, or the
    default's lower bound within the work cap's reach
    (:func:`selector.analysis.timedomain.check_end_time`)."""
    # the modules of the time domain load only with their options (a fast start, issue 22)
    from ..analysis.timedomain import check_end_time
    given = args.t_end if args.t_end is not None else getattr(spec.step, "t_end", None)
    name = "--t-end" if args.t_end is not None else \
        "the step criterion's t_end" if given is not None else "--step"
    check_end_time(engine, given, spec.fmax, name=name)


def run(args) -> int:
    if batch_options.wants_batch(args):
        from . import batch                    # the batch machinery only for a batch
        return batch.run(args)
    check_batch_only(args)
    _refuse_unused(args)
    args.engine = args.engine[0]
    engine = load_engine(args.engine)
    check_outputs(args, {"json": "selection JSON", "lock": "lock file",
                         "export": "exported system"})
    outputs = export_outputs(args, engine)
    limits = search_limits(args)
    check_comparison_options(args)
    if args.t_end is not None:
        if not (math.isfinite(args.t_end) and args.t_end > 0):
            raise InputError(f"--t-end must be a positive number of seconds, got {args.t_end:g}")
        if not (args.step or args.step_tol is not None):
            raise InputError("--t-end sets the end time of the step responses: give --step or "
                             "--step-tol with it")
    if args.check:
        if args.lock:
            raise InputError("--lock and --check exclude each other")
        for flag, given in (("--jobs", args.jobs is not None), ("--resume", args.resume),
                            ("--backend", args.backend != "loky"), ("--scheduler",
                                                                    args.scheduler)):
            if given:
                raise InputError(f"{flag} applies to a search; --check re-scores a lock "
                                 "(serially)")
        if args.step:
            raise InputError("--step shows the step responses of a new selection; --check "
                             "re-scores a locked one (use --step-tol to check them)")
        for flag in ("plots", "report", "export"):
            if getattr(args, flag):
                raise InputError(f"--{flag} draws or exports a new selection; --check re-scores "
                                 "a locked one (its text, --spectrum and --json apply)")
        from ..lock import check_lock, read_lock   # the gate's modules only for the gate
        lock = read_lock(args.check)
        result = check_lock(engine, lock, limits=limits,
                            overrides={**scoring_settings(args), "modes": _modes(args),
                                       "step": _step(args)}, progress=progress_of(args))
        console = Console(args)
        console.report("\n".join(result.messages), headline=result.messages[0])
        console.warn(result.notes, kind="note")
        extra = {}
        if args.spectrum and result.selection_map:
            rep = analyze_spectrum(engine, result.selection_map, lock.spec.fmax, band=args.band)
            console.report("\n" + format_spectrum(rep))
            console.warn(rep.warnings)
            extra["spectrum"] = rep.to_dict()
        if args.json:
            from ..provenance import Provenance
            doc = {**result.to_dict(), "lock": args.check,
                   "provenance": Provenance.of(engine=args.engine).to_dict(),
                   **extra}
            write_text(args.json, json_text(doc) + "\n")
            console.wrote("check JSON", args.json)
        console.files_written()
        return 0 if result.ok else 1

    spec = ScoringSpec.for_engine(engine, scoring_settings(args), modes=_modes(args),
                                  step=_step(args))
    check_delay_band(engine, spec.fmax, fmax_given=args.fmax is not None)
    if args.step or spec.step is not None:
        _check_end_time(args, engine, spec)
    console, progress = Console(args), progress_of(args)
    search = algorithm(args)                # every flag checked before a cluster is asked
    proof = resume_proof(args, spec)
    with cluster(args) as client:           # --backend dask: connected now, or refused now
        if client is not None:
            search = algorithm(args, client)
        if proof is not None:
            search = resumed(args, search, proof)
        sel = select(engine, spec, search, limits=limits,
                     comparisons=_comparisons(args), progress=progress)
    console.report(format_selection(sel, timing=console.verbose), headline=headline(sel))
    console.warn(sel.warnings)
    spectrum_report = roots = None
    if args.spectrum or spec.modes is not None:
        roots = exact_roots(engine, spec.fmax, band=args.band, progress=progress)
        with progress.task("spectrum", unit="sets"):
            spectrum_report = analyze_spectrum(engine, sel.selection_map, sel.fmax_hz,
                                               band=args.band, roots=roots)
        if args.spectrum:
            console.report("\n" + format_spectrum(spectrum_report))
            console.warn(spectrum_report.warnings)
    steps = None
    if args.step:
        from ..analysis.exhibits import step_responses
        from ..output.step_text import format_step_responses
        steps = step_responses(engine, sel, t_end=args.t_end, roots=roots, progress=progress)
        console.report("\n" + format_step_responses(steps, notes=False))
        console.warn([f"step responses: {n}" for n in steps.notes], kind="note")
    if args.json:
        extra = {}
        if spectrum_report is not None:
            extra["spectrum"] = spectrum_report.to_dict()
        if steps is not None:
            extra["time_domain"] = steps.to_dict()
        sel.to_json(args.json, extra=extra or None)
        console.wrote("selection JSON", args.json)
    if args.plots or args.report:
        from ..analysis.exhibits import exhibits
        from ..output.plots import check_formats, write_plots
        with progress.task("curves", unit="sets"):
            ex = exhibits(engine, sel, spectrum_report, step=steps)
        figures = None
        if args.plots:
            figures = write_plots(ex, args.plots, formats=check_formats(args.plot_format),
                                  progress=progress)
            console.wrote("figures", *figures)
        if args.report:
            from ..output.document import write_report    # only when a report is asked for
            from ..provenance import Provenance
            console.wrote("report", *write_report(
                ex, args.report, settings={f"option {k}": v for k, v in vars(args).items()
                                           if v not in (None, False)},
                provenance=Provenance.of(engine=args.engine), figures=figures,
                progress=progress))
        console.warn(ex.notes, kind="note")
    if args.export:
        with progress.task("export", unit="files"):
            write_export(args, engine, sel.selection_map, outputs, console, args.engine)
    if args.lock:
        if sel.feasible:
            from ..lock import write_lock
            console.wrote("lock file", write_lock(sel, args.lock))
        else:
            console.warn([f"no lock written to {args.lock}: the selection is infeasible"])
    console.timings(progress)
    console.files_written()
    if sel.stopped_by == "workers":     # the run did not finish: a failure, its outputs kept
        raise ClusterError(f"{args.engine}: the search lost its workers; the levels it "
                           f"completed are proven (lower bound {sel.lower_bound})"
                           + ("; --resume with the JSON written continues above them"
                              if args.json else ""))
    return 0 if sel.feasible else 1
