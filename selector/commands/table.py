"""``select-approximants table``: accuracy of every approximant and the preliminary choice.

Paper §4 step 1: for each delay ``tau`` and band ``fmax``, ``(omega tau)max = 2 pi fmax tau``;
the table lists, per family and order, ``max |dA|``, ``max |dphi|`` on ``[0, (omega tau)max]``
and the computed right-half-plane poles/zeros, and marks the lowest-order approximants within
both tolerances.

``--families B`` (only ``none`` and band-optimal) or ``+B`` (all and band-optimal) adds the
delay's ``Bm,n@(omega tau)max`` fits (m = 0, n-1, n; :func:`selector.selection.candidates.band_candidates`) to
the candidates of the preliminary choice, and a second table per delay: for every order, the
max errors of ``Bm,n``, Padé ``Pm,n`` and Paynter of the same order on the same band
(:func:`selector.approximants.band.compare_band`).

The tables are formatted by :mod:`selector.report`.
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict

from ..approximants import candidates, families as FAMILIES
from ..approximants.accuracy import preliminary_choice
from ..approximants.audit import paper_claim_mismatches, paper_preliminary_breaks
from ..approximants.band import compare_orders
from ..errors import InputError
from ..files import check_output_dir, check_output_path, write_text
from ..model import load_engine
from ..output.plots import write_accuracy_plots
from ..output.report import format_band_comparison, format_preliminary
from ..selection.candidates import band_candidates
from ..spec import Families
from .common import Console, add_progress_arguments, families_text, fraction, progress_of

DESCRIPTION = "accuracy table of the approximants and the preliminary choice per delay (paper §4)"


def add_arguments(parser):
    parser.add_argument("--tau", type=float, nargs="+", action="extend", metavar="SECONDS",
                        help="delay(s) in seconds (repeatable)")
    parser.add_argument("engine", nargs="?", metavar="ENGINE",
                        help="take the delays (and fmax if not given) from an engine file "
                             "('-': YAML from stdin)")
    parser.add_argument("--engine", dest="engine_flag", metavar="FILE",
                        help="the same as the positional ENGINE (kept for older scripts)")
    parser.add_argument("--fmax", type=float, help="upper frequency of the model, Hz")
    parser.add_argument("--amp-tol", type=fraction, default=0.05, metavar="X|X%",
                        help="tolerance on max |dA| = max ||F(jx)| - 1|, a fraction or a "
                             "percentage (default 5%%)")
    parser.add_argument("--phase-tol", type=float, default=15.0,
                        help="tolerance on max |dphi|, degrees (default 15)")
    parser.add_argument("--max-order", type=int, default=6, help="highest order n (default 6)")
    parser.add_argument("--families", nargs="+", metavar="FAMILY",
                        help="families to list, 'P,T0' or 'P T0': " + " ".join(FAMILIES)
                             + " (default all); "
                             "B: band-optimal Bm,n fitted on each delay's band, compared with "
                             "Pade/Paynter of the same order ('B' = none + B, '+B' = all + B)")
    parser.add_argument("--allow-rhp-poles", action="store_true",
                        help="let approximants with right-half-plane poles be chosen")
    parser.add_argument("--json", metavar="FILE",
                        help="also write the tables as JSON ('-': to stdout, the text then "
                             "goes to stderr)")
    parser.add_argument("--plots", metavar="DIR",
                        help="write dA and dphi versus omega*tau per family and order (paper "
                             "Figs. 2-6), with (omega*tau)max of each delay marked")
    add_progress_arguments(parser)


def _delays(args) -> tuple[list[tuple[str, float]], float | None, bool]:
    """The delays to tabulate (label, seconds), fmax, and whether an engine file gave them."""
    delays = [(f"tau={t:g}", t) for t in (args.tau or [])]
    fmax = args.fmax
    if args.engine and args.engine_flag:
        raise InputError("table: give the engine file once (ENGINE or --engine FILE)")
    path = args.engine or args.engine_flag
    if path:
        engine = load_engine(path)             # unreadable files: ModelError from the parser
        delays += sorted(engine.delays.items(), key=lambda kv: kv[1])
        if fmax is None and "fmax" in engine.defaults:
            fmax = float(engine.defaults["fmax"])
    return delays, fmax, bool(path)


def _relevant_breaks(breaks, delays, fmax: float, of_engine: bool):
    """The paper's preliminary choices that break its phase rule, as far as they concern the
    table: all of them for delays typed with ``--tau`` (the paper's own audit); for an engine
    file only those of a delay it has (the same value, in the paper's band ``fmax``)."""
    if not of_engine:
        return breaks
    return tuple(b for b in breaks
                 if math.isclose(2 * math.pi * fmax * b.tau, b.x_max, rel_tol=1e-9)
                 and any(math.isclose(tau, b.tau, rel_tol=1e-9) for _, tau in delays))


def run(args) -> int:
    console, progress = Console(args), progress_of(args)
    if args.json:
        check_output_path(args.json, "table JSON", stdout=True)
    delays, fmax, of_engine = _delays(args)
    if args.plots:
        check_output_dir(args.plots, "figures")
    if not delays:
        raise InputError("table: give --tau SECONDS [...] or an engine file")
    if fmax is None:
        raise InputError("table: give --fmax (Hz)")
    if not (fmax > 0 and math.isfinite(fmax)):
        raise InputError(f"table: --fmax must be a positive number of Hz, got {fmax:g}")
    for label, tau in delays:
        if not (tau > 0 and math.isfinite(tau)):
            raise InputError(f"table: delay {label} must be a positive number of seconds, got {tau:g}")
    fam = Families.parse(families_text(args.families))
    base, fractions = fam.closed, fam.band_fractions
    band = bool(fractions)
    common = list(candidates(args.max_order, base))
    keys = {a.key for a in common}
    choices, bands = [], []
    with progress.task("band fits" if band else "accuracy", total=len(delays),
                       unit="delays") as bar:
        for label, tau in delays:
            x_max = 2 * math.pi * fmax * tau
            extra = list(band_candidates(x_max, args.max_order, fractions, keys)) if band else []
            c = preliminary_choice(tau, fmax, args.amp_tol, args.phase_tol,
                                   max_order=args.max_order, candidates=common + extra,
                                   allow_rhp_poles=args.allow_rhp_poles)
            choices.append((label, c))
            bands.append(compare_orders(x_max, args.max_order) if band else None)
            bar.update()
    text = ["\n\n".join(format_preliminary(label, c) + ("" if rows is None else
                        "\n\n" + format_band_comparison(rows, c.x_max, c.best))
                        for (label, c), rows in zip(choices, bands))]
    mismatches = paper_claim_mismatches()
    if mismatches:
        text.append("\nRHP audit (computed) disagrees with the paper's §3 claim for n <= 5:")
        text += [f"  {m}" for m in mismatches]
    breaks = _relevant_breaks(paper_preliminary_breaks(), delays, fmax, of_engine)
    if breaks:
        text.append("\nThe paper's preliminary choice (§4, fmax = 50 Hz, dphi ~ 10-15 deg) breaks "
                    "its own phase rule (computed):")
        text += [f"  {b}" for b in breaks]
    console.report("\n".join(text), headline="preliminary choice: " + ", ".join(
        f"{label}={c.best or '(none meets both tolerances)'}" for label, c in choices))
    if args.json:
        doc = {"delays": [dict(c.to_json(), delay=label,
                               **({} if rows is None else
                                  {"band_comparison": [asdict(r) for r in rows]}))
                          for (label, c), rows in zip(choices, bands)],
               "paper_claim_mismatches": [{"name": m.name, "claim": m.claim, "found": m.found}
                                          for m in mismatches],
               "paper_rule_breaks": [{"delay": b.delay, "tau": b.tau, "name": b.name,
                                      "x_max": b.x_max, "phase_deg": b.phase_deg,
                                      "amplitude": b.amplitude, "rule_deg": b.rule_deg}
                                     for b in breaks]}
        write_text(args.json, json.dumps(doc, indent=1))   # unusable path: one line (cli)
        console.wrote("table JSON", args.json)
    if args.plots:
        console.wrote("figures", *write_accuracy_plots(args.plots, base, min(args.max_order, 6),
                                                       taus=dict(delays), fmax=fmax))
    console.timings(progress)
    console.files_written()
    return 0
