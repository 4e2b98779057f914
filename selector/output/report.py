"""Text reports for stdout: a selection (issue 4), an engine summary, the accuracy tables.

One concept, the text on stdout: every command's tables through one formatter (tabulate) and
one layout, so that they read alike.

:func:`format_selection` (per delay, per channel, totals, comparisons), :func:`format_spectrum`
(exact roots, classified eigenvalues, verdicts), :func:`format_batch` (a batch study),
:func:`format_engine` (``select-approximants show``), :func:`format_preliminary` and
:func:`format_band_comparison` (``select-approximants table``, paper §4 step 1).
"""

from __future__ import annotations

import math
import re

import numpy as np
from tabulate import tabulate

from ..approximants import families as FAMILIES
from ..approximants.names import pade_alias
from ..errors import printable
from ..analysis.spectrum import SpectrumReport
from ..selection import Selection
from .format import added, pct, pct_cell, set_text


def text_table(header: list[str], rows: list[list], indent: str = "  ",
               align: str | None = None) -> list[str]:
    """The lines of one text table (:mod:`tabulate`, ``simple`` style): the header, a rule, the
    rows; an all-blank row is an empty separator line.  Every header that has a unit names it.

    ``align``: one letter per column, ``l`` or ``r`` (default: all left).

    Examples
    --------
    >>> print("\\n".join(text_table(["delay", "tau (s)"], [["t1", "0.002"]], align="lr")))
      delay      tau (s)
      -------  ---------
      t1           0.002
    """
    colalign = None if align is None else tuple({"l": "left", "r": "right"}[a] for a in align)
    text = tabulate([[str(v) for v in r] for r in rows], headers=header, tablefmt="simple",
                    disable_numparse=True, colalign=colalign)
    return [(indent + line).rstrip() if line.strip() else "" for line in text.splitlines()]


_table = text_table


def _stop(stopped_by: str) -> str:
    return {"time": "the search stopped at its time limit",
            "budget": "the search stopped at its budget",
            "workers": "the search lost its workers"}.get(stopped_by, "the search stopped")


def headline(s: Selection) -> str:
    """One line: the answer, and how strong the claim about it is (proven or not, the gap)."""
    why = f" ({s.lower_bound_reason})" if s.lower_bound_reason else ""
    if s.feasible and s.proven:
        return (f"minimal selection: {added(s.added_states)} (max error "
                f"{pct(s.max_error)}), proven minimal{why}")
    if s.feasible:
        return (f"feasible selection: {added(s.added_states)} (max error "
                f"{pct(s.max_error)}), lower bound {s.lower_bound}{why}, gap {s.gap}: "
                "not proven minimal")
    if s.searched_up_to is None and s.stopped_by == "none":
        proof = "proven: no combination of the candidates does"
    elif s.lower_bound > 0:
        proof = (f"proven for every combination of at most {added(s.lower_bound - 1)}; "
                 + (_stop(s.stopped_by) if s.stopped_by != "none"
                    else "larger ones were not all checked"))
    else:
        proof = "nothing proven: " + _stop(s.stopped_by)
    what = f"the tolerance {pct(s.tolerance)}" + "".join(
        f" and the {'stability agreement' if c == 'stability' else c + ' criterion'}"
        for c in s.criteria)
    return (f"INFEASIBLE: no combination meets {what} ({proof}); "
            f"best found: {added(s.added_states)}, max error {pct(s.max_error)}")


def format_selection(s: Selection, timing: bool = False) -> str:
    """A readable report of a :class:`Selection`.

    Its warnings are not in the report (``s.warnings``: the CLI prints them on stderr); the
    wall time only with ``timing`` (the text must not depend on timing otherwise).
    """
    out = [f"engine: {s.engine}" + (f"  ({printable(s.source)})" if s.source else ""),
           f"band (0, {s.fmax_hz:g}] Hz, tolerance {pct(s.tolerance)}, metric {s.metric}, "
           f"reference {s.reference}" + (f", floor {s.floor:g}" if s.floor else "")
           + (", per link" if s.per_link else ""), ""]
    out.append(headline(s))
    if s.failure:
        out.append(f"  {s.failure}")
    else:
        out += [f"  {v['message']}" for v in s.criteria.values()]
    out += _table(["delay", "tau (s)", "approximant", "order", "links", "added states"],
                  [[c.delay, f"{c.tau:.6g}", c.approximant, str(c.order), str(c.links),
                    str(c.added_states)] for c in s.choices], align="lrlrrr")
    out.append(f"  total: {added(s.added_states)}; delay-free model {s.base_states} states "
               f"-> {s.base_states + s.added_states}")
    out.append("")
    out += _table(["channel", "max error (%)", "at (Hz)"],
                  [[k, pct_cell(v.max), f"{v.at_hz:.4g}"] for k, v in s.gain_error.items()],
                  align="lrr")
    if s.pareto:
        out += ["", "Pareto front (fewest added states for each error level"
                + ("" if s.exhaustive else ", levels searched")
                + ("; * = found by the upper-bound search, not proven" if
                   any(not p.proven for p in s.pareto) else "") + "):"]
        out += _table(["added states", "max error (%)", "selection"],
                      [[str(p.added_states) + ("" if p.proven else " *"), pct_cell(p.max_error),
                        set_text(p.selection, "-")] for p in s.pareto], align="rrl")
    if s.comparisons:
        out += ["", "comparisons:"]
        out += _table(["choice", "added states", "max error (%)", "passes", "selection"],
                      [[c.label, str(c.added_states), pct_cell(c.max_error),
                        "yes" if c.feasible else "no", set_text(c.selection, "-")]
                       for c in s.comparisons], align="lrrll")
    if s.gas_paths:
        lim = s.gas_paths[0].limit_s
        out += ["", f"10 % rule (tau + tau' < 0.1/fmax = {1e3 * lim:.4g} ms):"]
        out += _table(["gas path", "delays", "sum (ms)", "rule"],
                      [[g.path, " + ".join(g.delays), f"{1e3 * g.total_s:.4g}",
                        "passes (may drop)" if g.passes else "fails"] for g in s.gas_paths],
                      align="llrl")
    out += ["", f"evaluated {s.evaluated} combinations"
            + (f" in {s.elapsed_s:.2f} s" if timing else "")
            + (" (exhaustive)" if s.exhaustive else "")]
    return "\n".join(out)


# --- select-approximants show ----------------------------------------------------------------
def _coef(c: float) -> str:
    return f"{c:.6g}"


def _sum(terms: list[tuple[float, str]]) -> str:
    """``[(2, 'x'), (-1, 'y')]`` -> ``2*x - y``."""
    out = []
    for c, name in terms:
        sign = "-" if c < 0 else "+"
        mag = abs(c)
        body = name if mag == 1 else f"{_coef(mag)}*{name}"
        out.append((sign, body))
    if not out:
        return "0"
    text = ("-" if out[0][0] == "-" else "") + out[0][1]
    return text + "".join(f" {s} {b}" for s, b in out[1:])


def equation_text(engine, i: int) -> str:
    """Row ``i`` as ``D x' + B x + C y = E u`` with the variable names."""
    # the nonzero columns only: a row of a 3,000-variable model has a handful of terms
    v, links, u = engine.variables, engine.links, engine.inputs
    lhs = [(engine.D[i, j], f"der({v[j]})") for j in np.flatnonzero(engine.D[i])]
    lhs += [(engine.B[i, j], v[j]) for j in np.flatnonzero(engine.B[i])]
    lhs += [(engine.C[i, l], f"{links[l].variable}(t - {links[l].delay})")
            for l in np.flatnonzero(engine.C[i])]
    rhs = [(engine.E[i, k], u[k]) for k in np.flatnonzero(engine.E[i])]
    return f"{_sum(lhs)} = {_sum(rhs)}"


def format_engine(engine, fmax: float | None = None, fmax_source: str = "",
                  static: dict | None = None) -> str:
    """The model summary printed by ``select-approximants show`` (the 10 % rule when ``fmax``).

    ``static``: :func:`selector.analysis.frequency.static_gains` (None: ``M(0)`` singular).
    """
    lines = [f"engine: {engine.name}" + (f"  ({printable(engine.source)})" if engine.source
                                          else "")]
    if engine.description:
        lines.append(f"  {engine.description}")
    diff = engine.differential_rows
    lines.append(f"variables ({engine.n_variables}): {', '.join(engine.variables)}")
    lines.append(f"inputs ({len(engine.inputs)}): {', '.join(engine.inputs) or '-'}")
    lines.append(f"equations ({len(engine.equations)}: {int(diff.sum())} differential, "
                 f"{int((~diff).sum())} algebraic), normalized as D x' + B x + C y = E u:")
    lines += _table(["equation", "kind", "D x' + B x + C y = E u"],
                    [[name, "differential" if diff[i] else "algebraic", equation_text(engine, i)]
                     for i, name in enumerate(engine.equations)])

    lines.append(f"delay links ({engine.n_links}):")
    lines += _table(["#", "delayed variable", "in equations"],
                    [[l + 1, f"{link.variable}(t - {link.delay})",
                      ", ".join(engine.equations[i] for i in np.flatnonzero(engine.C[:, l]))]
                     for l, link in enumerate(engine.links)], align="rll")

    path_of = {d: g for g, ds in engine.gas_paths.items() for d in ds}
    head = f"delays ({len(engine.delays)}):"
    if fmax:
        head += f"   (w*tau)max = 2 pi fmax tau at fmax = {fmax:g} Hz{fmax_source}"
    lines.append(head)
    lines += _table(["delay", "tau (ms)", "links", "gas path"]
                    + (["(w*tau)max (rad)"] if fmax else []),
                    [[d, f"{tau * 1e3:.4g}", len(engine.links_of(d)), path_of.get(d, "-")]
                     + ([f"{2 * np.pi * fmax * tau:.3g}"] if fmax else [])
                     for d, tau in sorted(engine.delays.items(), key=lambda kv: kv[1])],
                    align="lrrlr")

    lines.append(f"channels ({len(engine.channels)}):")
    rows = []
    for name, ch in engine.channels.items():
        w0, w0d = static[name] if static else (None, None)
        rows.append([name, f"{ch.output} / {ch.input}",
                     f"{w0.real:.6g}" if static else "M(0) singular",
                     ("same" if np.isclose(w0, w0d) else f"{w0d.real:.6g}") if static else "-"])
    lines += _table(["channel", "output / input", "W(0)", "W(0), delays dropped"], rows,
                    align="llrr")

    if engine.gas_paths:
        lines.append("gas paths" + (f", rule of thumb tau + tau' < 0.1/fmax = {0.1 / fmax * 1e3:.4g}"
                                    f" ms (fmax = {fmax:g} Hz{fmax_source}):" if fmax else
                                    " (give fmax for the 10 % rule):"))
        rows = []
        for g, ds in engine.gas_paths.items():
            total = sum(engine.delays[d] for d in ds)
            row = [g, " + ".join(ds), f"{total * 1e3:.4g}"]
            if fmax:
                row.append("holds: the rule says these delays may be dropped"
                           if total < 0.1 / fmax else
                           f"fails (= {total * fmax:.3g}/fmax): keep these delays")
            rows.append(row)
        lines += _table(["gas path", "delays", "sum (ms)"] + (["10 % rule"] if fmax else []),
                        rows, align="llrl")
        if fmax:
            lines.append("  (the rule ignores the engine's sensitivity; paper §4: unreliable for "
                         "staged-combustion engines, check the gains with 'select')")
    return "\n".join(lines)


# --- select-approximants table ---------------------------------------------------------------
def _fmt(v: float) -> str:
    """A table number: 3 significant digits, exponent form outside [1e-3, 1e4)."""
    if v == 0:
        return f"{0:.3g}"
    return f"{v:.3g}" if 1e-3 <= abs(v) < 1e4 else f"{v:.2e}"


def format_preliminary(label: str, choice) -> str:
    """The text table of one :class:`PreliminaryChoice`."""
    lines = [f"delay {label}: tau = {choice.tau:g} s, fmax = {choice.fmax:g} Hz, "
             f"(omega*tau)max = {choice.x_max:.4g};  tolerances max|dA| <= {choice.amp_tol:g}, "
             f"max|dphi| <= {choice.phase_tol:g} deg"]
    family_best = {n for names in choice.per_family.values() for n in names[:1]}
    rows, last = [], None
    for r in sorted(choice.rows, key=lambda r: (FAMILIES.index(r.family)
                                                if r.family in FAMILIES else 99, r.order)):
        if r.family != last and last is not None:
            rows.append([""] * 7)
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
        alias = pade_alias(r.name)
        rows.append([r.family, r.name + (f" = {alias}" if alias else ""), r.order,
                     _fmt(r.max_amp), _fmt(r.max_phase),
                     f"{r.rhp_poles}/{r.rhp_zeros}", mark])
    lines += _table(["family", "name", "n", "max|dA| (-)", "max|dphi| (deg)", "RHP p/z", "mark"],
                    rows, align="llrrrrl")
    if any(pade_alias(r.name) for r in choice.rows):
        lines.append("  Pn,n = pade:n is pade(tau, n) of MATLAB and ControlSystems.jl; every "
                     "spelling is accepted where a name is given")
    if choice.best:
        fam = ", ".join(f"{f}: {v[0]}" for f, v in choice.per_family.items())
        lines.append(f"  preliminary choice: {choice.best} (order "
                     f"{next(r.order for r in choice.rows if r.name == choice.best)}); "
                     f"also at that order: {', '.join(choice.overall[1:]) or '-'}")
        lines.append(f"  lowest order per family: {fam}")
    else:
        lines.append("  preliminary choice: none of the candidates meets both tolerances; "
                     "raise the maximum order or the tolerances")
    return "\n".join(lines)


def _objective(r) -> float:
    """What ``Bm,n`` minimizes: the phase error (deg) for ``m = n``, else ``max |F - e^{-jx}|``."""
    return r.phase_deg if r.m == r.n else r.absolute


def format_band_comparison(rows, x_max: float, best: str | None = None) -> str:
    """Text table of :func:`selector.approximants.band.compare_orders` rows: ``B`` against Padé/Paynter of the same ``m, n``.

    ``B/best`` is the ratio of ``B``'s objective (phase error for all-pass ``m = n``,
    ``max |F - e^{-jx}|`` otherwise) to the smallest one of the closed forms of the same degrees.
    """
    lines = [f"  band-optimal against Pade/Paynter of the same order on [0, {x_max:.4g}]:"]
    out, last = [], None
    for r in rows:
        if (r.m, r.n) != last and last is not None:
            out.append([""] * 9)
        last = (r.m, r.n)
        ratio = ""
        if r.family == "B":
            ref = min((_objective(q) for q in rows
                       if (q.m, q.n) == (r.m, r.n) and q.family != "B"), default=math.nan)
            ratio = _fmt(_objective(r) / ref) if ref > 0 else "-"
        out.append([r.n, r.m, r.name, _fmt(r.amplitude), _fmt(r.phase_deg), _fmt(r.absolute),
                    f"{r.rhp_poles}/{r.rhp_zeros}", ratio, "<== CHOICE" if r.name == best else ""])
    lines += _table(["n", "m", "name", "max|dA| (-)", "max|dphi| (deg)", "max|F-e| (-)",
                     "RHP p/z", "B/best (-)", "mark"], out, align="rrlrrrrrl")
    return "\n".join(lines)


def _fd(z) -> tuple[str, str]:
    """Frequency (Hz) and decrement of ``lambda = -delta f + j 2 pi f`` (a real root: 'real')."""
    f = z.imag / (2 * np.pi)
    return (f"{f:.3f}", f"{-z.real / f:.3f}") if f > 1e-12 else (f"{0.0:.3f}", "real")


def _rel(x) -> str:
    """A relative error in a column headed ``(%)``; blank when there is none."""
    return "" if not np.isfinite(x) else f"{100 * x:.3g}"


def format_spectrum(report: SpectrumReport, all_eigenvalues: bool = False) -> str:
    """Text tables: the matched/missed headline, exact roots with their matching eigenvalue,
    approximated eigenvalues with class, compared root and errors; verdicts.

    ``all_eigenvalues`` lists the eigenvalues outside the band too.  Errors are those of
    :func:`selector.analysis.spectrum.mode_errors`: ``f err`` relative to the root's modulus,
    ``decr. err`` relative to its decrement.  The report's warnings are not in the text
    (``report.warnings``: the CLI prints them on stderr).
    """
    ex = report.exact
    lines = [f"Spectrum of '{report.engine}' (band 0..{report.band * report.fmax:g} Hz, "
             f"lambda = -delta f + j 2 pi f)"]
    sel = ", ".join(f"{k}: {v}" for k, v in report.selection.items())
    lines.append(f"selection: {sel}")
    lines.append(report.headline)
    s0, s1, w = ex.box
    cnt = "not settled" if ex.certified_count is None else str(ex.certified_count)
    lines.append(f"exact roots in {s0:.6g} <= Re s <= {s1:.4g}, |Im s| <= {w:.4g} rad/s: "
                 f"certified count {cnt} (conjugates included), "
                 f"{'matches' if ex.count_matches else 'DOES NOT match'} the "
                 f"{ex.expected_count()} found")
    lines.append("")
    lines.append("Exact roots")
    ef, ed = report.root_errors()
    rows = []
    for k in np.flatnonzero(ex.in_band):
        z = ex.roots[k]
        f, d = _fd(z)
        i = report.nearest[k]
        if i < 0:
            tail = ["MISSED", "", "", "", ""]
        else:
            fa, da = _fd(report.eigenvalues[i])
            tail = ["yes", fa, da, _rel(ef[k]), _rel(ed[k])]
        rows.append([k + 1, f, d, f"{z.real:.4f}", f"{z.imag:.4f}", ex.multiplicities[k],
                     f"{ex.residuals[k]:.1e}", *tail])
    lines += _table(["#", "f (Hz)", "decr. (-)", "Re s (1/s)", "Im s (rad/s)", "mult",
                     "residual (-)", "matched", "eigenvalue f (Hz)", "decr. (-)", "f err (%)",
                     "decr. err (%)"], rows, indent="", align="rrrrrrrlrrrr")
    lines.append("")
    lines.append("Approximated eigenvalues")
    rows = []
    for i, z in enumerate(report.eigenvalues):
        if not (all_eigenvalues or report.in_band[i]):
            continue
        f, d = _fd(z)
        tr = ("-" if not report.tracked else report.tracking[i]
              + ("" if report.born_with[i] is None else f" ({report.born_with[i]})"))
        mark = " *" if report.tracked and report.classes[i] != report.tracking[i] else ""
        r = report.compared_root[i] if report.compared_root.size else np.nan
        if np.isfinite(r):
            rf, rd = _fd(r)
            root = (f"{'match' if report.classes[i] == 'physical' else 'nearest'} "
                    + (f"{rf} Hz decr. {rd}" if rd != "real" else f"real {r.real:.6g}"))
        else:
            root = "none known"
        rows.append([i + 1, f, d, f"{z.real:.4f}", f"{z.imag:.4f}", report.classes[i], tr,
                     _rel(report.f_error[i]), _rel(report.decrement_error[i]), root + mark])
    lines += _table(["#", "f (Hz)", "decr. (-)", "Re (1/s)", "Im (rad/s)", "class", "tracking",
                     "f err (%)", "decr. err (%)", "root compared with"], rows, indent="",
                    align="rrrrrllrrl")
    lines.append("  f err: |Im lambda - Im r|/|r| (complex root r), |lambda - r|/|r| (real root); "
                 "decr. err: |delta_a - delta_e|/max(delta_e, "
                 f"{report.tolerance.decrement_floor:g})")
    if report.disagreements.size:
        lines.append("  * tracking and the exact test disagree (the exact test is reported)")
    lines.append("")
    lines.append("Verdicts")
    lines.append(f"  exact system:        {report.exact_verdict}")
    prhp = report.parasitic_rhp
    lines.append(f"  approximated system: {report.approximated_verdict}"
                 " (parasitic eigenvalues excluded)"
                 + (f"; but {prhp.size} parasitic eigenvalue(s) in the right half-plane "
                    f"(rightmost Re s = {prhp.real.max():.4g} 1/s): the ODE system itself is "
                    "unstable" if prhp.size else ""))
    lines.append(f"  delay-difference part: {ex.neutral.message}")
    return "\n".join(lines)


def _batch_headline(r) -> str:
    head = "robust selection" if r.feasible else "robust selection INFEASIBLE; best found"
    line = (f"{head}: {added(r.added_states)}, max error {pct(r.max_error)} "
            f"(worst variant {r.worst_variant})")
    if r.feasible:
        line += (f", proven minimal ({r.lower_bound_reason})" if r.proven else
                 f", lower bound {r.lower_bound} ({r.lower_bound_reason}), gap {r.gap}: "
                 "not proven minimal")
    if r.searched_variants is not None and r.searched_variants < len(r.gaps):
        line += (f"; searched on {r.searched_variants} of {len(r.gaps)} variants, verified on "
                 f"all ({r.rounds} round{'s' if r.rounds != 1 else ''})")
    return line


_NUMBER = re.compile(r"[-+]?(?:\d+\.?\d*|\.\d+)(?:e[-+]?\d+)?", re.IGNORECASE)


def _variant_names(names: list[str], shown: int = 6) -> str:
    return ", ".join(names[:shown]) + (f" and {len(names) - shown} more"
                                        if len(names) > shown else "")


def batch_warnings(result) -> list[str]:
    """The warnings of a :class:`~selector.batch.BatchResult`, for stderr: the robust set's,
    then the variants', each once: a warning several variants share (the same text up to its
    numbers) is one line naming them, with the first one's numbers.

    Examples
    --------
    >>> from types import SimpleNamespace as N
    >>> v = lambda name, *w: N(name=name, selection=N(warnings=w))
    >>> res = N(robust=N(warnings=()), variants=[v("a", "W: 3.1 % at 50 Hz"),
    ...                                           v("b", "W: 2.9 % at 50 Hz", "other")])
    >>> for line in batch_warnings(res):
    ...     print(line)
    2 variants (a, b): W: 3.1 % at 50 Hz (the numbers of a; they differ between the variants)
    b: other
    """
    groups: dict[str, list[tuple[str, str]]] = {}
    for v in result.variants:
        for w in dict.fromkeys(v.selection.warnings):
            groups.setdefault(_NUMBER.sub("#", w), []).append((v.name, w))
    out = list(result.robust.warnings)
    for members in groups.values():
        names = list(dict.fromkeys(n for n, _ in members))
        first_name, first = members[0]
        if len(names) == 1:
            out.append(f"{first_name}: {first}")
        elif len({w for _, w in members}) == 1:
            out.append(f"{len(names)} variants ({_variant_names(names)}): {first}")
        else:
            out.append(f"{len(names)} variants ({_variant_names(names)}): {first} (the "
                       f"numbers of "
                       f"{first_name}; they differ between the variants)")
    return out


def format_batch(result, headline_only: bool = False) -> str:
    """The stdout table of a :class:`~selector.batch.BatchResult`: every variant's own set, the
    robust set and its cost on each variant (warnings: :func:`batch_warnings`).

    ``headline_only``: the robust set's one line.
    """
    r = result.robust
    if headline_only:
        return _batch_headline(r)
    gaps = {g.name: g for g in r.gaps}
    tol = result.variants[0].selection.tolerance
    s0 = result.variants[0].selection
    out = [f"{len(result.variants)} variant(s)" + (f" of {result.sweep}" if result.sweep else "")
           + f"; band (0, {s0.fmax_hz:g}] Hz, tolerance {pct(tol)}, metric {s0.metric}", ""]
    rows = []
    for v in result.variants:
        s, g = v.selection, gaps[v.name]
        rows.append([v.name, ", ".join(f"{k}={a}" for k, a in s.names.items()),
                     str(s.added_states), pct_cell(s.max_error) + ("" if s.feasible else " (!)"),
                     pct_cell(g.max_error), f"+{g.extra_states}"])
    out += _table(["variant", "own minimal set", "added states", "max error (%)",
                   "robust error (%)", "extra states"], rows, align="llrrrr")
    out.append("")
    out.append(_batch_headline(r))
    out += _table(["delay", "approximant", "order", "links", "added states"],
                  [[c.delay, c.approximant, str(c.order), str(c.links), str(c.added_states)]
                   for c in r.choices], align="llrrr")
    return "\n".join(out)


def map_rows(smap) -> tuple[list[str], list[list]]:
    """The stability map's table: one row per model (the exact one first): added states,
    boundary curves, displacement (max-norm of the unit square, and its x and y components),
    grid points whose verdict differs from the exact one."""
    n = smap.x.n * smap.y.n
    header = ["model", "added states", "curves", "displacement", f"dx/range {smap.x.name}",
              f"dy/range {smap.y.name}", f"verdicts differ (of {n})", "set"]
    ex = smap.exact
    undecided = int(np.sum(np.asarray(ex.verdicts) == -1))
    rows = [["exact", "", len(ex.curves), "", "", "", f"{undecided} not decided", ""]]
    for m in smap.approximated:
        d = m.displacement
        none = d is None or d.distance is None
        rows.append([m.label, m.added_states, len(m.curves),
                     "no boundary" if none else pct(d.distance),
                     "" if none else pct(d.x_fraction), "" if none else pct(d.y_fraction),
                     len(m.disagreements), set_text(m.selection or {})])
    return header, rows


def format_map(smap) -> str:
    """The text report of a stability map (:class:`selector.batch.stability_map.StabilityMap`)."""
    x, y = smap.x, smap.y
    ex = smap.exact
    v = np.asarray(ex.verdicts)
    lines = [f"Stability map of {smap.engine}: {x.name} {x.lo:.4g}..{x.hi:.4g} ({x.n} points) x "
             f"{y.name} {y.lo:.4g}..{y.hi:.4g} ({y.n} points), band (0, {smap.fmax:g}] Hz",
             f"exact: {int(np.sum(v == 1))} stable, {int(np.sum(v == 0))} unstable, "
             f"{int(np.sum(v == -1))} not decided grid points; {len(ex.curves)} boundary "
             f"curve(s)" + (f", {ex.unresolved} sign change(s) not resolved" if ex.unresolved
                            else "")]
    for c in ex.curves:
        if c.kind == "crossing":
            lines.append(f"  crossing at {c.f_hz.min():.4g}..{c.f_hz.max():.4g} Hz from "
                         f"({c.x[0]:.4g}, {c.y[0]:.4g}) to ({c.x[-1]:.4g}, {c.y[-1]:.4g})")
        else:
            lines.append(f"  real root at s = 0 from ({c.x[0]:.4g}, {c.y[0]:.4g}) to "
                         f"({c.x[-1]:.4g}, {c.y[-1]:.4g})")
    header, rows = map_rows(smap)
    lines += ["", *text_table(header, rows)]
    if smap.map_tol is not None:
        lines.append(f"map tolerance {pct(smap.map_tol)} of each axis's range")
    return "\n".join(lines)
