"""The robust set as a single run's selection: what a batch study's outputs are made of.

A batch study exists for its robust set, so it gets everything a single run gives a selection
-- figures, the report, the exported system, the spectrum -- on the *nominal engine*: the sweep
file's engine (its nominal variant when the sweep has one: :attr:`Sweep.nominal`), or the first
engine file given.  Per variant: the robust set's spectrum on it (the worst-case summary).

This module computes (:func:`robust_on`: a :class:`Selection` of one engine; the spectra; the
exported system through :func:`selector.analysis.system.assemble`); drawing and formatting are
:mod:`selector.output.batch`, on the single-run writers.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Iterator

import numpy as np

from ..analysis.exhibits import Exhibits, exhibits
from ..analysis.spectrum import SpectrumReport, analyze_spectrum
from ..files import json_number
from ..model import Engine
from ..selection import Comparisons, Problem, Selection
from ..selection.api import set_warnings
from ..selection.comparisons import compare, gas_path_rules
from ..selection.evaluate import slots_of
from ..selection.result import RobustSelection

__all__ = ["robust_on", "robust_map", "variant_exhibits", "VariantSpectrum", "spectrum_summary",
           "nominal_spectrum"]


def robust_map(engine: Engine, robust: RobustSelection) -> dict:
    """The robust set as a selection map of ``engine`` (keys: delay names, or :class:`Link` for
    per-link labels ``delay[variable]``), approximant objects where known.

    Examples
    --------
    ``res``: a batch study of three variants of the gas generator (``tau22`` +-10 %).

    >>> {k: a.name for k, a in robust_map(engine, res.robust).items()}
    {'tau22': 'Pi2,2', 'tau22r': 'P2,2'}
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
    >>> sel = robust_on(engine, res.robust, res.settings.spec(engine))   # the gas generator
    >>> sel.feasible, sel.added_states, round(sel.max_error, 4)
    (True, 6, 0.0352)
    """
    t0 = time.perf_counter()
    P = Problem(engine, spec, solve=solve)
    choices, per, at = P.score(robust_map(engine, robust))
    gain_error = P.gain_error(per, at)
    # the robust search's own warnings (the RHP poles among them) come with the robust set
    warnings = [f"the robust set of {len(robust.gaps)} variants, scored on this engine"] + [
        w for w in set_warnings(P, [c.function for c in choices], gain_error)
        if w not in robust.warnings]
    compared = compare(P, comparisons, warnings) if comparisons is not None else ()
    err = float(per.max())
    return Selection(
        engine=engine.name, source=str(engine.source), spec=spec, choices=tuple(choices),
        feasible=bool(err <= P.tolerance), max_error=err, gain_error=gain_error,
        base_states=int(np.linalg.matrix_rank(engine.D)), comparisons=compared,
        gas_paths=gas_path_rules(engine, spec.fmax), elapsed_s=time.perf_counter() - t0,
        warnings=tuple(warnings) + tuple(robust.warnings), algorithm="robust",
        searched_up_to=robust.searched_up_to, lower_bound=robust.searched_from)


def variant_exhibits(result) -> Iterator[tuple[str, Exhibits]]:
    """``(name, exhibits)`` of every variant's own selection (its gain curves, no spectrum), one
    at a time as the figures are drawn: never every variant's curves in memory at once.

    Examples
    --------
    >>> [name for name, ex in variant_exhibits(res)]
    ['tau22=0.0099', 'tau22=0.011', 'tau22=0.0121']
    """
    for v in result.variants:
        yield v.name, exhibits(v.engine(), v.selection, with_spectrum=False)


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
    stable_exact: bool | None          # None: not decided
    stable_approximated: bool | None
    headline: str

    @property
    def agrees(self) -> bool | None:
        """The verdicts agree (None: one of them is not decided)."""
        if self.stable_exact is None or self.stable_approximated is None:
            return None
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
                           int(rep.parasitic_rhp.size), rep.stable_exact,
                           rep.stable_approximated, rep.headline)


def spectrum_summary(result, band: float = 1.0, pool=None) -> list[VariantSpectrum]:
    """The robust set's spectrum on every variant (:func:`analyze_spectrum` without the
    tracking procedure), in variant order; ``pool`` (``map``) runs the variants in parallel.

    Examples
    --------
    >>> worst = max(spectrum_summary(res), key=lambda s: s.f_error)   # three gas generators
    >>> worst.name, worst.stable_exact, worst.stable_approximated, worst.parasitic_rhp
    ('tau22=0.0121', True, True, 0)
    """
    fmax = result.settings.scoring.get("fmax")

    def one(v):
        eng = v.engine()
        f = fmax if fmax is not None else result.settings.spec(eng).fmax
        rep = analyze_spectrum(eng, robust_map(eng, result.robust), f, band=band, tracking=False)
        return _summary(v.name, rep)

    variants = list(result.variants)
    return pool.map(one, variants) if pool is not None else [one(v) for v in variants]


def nominal_spectrum(result, nominal: Engine, band: float = 1.0) -> SpectrumReport:
    """The robust set's spectrum on the nominal engine (with the tracking procedure)."""
    fmax = result.settings.spec(nominal).fmax
    return analyze_spectrum(nominal, robust_map(nominal, result.robust), fmax, band=band)
