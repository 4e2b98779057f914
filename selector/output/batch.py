"""A batch study's robust set through the single-run writers: figures, the report with a
variants section, the worst-case spectrum summary (text).

The batch result and the robust set's exhibits on the nominal engine (of its
:class:`~selector.selection.Selection` there, :func:`selector.batch.outputs.robust_on`) come in;
this module only formats and draws,
with :func:`selector.output.plots.write_plots` and :func:`selector.output.document.write_report`.
"""

from __future__ import annotations

import math
import re
from pathlib import Path
from typing import Iterable, Mapping, Sequence

from ..progress import as_progress
from ..analysis.exhibits import Exhibits
from .document import write_report
from .format import added, num, pct_short
from .plots import write_plots

__all__ = ["variants_table", "format_spectrum_summary", "write_batch_plots",
           "write_batch_report", "file_name"]


def variants_table(result) -> tuple[list[str], list[list[str]]]:
    """The variants section: variant, varied parameters, the robust set's worst error there,
    the binding channel and frequency, pass/fail, and the variant's own optimum.

    Examples
    --------
    ``res``: a batch study of three variants of the gas generator (``tau22`` +-10 %).

    >>> header, rows = variants_table(res)
    >>> header[:3], rows[0][:3]
    (['variant', 'parameters', 'worst error'], ['tau22=0.0099', 'tau22=0.0099', '3.35 %'])
    """
    gaps = {g.name: g for g in result.robust.gaps}
    header = ["variant", "parameters", "worst error", "binding channel", "at (Hz)", "robust set",
              "own optimum (states, error)"]
    rows = []
    for v in result.variants:
        g = gaps[v.name]
        ch, (m, f) = max(g.gain_error.items(), key=lambda kv: kv[1][0])
        params = ", ".join(f"{k}={num(x)}" for k, x in v.values.items()) or "-"
        own = v.selection
        rows.append([v.name, params, pct_short(g.max_error), ch, num(f),
                     "passes" if g.feasible else "FAILS",
                     f"{own.added_states}, {pct_short(own.max_error)}"
                     + ("" if own.feasible else " (infeasible)")])
    return header, rows


def format_spectrum_summary(rows: Sequence) -> str:
    """The worst case over the variants, then one line per variant (tabulate); ``rows``:
    :func:`selector.batch.outputs.spectrum_summary`."""
    from tabulate import tabulate
    if not rows:
        return "no variants"
    lines = []
    fe = [r for r in rows if math.isfinite(r.f_error)]
    de = [r for r in rows if math.isfinite(r.decrement_error)]
    least = min(rows, key=lambda r: (r.matched - r.in_band, r.name))
    lines.append("robust set, spectrum over the variants (worst case):")
    lines.append(f"  fewest in-band exact roots matched: {least.matched} of {least.in_band} "
                 f"({least.name})")
    if fe:
        r = max(fe, key=lambda r: r.f_error)
        lines.append(f"  largest frequency error of a matched mode: {pct_short(r.f_error)} ({r.name})")
    if de:
        r = max(de, key=lambda r: r.decrement_error)
        lines.append(f"  largest decrement error of a matched mode: {pct_short(r.decrement_error)} "
                     f"({r.name})")
    rhp = [r.name for r in rows if r.parasitic_rhp]
    lines.append("  parasitic right-half-plane eigenvalues: "
                 + (", ".join(rhp) if rhp else "none"))
    bad = [r.name for r in rows if r.agrees is False]
    lines.append("  stability verdict (exact vs approximated) disagrees: "
                 + (", ".join(bad) if bad else "nowhere"))
    table = tabulate([[r.name, f"{r.matched}/{r.in_band}", pct_short(r.f_error),
                       pct_short(r.decrement_error), r.parasitic_rhp,
                       {True: "stable", False: "UNSTABLE"}.get(r.stable_exact, "NOT DECIDED"),
                       {True: "agrees", False: "DISAGREES"}.get(r.agrees, "not decided")]
                      for r in rows],
                     headers=["variant", "matched", "max f error", "max decrement error",
                              "parasitic RHP", "exact", "approximated"], tablefmt="simple")
    return "\n".join(lines) + "\n\n" + table


# --- files --------------------------------------------------------------------------------------
def file_name(name: str) -> str:
    """A variant name as one directory name (``pKb=85%,tau22-10%`` stays readable)."""
    out = re.sub(r"[^A-Za-z0-9=%+,._-]", "_", name).strip("._") or "variant"
    return out[:120]


def write_batch_plots(robust: Exhibits, variants: Iterable[tuple[str, Exhibits]], directory, *,
                      n_variants: int | None = None, formats=("png",),
                      progress=None) -> list[Path]:
    """``directory/robust/``: the robust set's figures on the nominal engine (``robust``, its
    exhibits there, :func:`~selector.analysis.exhibits.exhibits` of the robust set's
    :class:`~selector.selection.Selection`); ``directory/variants/NAME/``: every variant's own
    selection's figures (``variants``: ``(name, exhibits)``, e.g.
    :func:`selector.batch.outputs.variant_exhibits`; ``n_variants`` their number, for the
    progress bar).  Returns the files written.

    Examples
    --------
    ``res``: a batch study of three variants of the gas generator (``tau22`` +-10 %); the
    robust set's figures and the first variant's (each figure takes a fraction of a second):

    >>> from itertools import islice
    >>> from selector.batch.outputs import robust_on, variant_exhibits
    >>> from selector.analysis.exhibits import exhibits
    >>> ex = exhibits(engine, robust_on(engine, res.robust, spec))
    >>> files = write_batch_plots(ex, islice(variant_exhibits(res), 1), tmp / "plots")
    >>> sorted({f.parent.name for f in files}), sorted({f.name for f in files})
    (['robust', 'tau22=0.0099'], ['accuracy.png', 'gain_errors.png', 'gains.png', 'pareto.png', 'spectrum.png'])
    """
    d = Path(directory)
    out = write_plots(robust, d / "robust", formats=formats, progress=progress)
    used: set[str] = set()
    with as_progress(progress).task("variant figures", total=n_variants,
                                    unit="variants") as bar:
        for vname, ex in variants:
            name = file_name(vname)
            while name in used:
                name += "_"
            used.add(name)
            out += write_plots(ex, d / "variants" / name, formats=formats)
            bar.update()
    return out


def write_batch_report(result, robust: Exhibits, directory, *,
                       settings: Mapping | None = None, figures=None,
                       progress=None) -> list[Path]:
    """``report.md`` and ``report.html`` of the robust set on the nominal engine (``robust``,
    its exhibits there), with the variants section and the robust set's figures (``figures``:
    those already drawn by :func:`write_batch_plots`, copied instead of drawn again); returns
    the files written.

    Examples
    --------
    >>> from selector.batch.outputs import robust_on
    >>> from selector.analysis.exhibits import exhibits
    >>> ex = exhibits(engine, robust_on(engine, res.robust, spec))
    >>> md, page, *figures = write_batch_report(res, ex, tmp / "report")
    >>> md.name, page.name, "tau22=0.0121" in md.read_text()
    ('report.md', 'report.html', True)
    """
    nominal = robust.engine
    r = result.robust
    header, rows = variants_table(result)
    n_fail = sum(1 for g in r.gaps if not g.feasible)
    text = (f"The robust set ({', '.join(f'{k}={v}' for k, v in r.names.items())}; "
            f"{added(r.added_states)}) "
            + (f"meets the tolerance on all {len(r.gaps)} variants" if r.feasible
               else f"is infeasible: it fails on {n_fail} of {len(r.gaps)} variants")
            + f"; worst variant {r.worst_variant} ({pct_short(r.max_error)}). The sections below "
              f"show it on the nominal engine {nominal.name} ({nominal.source}).")
    section = ("Variants" + (f" of {result.sweep}" if result.sweep else ""), text, header, rows)
    return write_report(robust, directory, settings=settings, sections=(section,),
                        figures=figures, progress=progress)
