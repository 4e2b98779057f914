"""``select-approximants table``: accuracy of every approximant and the preliminary choice.

Paper §4 step 1: for each delay ``tau`` and band ``fmax``, ``(omega tau)max = 2 pi fmax tau``;
the table lists, per family and order, ``max |dA|``, ``max |dphi|`` on ``[0, (omega tau)max]``
and the computed right-half-plane poles/zeros, and marks the lowest-order approximants within
both tolerances.
"""

from __future__ import annotations

import json
import math

from ..approximants import families as FAMILIES
from ..approximants.accuracy import preliminary_choice
from ..approximants.audit import paper_claim_mismatches
from ..errors import InputError, SelectorError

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
                        help="families to list: " + " ".join(FAMILIES) + " (default all)")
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
        try:
            engine = load_engine(args.engine)
        except SelectorError:
            raise
        except (OSError, ImportError) as exc:
            raise InputError(f"{args.engine}: cannot read engine file: {exc}") from None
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
    lines = [f"delay {label}: tau = {choice.tau:g} s, fmax = {choice.fmax:g} Hz, "
             f"(omega*tau)max = {choice.x_max:.4g};  tolerances max|dA| <= {choice.amp_tol:g}, "
             f"max|dphi| <= {choice.phase_tol:g} deg",
             f"  {'family':8s} {'name':10s} {'n':>3s} {'max|dA|':>10s} {'max|dphi|':>10s} "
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
        lines.append(f"  {r.family:8s} {r.name:10s} {r.order:3d} {_fmt(r.max_amp, 10)} "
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


def run(args) -> int:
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
    choices = [(label, preliminary_choice(tau, fmax, args.amp_tol, args.phase_tol,
                                          max_order=args.max_order, families=args.families,
                                          allow_rhp_poles=args.allow_rhp_poles))
               for label, tau in delays]
    print("\n\n".join(render(label, c) for label, c in choices))
    mismatches = paper_claim_mismatches()
    if mismatches:
        print("\nRHP audit (computed) disagrees with the paper's §3 claim for n <= 5:")
        for m in mismatches:
            print(f"  {m}")
    if args.json:
        doc = {"delays": [dict(c.to_json(), delay=label) for label, c in choices],
               "paper_claim_mismatches": [{"name": m.name, "claim": m.claim, "found": m.found}
                                          for m in mismatches]}
        try:
            with open(args.json, "w") as fh:
                json.dump(doc, fh, indent=1)
        except OSError as exc:
            raise InputError(f"{args.json}: cannot write JSON: {exc.strerror}") from None
    if args.plots:
        from ..plots import write_accuracy_plots

        write_accuracy_plots(args.plots, args.families, min(args.max_order, 6),
                             taus=dict(delays), fmax=fmax)
    return 0
