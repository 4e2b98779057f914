"""The stdout table of a selection (issue 4): per delay, per channel, totals and comparisons."""

from __future__ import annotations

import math

from .selection import Selection


def pct(x: float) -> str:
    """An error as a percentage, ``inf`` when unbounded (pole on the axis)."""
    return "inf" if not math.isfinite(x) else f"{100 * x:.2f} %"


def _table(header: list[str], rows: list[list[str]], indent: str = "  ") -> list[str]:
    cols = [header] + rows
    w = [max(len(str(r[i])) for r in cols) for i in range(len(header))]
    line = lambda r: indent + "  ".join(str(v).ljust(w[i]) for i, v in enumerate(r)).rstrip()
    return [line(header), indent + "  ".join("-" * x for x in w)] + [line(r) for r in rows]


def _names(sel: dict) -> str:
    return ", ".join(f"{k}={v}" for k, v in sel.items()) or "-"


def format_selection(s: Selection) -> str:
    """A readable report of a :class:`Selection`."""
    out = [f"engine: {s.engine}" + (f"  ({s.source})" if s.source else ""),
           f"band (0, {s.fmax_hz:g}] Hz, tolerance {pct(s.tolerance)}, metric {s.metric}, "
           f"reference {s.reference}" + (f", floor {s.floor:g}" if s.floor else "")
           + (", per link" if s.per_link else ""), ""]
    if s.feasible:
        out.append(f"minimal selection: {s.added_states} added states "
                   f"(max error {pct(s.max_error)})")
    else:
        out.append(f"INFEASIBLE: no combination meets the tolerance {pct(s.tolerance)}"
                   + (f" with at most {s.searched_up_to} added states"
                      if s.searched_up_to is not None else "")
                   + f"; best found: {s.added_states} added states, max error {pct(s.max_error)}")
    out += _table(["delay", "tau (s)", "approximant", "order", "links", "states"],
                  [[c.delay, f"{c.tau:.6g}", c.approximant, str(c.order), str(c.links),
                    str(c.added_states)] for c in s.choices])
    out.append(f"  total: {s.added_states} added states; delay-free model {s.base_states} states "
               f"-> {s.base_states + s.added_states}")
    out.append("")
    out += _table(["channel", "max error", "at (Hz)"],
                  [[k, pct(v.max), f"{v.at_hz:.4g}"] for k, v in s.gain_error.items()])
    if s.pareto:
        out += ["", "Pareto front (fewest added states for each error level"
                + ("" if s.exhaustive else ", levels searched") + "):"]
        out += _table(["states", "max error", "selection"],
                      [[str(p.added_states), pct(p.max_error), _names(p.selection)]
                       for p in s.pareto])
    if s.comparisons:
        out += ["", "comparisons:"]
        out += _table(["choice", "states", "max error", "passes", "selection"],
                      [[c.label, str(c.added_states), pct(c.max_error),
                        "yes" if c.feasible else "no", _names(c.selection)]
                       for c in s.comparisons])
    if s.gas_paths:
        lim = s.gas_paths[0].limit_s
        out += ["", f"10 % rule (tau + tau' < 0.1/fmax = {1e3 * lim:.4g} ms):"]
        out += _table(["gas path", "delays", "sum (ms)", "rule"],
                      [[g.path, " + ".join(g.delays), f"{1e3 * g.total_s:.4g}",
                        "passes (may drop)" if g.passes else "fails"] for g in s.gas_paths])
    out += ["", f"evaluated {s.evaluated} combinations in {s.elapsed_s:.2f} s"
            + (" (exhaustive)" if s.exhaustive else "")]
    for w in s.warnings:
        out.append(f"warning: {w}")
    return "\n".join(out)
