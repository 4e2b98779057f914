"""Arguments every command shares: the scoring settings and the search limits, declared once.

:func:`add_scoring_arguments` adds the flags of :data:`selector.spec.SETTINGS`;
:func:`scoring_settings` turns parsed arguments into the mapping of *given* settings (None for a
flag not given) that :meth:`selector.spec.ScoringSpec.for_engine` lays over an engine file's
``selection:`` block.  :data:`FLAGS` is how the CLI names a setting in an error message.
"""

from __future__ import annotations

import argparse
import math
import sys
from contextlib import ExitStack, contextmanager
from pathlib import Path
from typing import Mapping

from ..analysis.system import output_variables
from ..errors import InputError, printable
from ..executor import dask_client
from ..model.lft import engine_lft
from ..files import check_output_dir, check_output_path, refuse_overwriting
from ..progress import MODES, Progress
from ..spec import percent
from ..selection.algorithms import ALGORITHMS, DEFAULT_TIME_LIMIT, Limits, Workers, make

__all__ = ["FLAGS", "fraction", "fraction_pair", "add_scoring_arguments",
           "add_search_arguments", "add_progress_arguments", "add_verbosity_arguments",
           "families_text", "progress_of", "Console", "check_batch_only", "scoring_settings",
           "search_limits",
           "algorithm", "check_outputs", "add_outputs_argument", "export_outputs", "write_export",
           "check_comparison_options"]



def fraction(text: str) -> float:
    """A fraction flag's value: ``0.05`` or ``5%``; a bare number >= 1 is refused (it reads
    as a percentage typed without its sign: ``5`` would be 500 %).

    The range the setting allows (>= 0, < 1 ...) is checked by the library.

    Examples
    --------
    >>> fraction("0.05"), fraction("5%"), fraction("12.5 %")
    (0.05, 0.05, 0.125)
    >>> fraction("5")
    Traceback (most recent call last):
    ...
    argparse.ArgumentTypeError: 5 is not a fraction (>= 1 would be 500 %); did you mean 5%?
    """
    m = percent(text)
    try:
        value = float(text if m is text else m)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected a fraction such as 0.05 or a percentage such as 5%, got "
            f"{text[:40]!r}") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"expected a finite number, got {text[:40]!r}")
    if m is not text:                        # a percentage, already a fraction
        return value
    if value >= 1:
        raise argparse.ArgumentTypeError(
            f"{text.strip()} is not a fraction (>= 1 would be {100 * value:g} %); did you mean "
            f"{text.strip()}%?")
    return value


def fraction_pair(text: str) -> tuple[float, float]:
    """``DF,DD`` where each may be a fraction or a percentage (:func:`fraction`).

    Examples
    --------
    >>> fraction_pair("5%,0.02")
    (0.05, 0.02)
    """
    parts = text.split(",")
    if len(parts) != 2:
        raise argparse.ArgumentTypeError(f"expected DF,DD (two numbers), got {text[:40]!r}")
    df, dd = (fraction(p) for p in parts)
    return df, dd


def families_text(tokens) -> str | None:
    """The ``--families`` tokens (``P,T0`` or ``P T0``, or both) as one spelling for
    :meth:`selector.spec.Families.parse`, which splits blanks, commas and semicolons."""
    if tokens is None:
        return None
    tokens = [tokens] if isinstance(tokens, str) else list(tokens)
    for t in tokens:                        # '--families P T0 engine.yaml' took the engine
        if t == "-" or t.lower().endswith((".yaml", ".yml", ".npz", ".mat")):
            raise InputError(f"--families: {t} is an engine file, not a family; give the "
                             "engine file first, or end the families with --")
    return " ".join(tokens)

#: Setting or option name -> command-line flag.
FLAGS = {"fmax": "--fmax", "tolerance": "--tolerance", "metric": "--metric", "floor": "--floor",
         "reference": "--reference", "max_order": "--max-order", "families": "--families",
         "per_link": "--per-link", "budget": "--budget", "time_limit": "--time-limit",
         "stability": "--no-stability-agreement"}


def add_scoring_arguments(p: argparse.ArgumentParser, title: str) -> None:
    """The scoring settings (defaults: each engine file's ``selection:`` block)."""
    g = p.add_argument_group(title)
    g.add_argument("--fmax", type=float, help="band top, Hz: errors are scored on (0, fmax]")
    g.add_argument("--tolerance", type=fraction, metavar="X|X%",
                   help="max gain error on every channel: a fraction or a percentage, 0.05 or "
                        "5%% (default 5%%; a bare number >= 1 is refused)")
    g.add_argument("--metric", choices=("modulus", "complex"),
                   help="modulus: ||Wa|-|We||/|We| (default, the paper's); complex: |Wa-We|/|We|")
    g.add_argument("--floor", type=fraction, metavar="X|X%",
                   help="divide by max(|We|, FLOOR*max|We|) so that a deep notch cannot dominate "
                        "(a fraction or a percentage; default 0)")
    g.add_argument("--reference", metavar="exact|pade:N",
                   help="score against the exact delayed model (default) or all-PN,N (also "
                        "'PN,N' or pade(T, N))")
    g.add_argument("--max-order", type=int, help="highest candidate order per link (default 6)")
    g.add_argument("--families", nargs="+", metavar="FAMILY",
                   help="candidate families, 'P,T0,Pi0' or 'P T0 Pi0' (give them after the "
                        "engine file) (none, T0, P, Tn, Pi0, Pin, R(T0,1), "
                        "R(T0,2), R(P1,1)); 'none' is always a candidate.  B: band-optimal "
                        "Bm,n (m = 0, n-1, n) fitted per delay on its band 2*pi*fmax*tau: "
                        "'+B' = all families + B, 'B' = none + B only, 'P,+B' = P + B; "
                        "'+B@0.5/0.75/1' also fits on those fractions of the band (more "
                        "candidates, slower search); '+Bw': fits weighted by the engine's "
                        "sensitivity to each delay")
    g.add_argument("--per-link", action="store_true",
                   help="choose per delay link instead of per delay")
    g.add_argument("--no-stability-agreement", dest="stability", action="store_false",
                   default=None,
                   help="drop the stability-agreement criterion (default on: the approximated "
                        "model, parasitic eigenvalues excluded, must reach the exact model's "
                        "stability verdict, and no approximant may make an unstable parasitic "
                        "mode of a stable model); the gain tolerance alone decides")


def add_search_arguments(g) -> None:
    """The search algorithm and its limits (added to an existing argument group)."""
    g.add_argument("--algorithm", default="auto", choices=tuple(ALGORITHMS),
                   help="auto (default): the exact level scan where it can finish, else an "
                        "upper-bound search (milp) beside the exact tree scan, bounds shared, and "
                        "the lower bound of an LP relaxation of the first-order gains; "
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
            "families": families_text(args.families),
            "per_link": True if args.per_link else None,
            "stability": getattr(args, "stability", None)}


def search_limits(args) -> Limits:
    """The search limits of the command line."""
    if args.budget is not None and args.budget < 1:
        raise InputError(f"--budget must be >= 1, got {args.budget}")
    t = args.time_limit
    if not (math.isfinite(t) and t > 0):
        raise InputError(f"--time-limit must be a positive number of seconds, got {t:g}")
    return Limits(time_limit=t, budget=args.budget)


def workers(args, client=None) -> Workers:
    """Where one engine's exact scans run: ``--jobs`` local workers (default every core) of
    ``--backend``, or the Dask cluster of ``--scheduler`` (``--backend dask``; ``client``: the
    connection :func:`cluster` opened to it)."""
    backend = getattr(args, "backend", "loky")
    scheduler = getattr(args, "scheduler", None)
    if scheduler is not None and backend != "dask":
        raise InputError("--scheduler is the address of a Dask cluster: give --backend dask "
                         "with it")
    if backend == "dask":
        if getattr(args, "jobs", None) is not None:
            raise InputError("--jobs sets local workers; with --backend dask the cluster's "
                             "workers score the blocks (leave --jobs out)")
        return Workers(backend="dask", scheduler=scheduler, client=client)
    jobs = getattr(args, "jobs", None)
    return Workers(-1 if jobs is None else jobs, backend)


@contextmanager
def cluster(args):
    """The Dask client of ``--backend dask`` (None for local workers), connected before the
    search starts: an unreachable ``--scheduler`` is refused at once, not when the first level
    large enough for the workers asks for them (seconds into the run, or never on a small
    engine, which then succeeded without a cluster), and the scans of the search share one
    connection."""
    if getattr(args, "backend", "loky") != "dask":
        yield None
        return
    scheduler = getattr(args, "scheduler", None)
    with ExitStack() as stack:
        try:
            client = stack.enter_context(dask_client(scheduler))
        except InputError as exc:
            if scheduler is None and "scheduler address" in str(exc):
                raise InputError("--backend dask needs --scheduler ADDRESS (the Dask "
                                 "scheduler, tcp://host:8786)") from None
            raise
        yield client


def algorithm(args, client=None):
    """The search algorithm of the command line (``--exhaustive``: the exact scan of every
    combination), its exact scans on the workers of ``--jobs``/``--backend`` (``client``: the
    Dask connection of :func:`cluster`)."""
    if getattr(args, "exhaustive", False):
        if args.algorithm not in ("auto", "levels"):
            raise InputError(f"--exhaustive is the exact level scan; it excludes --algorithm "
                             f"{args.algorithm}")
        return make("levels", workers=workers(args, client), exhaustive=True)
    return make(args.algorithm, workers=workers(args, client))


def add_preliminary_arguments(g, whose: str = "the") -> None:
    """``--phase-tol`` and ``--amp-tol``: the tolerances of the preliminary per-delay choice
    (``whose``: "the", or "each variant's")."""
    g.add_argument("--phase-tol", type=float, default=15.0,
                   help=f"phase tolerance (deg) of {whose} preliminary per-delay choice "
                        "(default 15)")
    g.add_argument("--amp-tol", type=fraction, default=0.05, metavar="X|X%",
                   help="amplitude tolerance of the preliminary per-delay choice (default 5%%)")


# --- progress and verbosity ---------------------------------------------------------------------
def add_progress_arguments(g) -> None:
    """``--progress auto|always|never`` and its alias ``--no-progress``."""
    g.add_argument("--progress", choices=MODES, default="auto",
                   help="progress of the long phases (band fits, search levels with their "
                        "combinations, ETA and the time left of --time-limit, roots, variants, "
                        "figures, report) on stderr: auto (default) a bar in a terminal, nothing "
                        "otherwise; always: a bar in a terminal, else the same as a status line "
                        "every 10 s (CI logs); never")
    g.add_argument("--no-progress", dest="progress", action="store_const", const="never",
                   help="the same as --progress never")


def add_verbosity_arguments(p: argparse.ArgumentParser) -> None:
    """``-q``/``-v`` (every command)."""
    g = p.add_mutually_exclusive_group()
    g.add_argument("-q", "--quiet", action="store_true",
                   help="print only the headline (the answer in one line) on stdout, and "
                        "nothing but errors on stderr (no warnings, notes or progress)")
    g.add_argument("-v", "--verbose", action="store_true",
                   help="also print the wall time of each phase (band fits, search, roots, "
                        "spectrum, step responses, curves, figures, report, export, variants) "
                        "and each file written, on stderr")


def progress_of(args) -> Progress:
    """The :class:`~selector.progress.Progress` of the command line (``-q``: never; with
    ``--progress always`` a contradiction, refused)."""
    mode = getattr(args, "progress", "never") or "never"
    if getattr(args, "quiet", False):
        if mode == "always":
            raise InputError("--progress always contradicts -q (which prints nothing but the "
                             "headline and errors): give one of them")
        return Progress("never")
    return Progress(mode)


def _flush_stdout() -> None:
    if sys.stdout is not None:
        sys.stdout.flush()


class Console:
    """Where a command's text goes: the report on stdout (on stderr when stdout carries the
    JSON, ``--json -``), warnings and notes on stderr; ``-q`` keeps only the headline and the
    errors, ``-v`` adds the time per phase.

    Examples
    --------
    >>> import argparse
    >>> c = Console(argparse.Namespace(quiet=True, verbose=False, json=None))
    >>> c.report("long text", headline="the answer")
    the answer
    """

    def __init__(self, args):
        self.quiet = bool(getattr(args, "quiet", False))
        self.verbose = bool(getattr(args, "verbose", False))
        self.json_to_stdout = getattr(args, "json", None) == "-"
        self._written: dict[str, list[str]] = {}

    def wrote(self, what: str, *paths) -> None:
        """Record files written (``what``: the output, ``"figures"``, ``"lock file"`` ...) for
        the closing list (:meth:`files_written`); standard output (``-``) is not a file."""
        names = [str(p) for p in paths if p is not None and str(p) != "-"]
        if names:
            self._written.setdefault(what, []).extend(names)

    def files_written(self) -> None:
        """The closing line on stderr: every file written, grouped by output (a directory's
        files counted); ``-v``: one line per file.  Nothing with ``-q`` or when none was."""
        if self.quiet or not self._written:
            return
        _flush_stdout()
        if self.verbose:
            for what, names in self._written.items():
                for name in dict.fromkeys(names):
                    print(printable(f"written: {name} ({what})"), file=sys.stderr)
            return
        parts = []
        for what, names in self._written.items():
            names = list(dict.fromkeys(names))
            if len(names) == 1:
                parts.append(f"{names[0]} ({what})")
                continue
            top = _common_dir(names)
            parts.append(f"{top}/ ({len(names)} files: {what})" if top else
                         f"{', '.join(names)} ({what})")
        print(printable("written: " + "; ".join(parts)), file=sys.stderr)

    @property
    def out(self):
        """The stream of the report (stderr when stdout carries the JSON)."""
        return sys.stderr if self.json_to_stdout else sys.stdout

    def report(self, text: str, headline: str | None = None) -> None:
        """The report (``-q``: only ``headline``, or nothing without one); control characters
        but its newlines and tabs escaped (a description's; a path given, a matrix file's name
        cannot retitle the terminal: the report escapes paths itself, newlines included)."""
        if self.quiet:
            if headline is not None:
                print(printable(headline), file=self.out)
            return
        print(printable(text, keep="\n\t"), file=self.out)

    def warn(self, lines, kind: str = "warning") -> None:
        """``warning: ...`` lines on stderr, each once (not with ``-q``)."""
        if self.quiet:
            return
        _flush_stdout()                     # keep the order of the two streams on a terminal
        for line in dict.fromkeys(lines):
            print(f"{kind}: {printable(line)}", file=sys.stderr)

    def timings(self, progress: Progress) -> None:
        """``-v``: the wall time of each phase (summed over its tasks) on stderr."""
        if not self.verbose:
            return
        _flush_stdout()
        total: dict[str, float] = {}
        for name, seconds in progress.timings:
            total[name] = total.get(name, 0.0) + seconds
        for name, seconds in total.items():
            print(f"time: {name}: {seconds:.2f} s", file=sys.stderr)


def _common_dir(names) -> str:
    """The deepest directory holding every file of ``names`` ('' when they share none)."""
    import os
    try:
        top = os.path.commonpath([os.path.dirname(n) or "." for n in names])
    except ValueError:                      # absolute and relative paths mixed
        return ""
    return "" if top in ("", ".") else top


def check_batch_only(args) -> None:
    """Options of a batch study (several engine files or ``--sweep``) given for one engine:
    an error naming the flag (an option either applies or is refused, never ignored)."""
    for dest, flag, why in (("csv", "--csv", "one row per variant"),
                            ("cache", "--cache", "the exact-reference solves of the variants")):
        if getattr(args, dest, None) is not None:
            raise InputError(f"{flag} applies to a batch study ({why}: several engine files "
                             "or --sweep), not to one engine"
                             + ("; write the selection with --json" if dest == "csv" else ""))


def add_outputs_argument(g) -> None:
    """``--outputs all|channels|NAME,...`` and ``--export-form auto|lft``: the outputs and
    the form of the ``--export`` file."""
    g.add_argument("--outputs", metavar="all|channels|NAME,...",
                   help="outputs of the --export system: channels (default: the channels' "
                        "output variables), all (every variable), or variable names")
    g.add_argument("--export-form", choices=("auto", "lft"), default="auto",
                   help="auto (default): the approximated system as ss (or dss); lft: also "
                        "the exact delay model in the LFT form of MATLAB's setDelayModel and "
                        "ControlSystems.jl's DelayLtiSystem (A, B1, B2, C1, C2, D11 ... tau), "
                        "beside it (docs/export.md)")


def write_export(args, engine, selection_map, outputs, console, source) -> None:
    """``--export``: the approximated system of ``selection_map`` on ``engine`` (``ss`` where
    the descriptor is regular, else ``dss``; with ``--export-form lft`` also the exact LFT),
    its provenance naming the engine file ``source``, and the lines that say what was written."""
    from ..analysis.system import assemble      # loaded only when a system is written
    from ..output.export import export_system
    from ..provenance import Provenance
    lft = (engine_lft(engine, output_variables(engine, outputs))
           if getattr(args, "export_form", "auto") == "lft" else None)
    exported = export_system(assemble(engine, selection_map, outputs), args.export,
                             provenance=Provenance.of(engine=source), lft=lft)
    console.wrote(f"exported system, form {exported.form}"
                  + (" and the exact LFT" if exported.lft else ""), args.export)
    if exported.form == "dss":
        console.warn([f"{args.export}: descriptor form (dss) written: {exported.reason}"],
                     kind="note")


def export_outputs(args, engine):
    """The ``--outputs`` of the command line for ``engine`` (None: the channels'), checked
    before the work; an error when there is no ``--export`` to take them."""
    if getattr(args, "export_form", "auto") != "auto" and not getattr(args, "export", None):
        raise InputError("--export-form chooses the form of the --export file, which is not "
                         "given")
    text = getattr(args, "outputs", None)
    if text is None:
        return None
    if not getattr(args, "export", None):
        raise InputError("--outputs chooses the outputs of the --export system, which is not "
                         "given")
    names = [t for t in text.replace(",", " ").split() if t]
    if names in (["all"], ["channels"]):
        names = names[0]
    elif not names or any(n in ("all", "channels") for n in names):
        raise InputError(f"--outputs: expected all, channels or variable names, got "
                         f"{text[:60]!r}")
    try:
        output_variables(engine, names)
    except InputError as exc:
        raise InputError(f"--outputs: {exc}") from None
    return names


def input_files(args) -> list[tuple[str, str]]:
    """``(what, path)`` of the files the command reads that an output must not overwrite: the
    engine files, the sweep file, the lock checked (a proof resumed may be: ``--resume F
    --json F`` continues it in place, the file replaced only when the run ends)."""
    engines = getattr(args, "engines", None) or getattr(args, "engine", None) or ()
    out = [("the engine file", e) for e in ([engines] if isinstance(engines, str) else engines)]
    for dest, what in (("sweep", "the sweep file"), ("check", "the lock checked")):
        if getattr(args, dest, None):
            out.append((what, getattr(args, dest)))
    return out


def check_outputs(args, files: Mapping[str, str]) -> None:
    """Every output path and the figure formats, before any work (not after minutes of it).

    ``files``: the file options of the command and what each holds (``{"json": "selection
    JSON", ...}``, the name in the message); ``--json`` may be ``-`` (standard output).
    """
    for opt, what in files.items():
        if getattr(args, opt, None):
            check_output_path(getattr(args, opt), what, stdout=opt == "json")
    outputs = [(f"--{opt}", getattr(args, opt, None)) for opt in files]
    refuse_overwriting(outputs, input_files(args))
    # a proof resumed may be replaced by the continued one (--resume F --json F), by no other
    refuse_overwriting([o for o in outputs if o[0] != "--json"],
                       [("the proof resumed", getattr(args, "resume", None))])
    # the export and figure modules load only with their options (a fast start, issue 22)
    if args.export:
        from ..output.export import EXPORT_SUFFIXES
        if Path(args.export).suffix.lower() not in EXPORT_SUFFIXES:
            raise InputError(f"--export {args.export}: the file must end in .npz or .mat")
    if args.plots:
        from ..output.plots import check_formats
        check_output_dir(args.plots, "figures")
        check_formats(args.plot_format)
    if args.report:
        check_output_dir(args.report, "report")


def check_comparison_options(args) -> None:
    """``--phase-tol``, ``--amp-tol`` (the preliminary choice) and ``--band`` (the spectrum)."""
    for opt, value in (("--phase-tol", args.phase_tol), ("--amp-tol", args.amp_tol)):
        if not value >= 0:                              # also rejects nan
            raise InputError(f"{opt} must be >= 0, got {value:g}")
    if not (math.isfinite(args.band) and args.band > 0):
        raise InputError(f"--band must be a positive number, got {args.band:g}")
