"""``select-approximants table``: accuracy of every approximant and the preliminary choice.

Paper §4 step 1: for each delay ``tau`` and band ``fmax``, ``(omega tau)max = 2 pi fmax tau``;
the table lists, per family and order, ``max |dA|``, ``max |dphi|`` on ``[0, (omega tau)max]``
and the computed right-half-plane poles/zeros, and marks the lowest-order approximants within
both tolerances.

``--families B`` (only ``none`` and band-optimal) or ``+B`` (all and band-optimal) adds the
delay's ``Bm,n@(omega tau)max`` fits (m = 0, n-1, n; :func:`selector.search.band_candidates`) to
the candidates of the preliminary choice, and a second table per delay: for every order, the
max errors of ``Bm,n``, Padé ``Pm,n`` and Paynter of the same order on the same band
(:func:`selector.band_optimal.compare_band`).
"""

from __future__ import annotations

import json
import math

from ..approximants import families as FAMILIES
from ..approximants.accuracy import preliminary_choice
from ..approximants.audit import paper_claim_mismatches
from ..errors import InputError

DESCRIPTION = "accuracy table of the approximants and the preliminary choice per delay (paper §4)"


def add_arguments(parser):
    parser.add_argument("--tau", type=float, nargs="+", action="extend", metavar="SECONDS",
                        help="delay(s) in seconds (repeatable)")
    parser.add_argument("--engine", metavar="FILE",
                        help="take the delays (and fmax if not given) from an engine file")
    parser.add_argument("--fmax", type=float, help="upper frequency of the model, Hz")
    parser.add_argument("--amp-tol", type=float, default=0.05,
                        help="tolerance on max |dA| = max ||F(jx)| - 1| (default 0.05)")
    parser.add_argument("--phase-tol", type=float, default=15.0,
                        help="tolerance on max |dphi|, degrees (default 15)")
    parser.add_argument("--max-order", type=int, default=6, help="highest order n (default 6)")
    parser.add_argument("--families", nargs="+", metavar="FAMILY",
                        help="families to list: " + " ".join(FAMILIES) + " (default all); "
                             "B: band-optimal Bm,n fitted on each delay's band, compared with "
                             "Pade/Paynter of the same order ('B' = none + B, '+B' = all + B)")
    parser.add_argument("--allow-rhp-poles", action="store_true",
                        help="let approximants with right-half-plane poles be chosen")
    parser.add_argument("--json", metavar="FILE", help="also write the tables as JSON")
    parser.add_argument("--plots", metavar="DIR",
                        help="write dA and dphi versus omega*tau per family and order (paper "
                             "Figs. 2-6), with (omega*tau)max of each delay marked")


def _delays(args) -> tuple[list[tuple[str, float]], float | None]:
    delays = [(f"tau={t:g}", t) for t in (args.tau or [])]
    fmax = args.fmax
    if args.engine:
        from ..model import load_engine

        engine = load_engine(args.engine)      # unreadable files: ModelError from the parser
        delays += sorted(engine.delays.items(), key=lambda kv: kv[1])
        if fmax is None and "fmax" in engine.defaults:
            fmax = float(engine.defaults["fmax"])
    return delays, fmax


def _fmt(v: float, width: int) -> str:
    if v == 0:
        return f"{0:>{width}.3g}"
    return f"{v:>{width}.3g}" if 1e-3 <= abs(v) < 1e4 else f"{v:>{width}.2e}"


def render(label: str, choice) -> str:
    """The text table of one :class:`PreliminaryChoice`."""
    w = max([10] + [len(r.name) for r in choice.rows])
    lines = [f"delay {label}: tau = {choice.tau:g} s, fmax = {choice.fmax:g} Hz, "
             f"(omega*tau)max = {choice.x_max:.4g};  tolerances max|dA| <= {choice.amp_tol:g}, "
             f"max|dphi| <= {choice.phase_tol:g} deg",
             f"  {'family':8s} {'name':{w}s} {'n':>3s} {'max|dA|':>10s} {'max|dphi|':>10s} "
             f"{'RHP p/z':>8s}  mark"]
    family_best = {n for names in choice.per_family.values() for n in names[:1]}
    last = None
    for r in sorted(choice.rows, key=lambda r: (FAMILIES.index(r.family)
                                                if r.family in FAMILIES else 99, r.order)):
        if r.family != last and last is not None:
            lines.append("")
        last = r.family
        mark = ""
        if r.name in choice.feasible:
            mark = "ok"
            if r.name in family_best:
                mark = "family choice"
            if r.name == choice.best:
                mark = "<== CHOICE"
        elif r.name in choice.rejected:
            mark = f"accurate, rejected: {choice.rejected[r.name]}"
        lines.append(f"  {r.family:8s} {r.name:{w}s} {r.order:3d} {_fmt(r.max_amp, 10)} "
                     f"{_fmt(r.max_phase, 10)} {r.rhp_poles:>4d}/{r.rhp_zeros:<3d}  {mark}")
    if choice.best:
        fam = ", ".join(f"{f}: {v[0]}" for f, v in choice.per_family.items())
        lines.append(f"  preliminary choice: {choice.best} (order "
                     f"{next(r.order for r in choice.rows if r.name == choice.best)}); "
                     f"also at that order: {', '.join(choice.overall[1:]) or '-'}")
        lines.append(f"  lowest order per family: {fam}")
    else:
        lines.append("  preliminary choice: none of the candidates meets both tolerances; "
                     "raise --max-order or the tolerances")
    return "\n".join(lines)


def band_table(x_max: float, max_order: int) -> list:
    """:func:`~selector.band_optimal.compare_band` rows for orders ``1..max_order`` (capped at
    :data:`~selector.band_optimal.MAX_ORDER`)."""
    from ..band_optimal import MAX_ORDER, compare_band

    return [r for n in range(1, min(int(max_order), MAX_ORDER) + 1)
            for r in compare_band(n, x_max)]


def _objective(r) -> float:
    """What ``Bm,n`` minimizes: the phase error (deg) for ``m = n``, else ``max |F - e^{-jx}|``."""
    return r.phase_deg if r.m == r.n else r.absolute


def render_band(rows, x_max: float, best: str | None = None) -> str:
    """Text table of :func:`band_table` rows: ``B`` against Padé/Paynter of the same ``m, n``.

    ``B/best`` is the ratio of ``B``'s objective (phase error for all-pass ``m = n``,
    ``max |F - e^{-jx}|`` otherwise) to the smallest one of the closed forms of the same degrees.
    """
    w = max([10] + [len(r.name) for r in rows])
    lines = [f"  band-optimal against Pade/Paynter of the same order on [0, {x_max:.4g}]:",
             f"  {'n':>3s} {'m':>3s} {'name':{w}s} {'max|dA|':>10s} {'max|dphi|':>10s} "
             f"{'max|F-e|':>10s} {'RHP p/z':>8s} {'B/best':>8s}  mark"]
    last = None
    for r in rows:
        if (r.m, r.n) != last and last is not None:
            lines.append("")
        last = (r.m, r.n)
        ratio = ""
        if r.family == "B":
            ref = min((_objective(q) for q in rows
                       if (q.m, q.n) == (r.m, r.n) and q.family != "B"), default=math.nan)
            ratio = _fmt(_objective(r) / ref, 8) if ref > 0 else "-"
        mark = "<== CHOICE" if r.name == best else ""
        lines.append(f"  {r.n:3d} {r.m:3d} {r.name:{w}s} {_fmt(r.amplitude, 10)} "
                     f"{_fmt(r.phase_deg, 10)} {_fmt(r.absolute, 10)} "
                     f"{r.rhp_poles:>4d}/{r.rhp_zeros:<3d} {ratio:>8s}  {mark}".rstrip())
    return "\n".join(lines)


def run(args) -> int:
    from dataclasses import asdict

    from ..approximants import candidates
    from ..search import band_candidates, split_families

    delays, fmax = _delays(args)
    if not delays:
        raise InputError("table: give --tau SECONDS [...] or --engine FILE")
    if fmax is None:
        raise InputError("table: give --fmax (Hz)")
    if not (fmax > 0 and math.isfinite(fmax)):
        raise InputError(f"table: --fmax must be a positive number of Hz, got {fmax:g}")
    for label, tau in delays:
        if not (tau > 0 and math.isfinite(tau)):
            raise InputError(f"table: delay {label} must be a positive number of seconds, got {tau:g}")
    base, fractions = split_families(args.families)
    band = bool(fractions)
    common = list(candidates(args.max_order, base))
    keys = {a.key for a in common}
    choices, bands = [], []
    for label, tau in delays:
        x_max = 2 * math.pi * fmax * tau
        extra = list(band_candidates(x_max, args.max_order, fractions, keys)) if band else []
        c = preliminary_choice(tau, fmax, args.amp_tol, args.phase_tol,
                               max_order=args.max_order, candidates=common + extra,
                               allow_rhp_poles=args.allow_rhp_poles)
        choices.append((label, c))
        bands.append(band_table(x_max, args.max_order) if band else None)
    print("\n\n".join(render(label, c) + ("" if rows is None else
                                             "\n\n" + render_band(rows, c.x_max, c.best))
                       for (label, c), rows in zip(choices, bands)))
    mismatches = paper_claim_mismatches()
    if mismatches:
        print("\nRHP audit (computed) disagrees with the paper's §3 claim for n <= 5:")
        for m in mismatches:
            print(f"  {m}")
    if args.json:
        doc = {"delays": [dict(c.to_json(), delay=label,
                               **({} if rows is None else
                                  {"band_comparison": [asdict(r) for r in rows]}))
                          for (label, c), rows in zip(choices, bands)],
               "paper_claim_mismatches": [{"name": m.name, "claim": m.claim, "found": m.found}
                                          for m in mismatches]}
        try:
            with open(args.json, "w") as fh:
                json.dump(doc, fh, indent=1)
        except OSError as exc:
            raise InputError(f"{args.json}: cannot write JSON: {exc.strerror}") from None
    if args.plots:
        from ..plots import write_accuracy_plots

        write_accuracy_plots(args.plots, base, min(args.max_order, 6),
                             taus=dict(delays), fmax=fmax)
    return 0
