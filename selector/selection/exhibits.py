"""What a design review shows of a selection, computed once: gain curves and the spectrum.

:func:`exhibits` gathers, for a :class:`~selector.selection.result.Selection`, the gains on a
plotting grid of the exact model, the paper's comparison sets and the selected set, their
pointwise errors against the reference, and the classified spectrum.  The figures
(:mod:`selector.output.plots`) and the report (:mod:`selector.output.document`) only draw and
format these.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Mapping

import numpy as np

from ..analysis.frequency import gains
from ..analysis.spectrum import SpectrumReport, analyze_spectrum
from ..errors import SelectorError
from ..spec import error_denominator, relative_error
from .result import Selection

__all__ = ["Curve", "GainCurves", "Exhibits", "gain_curves", "exhibits", "default_grid"]

#: Curve kinds, in drawing order.
KINDS = ("exact", "all none", "all P1,1", "all T0,1", "preliminary", "selected")


@dataclass(frozen=True, eq=False)
class Curve:
    """Gains of one approximant set on the plotting grid.

    Attributes
    ----------
    kind : str
        One of :data:`KINDS`.
    label : str
        Legend text, with the approximant names.
    selection : mapping
        Delay -> approximant name (empty for the exact model).
    added_states : int
    gains : mapping channel -> complex ndarray
    errors : mapping channel -> ndarray
        Pointwise error against the reference (the selection's metric and floor).
    """

    kind: str
    label: str
    selection: Mapping
    added_states: int
    gains: Mapping[str, np.ndarray]
    errors: Mapping[str, np.ndarray] = field(default_factory=dict)


@dataclass(frozen=True, eq=False)
class GainCurves:
    """The curves of a selection's gain figures (paper Fig. 7) and their errors.

    ``reference`` is ``"exact"`` or ``"pade:N"`` (the errors are against it); ``notes`` says why
    a comparison is missing (an approximant pole on the axis makes ``M(jw)`` singular).
    """

    f_hz: np.ndarray
    curves: tuple[Curve, ...]
    reference: str
    notes: tuple[str, ...] = ()


@dataclass(frozen=True, eq=False)
class Exhibits:
    """Everything the figures and the report of one selection show."""

    engine: object
    selection: Selection
    curves: GainCurves
    spectrum: SpectrumReport | None = None
    notes: tuple[str, ...] = ()


def default_grid(fmax: float, n: int = 1500) -> np.ndarray:
    """Linear plotting grid on ``(0, fmax]`` Hz (the paper's axes are linear in f)."""
    return np.linspace(fmax / n, fmax, n)


def _names(sel: Mapping) -> str:
    return ", ".join(f"{k}={v}" for k, v in sel.items())


def curve_kind(label: str) -> str:
    """The curve kind of a comparison label (:data:`KINDS`)."""
    return "preliminary" if label.startswith("preliminary") else label


def gain_curves(engine, selection: Selection, f_hz=None) -> GainCurves:
    """Gains and pointwise errors of the exact model, the comparison sets and the selected set.

    Examples
    --------
    >>> gc = gain_curves(engine, selection)                              # doctest: +SKIP
    >>> [c.kind for c in gc.curves]                                      # doctest: +SKIP
    ['exact', 'all none', 'all P1,1', 'all T0,1', 'preliminary', 'selected']
    """
    f = default_grid(selection.fmax_hz) if f_hz is None else np.asarray(f_hz, float).ravel()
    notes: list[str] = []
    raw = [("exact", "exact (delays kept)", {}, 0, gains(engine, f))]
    for c in selection.comparisons:
        kind = curve_kind(c.label)
        if kind not in KINDS:
            continue
        sel = dict(c.selection)
        label = {"all none": "delays dropped (all none)"}.get(kind, c.label)
        if kind == "preliminary":
            label += ": " + _names(sel)
        try:
            g = gains(engine, f, sel)
        except SelectorError as exc:
            notes.append(f"{c.label} not drawn: {exc}")
            continue
        raw.append((kind, f"{label} ({c.added_states} states)", sel, c.added_states, g))
    chosen = {c.delay: c.approximant for c in selection.choices}
    tag = "selected" if selection.feasible else "best found (infeasible)"
    raw.append(("selected", f"{tag}: {_names(chosen)} ({selection.added_states} states)", chosen,
                selection.added_states, gains(engine, f, selection.selection_map)))
    ref_approx = selection.spec.reference_approximant
    ref = raw[0][4] if ref_approx is None else gains(
        engine, f, {d: ref_approx for d in engine.delays if engine.links_of(d)})
    curves = []
    for kind, label, sel, states, g in raw:
        errors = {}
        for ch, We in ref.items():
            mag = np.abs(We)
            errors[ch] = relative_error(g[ch], We, error_denominator(mag, selection.floor,
                                                                     mag.max()),
                                        selection.metric)
        curves.append(Curve(kind, label, sel, states, g, errors))
    return GainCurves(f, tuple(curves), selection.reference, tuple(notes))


def exhibits(engine, selection: Selection, spectrum: SpectrumReport | None = None, *,
             with_spectrum: bool = True) -> Exhibits:
    """The gain curves and (given, or computed when ``with_spectrum``) the spectrum report.

    A spectrum that cannot be computed on this model is left out, and ``notes`` says why.
    """
    notes: list[str] = []
    curves = gain_curves(engine, selection)
    notes += curves.notes
    if spectrum is None and with_spectrum:
        try:
            spectrum = analyze_spectrum(engine, selection.selection_map, selection.fmax_hz)
        except SelectorError as exc:
            notes.append(f"δ–f plane not drawn: {exc}")
    return Exhibits(engine, selection, curves, spectrum, tuple(notes))
