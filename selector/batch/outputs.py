"""What a batch study produces beside its tables: the robust set as a single run's outputs.

A batch study exists for its robust set, so it gets everything a single run gives a selection
-- figures, the report, the exported system, the spectrum -- on the *nominal engine*: the sweep
file's engine (its nominal variant when the sweep has one: :attr:`Sweep.nominal`), or the first
engine file given.  Per variant: each variant's own selection's figures, and the robust set's
error and spectrum on it (the variants table, the worst-case spectrum summary).

Nothing here draws or formats by itself: the figures are
:func:`selector.output.plots.write_plots`, the report :func:`selector.output.document.write_report`
(with a variants section), the system :func:`selector.analysis.system.assemble`, the spectrum
:func:`selector.analysis.spectrum.analyze_spectrum` -- the single-run writers.
"""

from __future__ import annotations

import math
import re
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Mapping, Sequence

import numpy as np

from ..analysis.spectrum import SpectrumReport, analyze_spectrum
from ..analysis.system import assemble
from ..files import json_number
from ..model import Engine
from ..selection import Comparisons, Problem, Selection
from ..selection.comparisons import compare, gas_path_rules
from ..selection.evaluate import slots_of
from ..selection.exhibits import exhibits
from ..selection.result import RobustSelection

__all__ = ["robust_on", "robust_map", "variants_table", "VariantSpectrum", "spectrum_summary",
           "format_spectrum_summary", "nominal_spectrum", "write_batch_plots",
           "write_batch_report", "export_robust", "file_name"]


def robust_map(engine: Engine, robust: RobustSelection) -> dict:
    """The robust set as a selection map of ``engine`` (keys: delay names, or :class:`Link` for
    per-link labels ``delay[variable]``), approximant objects where known.

    Examples
    --------
    >>> robust_map(engine, result.robust)                              # doctest: +SKIP
    {'tau22r': 'P1,1', 'tau22': <Pi3,3>, ...}
    """
    by_label = robust.selection_map
    per_link = any("[" in lab for lab in by_label)
    return {s.key: by_label[s.label] for s in slots_of(engine, per_link) if s.label in by_label}


def robust_on(engine: Engine, robust: RobustSelection, spec, *, solve=None,
              comparisons: Comparisons | None = Comparisons()) -> Selection:
    """The robust set as a :class:`Selection` of one engine, scored by that engine's problem
    (refined maxima, comparisons, gas-path rules) -- what the single-run writers take.

    Examples
    --------
    >>> sel = robust_on(load_engine("engines/staged_combustion.yaml"), res.robust,
    ...                 res.settings.spec(engine))                       # doctest: +SKIP
    >>> sel.feasible                                                    # doctest: +SKIP
    True
    """
    t0 = time.perf_counter()
    P = Problem(engine, spec, solve=solve)
    choices, per, at = P.score(robust_map(engine, robust))
    warnings = [f"the robust set of {len(robust.gaps)} variants, scored on this engine"]
    compared = compare(P, comparisons, warnings) if comparisons is not None else ()
    err = float(per.max())
    return Selection(
        engine=engine.name, source=str(engine.source), spec=spec, choices=tuple(choices),
        feasible=bool(err <= P.tolerance), max_error=err, gain_error=P.gain_error(per, at),
        base_states=int(np.linalg.matrix_rank(engine.D)), comparisons=compared,
        gas_paths=gas_path_rules(engine, spec.fmax), elapsed_s=time.perf_counter() - t0,
        warnings=tuple(warnings) + tuple(robust.warnings), algorithm="robust",
        searched_up_to=robust.searched_up_to, lower_bound=robust.searched_from)


def _g(x: float) -> str:
    return f"{x:.4g}"


def _pct(x: float) -> str:
    return "-" if math.isnan(x) else "inf" if not math.isfinite(x) else f"{100 * x:.3g} %"


def variants_table(result) -> tuple[list[str], list[list[str]]]:
    """The variants section: variant, varied parameters, the robust set's worst error there,
    the binding channel and frequency, pass/fail, and the variant's own optimum.

    Examples
    --------
    >>> header, rows = variants_table(res)                              # doctest: +SKIP
    >>> header[:3]                                                      # doctest: +SKIP
    ['variant', 'parameters', 'worst error']
    """
    gaps = {g.name: g for g in result.robust.gaps}
    header = ["variant", "parameters", "worst error", "binding channel", "at (Hz)", "robust set",
              "own optimum (states, error)"]
    rows = []
    for v in result.variants:
        g = gaps[v.name]
        ch, (m, f) = max(g.gain_error.items(), key=lambda kv: kv[1][0])
        params = ", ".join(f"{k}={_g(x)}" for k, x in v.values.items()) or "-"
        own = v.selection
        rows.append([v.name, params, _pct(g.max_error), ch, _g(f),
                     "passes" if g.feasible else "FAILS",
                     f"{own.added_states}, {_pct(own.max_error)}"
                     + ("" if own.feasible else " (infeasible)")])
    return header, rows


# --- spectrum over the variants -----------------------------------------------------------------
@dataclass(frozen=True)
class VariantSpectrum:
    """The robust set's spectrum on one variant, in a few numbers (band only)."""

    name: str
    matched: int
    in_band: int
    f_error: float             # max over matched in-band exact roots
    decrement_error: float
    parasitic_rhp: int
    stable_exact: bool
    stable_approximated: bool
    headline: str

    @property
    def agrees(self) -> bool:
        return self.stable_exact == self.stable_approximated

    def to_dict(self) -> dict:
        """JSON-ready (undefined errors are ``None``)."""
        return {"name": self.name, "matched": self.matched, "in_band": self.in_band,
                "f_error": json_number(self.f_error),
                "decrement_error": json_number(self.decrement_error),
                "parasitic_rhp": self.parasitic_rhp, "stable_exact": self.stable_exact,
                "stable_approximated": self.stable_approximated, "agrees": self.agrees,
                "headline": self.headline}


def _summary(name: str, rep: SpectrumReport) -> VariantSpectrum:
    ef, ed = rep.root_errors()
    band = rep.exact.in_band
    ok = band & rep.matched
    def worst(x):                        # NaN where not defined (a real root's decrement)
        x = np.asarray(x, float)[ok]
        x = x[np.isfinite(x)]
        return float(x.max()) if x.size else math.nan
    return VariantSpectrum(name, int(ok.sum()), int(band.sum()), worst(ef), worst(ed),
                           int(rep.parasitic_rhp.size), bool(rep.stable_exact),
                           bool(rep.stable_approximated), rep.headline)


def spectrum_summary(result, band: float = 1.0, pool=None) -> list[VariantSpectrum]:
    """The robust set's spectrum on every variant (:func:`analyze_spectrum` without the
    tracking procedure), in variant order; ``pool`` (``map``) runs the variants in parallel.

    Examples
    --------
    >>> worst = max(spectrum_summary(res), key=lambda s: s.f_error)     # doctest: +SKIP
    """
    fmax = result.settings.scoring.get("fmax")

    def one(v):
        eng = v.engine()
        f = fmax if fmax is not None else result.settings.spec(eng).fmax
        rep = analyze_spectrum(eng, robust_map(eng, result.robust), f, band=band, tracking=False)
        return _summary(v.name, rep)

    variants = list(result.variants)
    return pool.map(one, variants) if pool is not None else [one(v) for v in variants]


def format_spectrum_summary(rows: Sequence[VariantSpectrum]) -> str:
    """The worst case over the variants, then one line per variant (tabulate)."""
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
        lines.append(f"  largest frequency error of a matched mode: {_pct(r.f_error)} ({r.name})")
    if de:
        r = max(de, key=lambda r: r.decrement_error)
        lines.append(f"  largest decrement error of a matched mode: {_pct(r.decrement_error)} "
                     f"({r.name})")
    rhp = [r.name for r in rows if r.parasitic_rhp]
    lines.append("  parasitic right-half-plane eigenvalues: "
                 + (", ".join(rhp) if rhp else "none"))
    bad = [r.name for r in rows if not r.agrees]
    lines.append("  stability verdict (exact vs approximated) disagrees: "
                 + (", ".join(bad) if bad else "nowhere"))
    table = tabulate([[r.name, f"{r.matched}/{r.in_band}", _pct(r.f_error),
                       _pct(r.decrement_error), r.parasitic_rhp,
                       "stable" if r.stable_exact else "UNSTABLE",
                       "agrees" if r.agrees else "DISAGREES"] for r in rows],
                     headers=["variant", "matched", "max f error", "max decrement error",
                              "parasitic RHP", "exact", "approximated"], tablefmt="simple")
    return "\n".join(lines) + "\n\n" + table


# --- files --------------------------------------------------------------------------------------
def file_name(name: str) -> str:
    """A variant name as one directory name (``pKb=85%,tau22-10%`` stays readable)."""
    out = re.sub(r"[^A-Za-z0-9=%+,._-]", "_", name).strip("._") or "variant"
    return out[:120]


def write_batch_plots(result, nominal: Engine, directory, *, formats=("png",),
                      spectrum: SpectrumReport | None = None, solve=None,
                      robust_selection: Selection | None = None) -> list[Path]:
    """``directory/robust/``: the robust set's figures on the nominal engine;
    ``directory/variants/NAME/``: every variant's own selection's figures
    (:func:`selector.output.plots.write_plots`).  Returns the files written.

    Examples
    --------
    >>> write_batch_plots(res, nominal_engine, "results/throttle_plots")  # doctest: +SKIP
    """
    from ..output.plots import write_plots
    d = Path(directory)
    sel = robust_selection if robust_selection is not None else \
        robust_on(nominal, result.robust, result.settings.spec(nominal), solve=solve)
    out = write_plots(exhibits(nominal, sel, spectrum), d / "robust", formats=formats)
    used: set[str] = set()
    for v in result.variants:
        name = file_name(v.name)
        while name in used:
            name += "_"
        used.add(name)
        ex = exhibits(v.engine(), v.selection, with_spectrum=False)
        out += write_plots(ex, d / "variants" / name, formats=formats)
    return out


def write_batch_report(result, nominal: Engine, directory, *, settings: Mapping | None = None,
                       spectrum: SpectrumReport | None = None, solve=None,
                       robust_selection: Selection | None = None):
    """``report.md`` and ``report.html`` of the robust set on the nominal engine, with the
    variants section and the robust set's figures (:func:`selector.output.document.write_report`).

    Examples
    --------
    >>> write_batch_report(res, nominal_engine, "results/throttle_report")   # doctest: +SKIP
    """
    from ..output.document import write_report
    sel = robust_selection if robust_selection is not None else \
        robust_on(nominal, result.robust, result.settings.spec(nominal), solve=solve)
    r = result.robust
    header, rows = variants_table(result)
    n_fail = sum(1 for g in r.gaps if not g.feasible)
    text = (f"The robust set ({', '.join(f'{k}={v}' for k, v in r.names.items())}; "
            f"{r.added_states} added states) "
            + (f"meets the tolerance on all {len(r.gaps)} variants" if r.feasible
               else f"is infeasible: it fails on {n_fail} of {len(r.gaps)} variants")
            + f"; worst variant {r.worst_variant} ({_pct(r.max_error)}). The sections below "
              f"show it on the nominal engine {nominal.name} ({nominal.source}).")
    section = ("Variants" + (f" of {result.sweep}" if result.sweep else ""), text, header, rows)
    return write_report(exhibits(nominal, sel, spectrum), directory, settings=settings,
                        sections=(section,))


def export_robust(result, nominal: Engine, path) -> Path:
    """The robust set's approximated system of the nominal engine
    (:meth:`selector.analysis.system.DescriptorSystem.save`).

    Examples
    --------
    >>> export_robust(res, nominal_engine, "robust.npz")                # doctest: +SKIP
    """
    return assemble(nominal, robust_map(nominal, result.robust)).save(path)


def nominal_spectrum(result, nominal: Engine, band: float = 1.0) -> SpectrumReport:
    """The robust set's spectrum on the nominal engine (with the tracking procedure)."""
    fmax = result.settings.spec(nominal).fmax
    return analyze_spectrum(nominal, robust_map(nominal, result.robust), fmax, band=band)
