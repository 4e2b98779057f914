"""The step responses of a selection in words and tables (text output and report section).

:func:`step_summary` gives the lines that say how the responses were made (end time and its
basis, the exact run's step and accuracy, stability or divergence); :func:`step_table` the
time-domain error of every approximated set on every channel; :func:`format_step_responses`
puts both together for the terminal.  The report (:mod:`selector.output.document`) renders the
same lines and table.

Examples
--------
>>> from selector.model import load_engine
>>> from selector.selection import select
>>> from selector.analysis.exhibits import step_responses
>>> from selector.spec import ScoringSpec
>>> eng = load_engine("tests/data/chugging.yaml")
>>> td = step_responses(eng, select(eng, ScoringSpec.for_engine(eng, fmax=100.0)))
>>> print(format_step_responses(td).splitlines()[0])
step responses of 'chugging' (unit step of each channel's input, from rest) on [0, 0.05] s
"""

from __future__ import annotations

import math
import textwrap

from ..analysis.timedomain import TimeDomain
from .report import text_table

__all__ = ["SCHEME_NAMES", "scheme_name", "error_text", "step_summary", "step_table",
           "format_step_responses"]

#: How the approximated sets of :func:`selector.analysis.exhibits.step_responses` are named.
SCHEME_NAMES = {"all none": "delays dropped (all none)", "preliminary": "preliminary choice",
                "selected": "selected"}


def scheme_name(label: str) -> str:
    """The display name of a step-response label (``"all none"`` -> delays dropped ...)."""
    return SCHEME_NAMES.get(label, label)


def error_text(e) -> str:
    """``"3.65 % at 0.1229 s"`` for a :class:`~selector.analysis.timedomain.TimeError`."""
    if e is None:
        return "-"
    if not math.isfinite(e.max):
        return f"inf at {e.at_s:.4g} s"
    return f"{100 * e.max:.3g} % at {e.at_s:.4g} s"


def _accuracy(x) -> str:
    return "not estimated" if x is None or not math.isfinite(x) else f"{100 * x:.2g} %"


def step_summary(td: TimeDomain) -> list[str]:
    """Sentences on how the step responses were made and how far to trust them.

    The end time and why; the exact run (method of steps, SDIRK2) with its step and its
    accuracy from step halving; the model's stability; for an unstable model where its
    response leaves the plot range; the definition of the time-domain error.
    """
    acc = td.accuracy
    worst = max((v for v in acc.estimate.values() if math.isfinite(v)), default=math.nan)
    out = [f"End time T = {td.end_time.t_end:.4g} s: "
           + ("given." if td.end_time.basis == "given" else f"{td.end_time.basis}."),
           f"Exact delayed model: method of steps (SDIRK2), step h = {acc.h:.3g} s "
           f"({acc.steps} steps); accuracy by step halving: estimated error at most "
           f"{_accuracy(worst)} of each response's range "
           + ("(converged: " if acc.converged else "(NOT converged: ") + f"{acc.message})."]
    if td.diverged:
        out.append(f"The exact model is UNSTABLE: its step response leaves the plot range at "
                   f"t = {td.diverged_at:.4g} s (of T = {td.end_time.t_end:.4g} s); every "
                   "response is shown and compared up to there.")
    elif td.stable is False:
        out.append("The exact model is UNSTABLE (a root in the right half-plane, verified), "
                   "although its response stays in the plot range up to "
                   f"T = {td.end_time.t_end:.4g} s.")
    elif td.stable:
        out.append(f"The exact model is {td.verdict}." if td.verdict else
                   "The exact model is stable.")
    elif td.verdict is not None:
        out.append(f"The exact model's stability is {td.verdict}.")
    out.append("Time-domain error: max over [0, T] of |y − y_exact| / (max y_exact − "
               "min y_exact), and the time where it is reached.")
    return out


def step_table(td: TimeDomain) -> tuple[list[str], list[list[str]]]:
    """``(header, rows)``: one row per approximated set (the selected set last), one column per
    channel with its time-domain error and where; first row the exact run's accuracy."""
    chans = list(td.channels.values())
    labels = list(dict.fromkeys(k for c in chans for k in c.approximations))
    labels = [k for k in labels if k != "selected"] + (["selected"] if "selected" in labels
                                                       else [])
    header = ["set", *(c.channel for c in chans)]
    rows = [["exact: estimated error", *(_accuracy(c.accuracy) for c in chans)]]
    rows += [[scheme_name(k), *(error_text(c.errors.get(k)) for c in chans)] for k in labels]
    return header, rows


def format_step_responses(td: TimeDomain, notes: bool = True) -> str:
    """The text block of ``select --step``: the summary, the error table and (``notes``) the
    notes (the command line prints those on stderr instead)."""
    out = [f"step responses of '{td.engine}' (unit step of each channel's input, from rest) on "
           f"[0, {td.end_time.t_end:.4g}] s"]
    out += [textwrap.fill(s, 100, initial_indent="  ", subsequent_indent="    ")
            for s in step_summary(td)]
    header, rows = step_table(td)
    out.append("")
    out += text_table(header, rows)
    if notes:
        out += [textwrap.fill(f"note: {n}", 100, initial_indent="  ",
                              subsequent_indent="    ") for n in td.notes]
    return "\n".join(out)
