"""What a design review shows of a selection, computed once: gain curves, spectrum, steps.

:func:`exhibits` gathers, for a :class:`~selector.selection.result.Selection`, the gains on a
plotting grid of the exact model, the paper's comparison sets and the selected set, their
pointwise errors against the reference, the classified spectrum and, when asked, the step
responses (:func:`step_responses`: exact delayed model, selected set, comparison sets).  The
figures (:mod:`selector.output.plots`) and the report (:mod:`selector.output.document`) only
draw and format these.  A selection here is any object with the attributes of a
:class:`~selector.selection.result.Selection` (its set, comparisons, settings): this floor
computes on it and does not import the selection layer.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Mapping

import numpy as np

from . import timedomain
from ..errors import InputError, SelectorError
from ..progress import as_progress
from ..spec import error_denominator, relative_error
from .frequency import gains, resolve_links
from .roots import exact_roots
from .spectrum import SpectrumReport, analyze_spectrum, approximated_eigenvalues
from .timedomain import TimeDomain

__all__ = ["Curve", "GainCurves", "Exhibits", "SchemeSpectrum", "gain_curves", "exhibits",
           "scheme_spectra", "default_grid", "step_responses", "STEP_LABELS"]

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
    selection: object                  # a Selection (module docstring)
    curves: GainCurves
    spectrum: SpectrumReport | None = None
    notes: tuple[str, ...] = ()
    step: TimeDomain | None = None
    schemes: tuple["SchemeSpectrum", ...] = ()


@dataclass(frozen=True, eq=False)
class SchemeSpectrum:
    """The eigenvalues of one compared approximant set (the δ–f plane's comparison points).

    ``kind`` is a curve kind of :data:`KINDS` (``"all none"``: the delays dropped), ``label``
    the legend text with the added states.
    """

    kind: str
    label: str
    eigenvalues: np.ndarray


def default_grid(fmax: float, n: int = 1500) -> np.ndarray:
    """Linear plotting grid on ``(0, fmax]`` Hz (the paper's axes are linear in f)."""
    return np.linspace(fmax / n, fmax, n)


def _names(sel: Mapping) -> str:
    return ", ".join(f"{k}={v}" for k, v in sel.items())


def curve_kind(label: str) -> str:
    """The curve kind of a comparison label (:data:`KINDS`)."""
    return "preliminary" if label.startswith("preliminary") else label


def gain_curves(engine, selection, f_hz=None) -> GainCurves:
    """Gains and pointwise errors of the exact model, the comparison sets and the selected set.

    Examples
    --------
    >>> from selector.model import load_engine
    >>> from selector.selection import select
    >>> engine = load_engine("engines/gas_generator.yaml")
    >>> gc = gain_curves(engine, select(engine))
    >>> [c.kind for c in gc.curves]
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


def exhibits(engine, selection, spectrum: SpectrumReport | None = None, *,
             with_spectrum: bool = True, step: TimeDomain | None = None) -> Exhibits:
    """The gain curves, (given, or computed when ``with_spectrum``) the spectrum report and
    the step responses ``step`` when given (:func:`step_responses`).

    A spectrum that cannot be computed on this model is left out, and ``notes`` says why (the
    step responses keep their own notes, :attr:`TimeDomain.notes`).

    Examples
    --------
    >>> from selector.model import load_engine
    >>> from selector.selection import select
    >>> eng = load_engine("tests/data/chugging.yaml")
    >>> sel = select(eng)                       # the file's settings: fmax 100 Hz, 5 %
    >>> ex = exhibits(eng, sel, with_spectrum=False, step=step_responses(eng, sel))
    >>> [c.kind for c in ex.curves.curves][-1], list(ex.step.channels)
    ('selected', ['W', 'W_mu'])
    """
    notes: list[str] = []
    curves = gain_curves(engine, selection)
    notes += curves.notes
    if spectrum is None and with_spectrum:
        try:
            spectrum = analyze_spectrum(engine, selection.selection_map, selection.fmax_hz)
        except SelectorError as exc:
            notes.append(f"δ–f plane not drawn: {exc}")
    schemes = scheme_spectra(engine, curves) if spectrum is not None else ()
    return Exhibits(engine, selection, curves, spectrum, tuple(notes), step, schemes)


#: The compared sets whose eigenvalues the δ–f plane shows, and their legend names.
SCHEME_NAMES = {"all none": "delays dropped", "all P1,1": "all P1,1", "all T0,1": "all T0,1",
                "preliminary": "preliminary choice"}


def scheme_spectra(engine, curves: GainCurves) -> tuple[SchemeSpectrum, ...]:
    """The eigenvalues of the compared approximant sets of ``curves`` (the delays-dropped
    model, all ``P1,1``, all ``T0,1``, the preliminary choice); sets whose system cannot be
    assembled are left out.

    Examples
    --------
    >>> from selector.model import load_engine
    >>> from selector.selection import select
    >>> eng = load_engine("engines/gas_generator.yaml")
    >>> [s.kind for s in scheme_spectra(eng, gain_curves(eng, select(eng)))]
    ['all none', 'all P1,1', 'all T0,1', 'preliminary']
    """
    out = []
    for c in curves.curves:
        if c.kind not in SCHEME_NAMES:
            continue
        try:
            z = approximated_eigenvalues(engine, dict(c.selection))
        except SelectorError:
            continue
        out.append(SchemeSpectrum(c.kind, f"{SCHEME_NAMES[c.kind]} ({c.added_states} states)",
                                  z))
    return tuple(out)


# --- step responses ------------------------------------------------------------------------------
#: Labels of the step responses of :func:`step_responses`, in drawing order (the curve kinds
#: of the gain figures: ``"all none"`` is the model with the delays dropped).
STEP_LABELS = ("all none", "all P1,1", "all T0,1", "preliminary", "selected")


def step_responses(engine, selection, *, t_end: float | None = None, roots=None,
                   tol: float = 1e-4, n_points: int | None = 1001,
                   comparisons: Mapping[str, Mapping] | None = None,
                   progress=None) -> TimeDomain:
    """Step responses of a selection: the exact delayed model, the selected set and the
    paper's comparison sets, on every channel, with the time-domain errors.

    The exact model (``D x' + B x + sum C_l x_j(l)(t - tau_l) = E u``) is integrated by the
    method of steps with its accuracy checked by step halving
    (:func:`selector.analysis.timedomain.exact_step_response`); the approximated ones are
    simulated by :func:`control.step_response` on the assembled system
    (:func:`selector.analysis.timedomain.approximate_step_response`).  The response of a
    channel is that to a unit step of its input, from rest.

    Parameters
    ----------
    engine : Engine
    selection : Selection or mapping
        A :class:`Selection` (its set and its comparisons: delays dropped, all ``P1,1``, all
        ``T0,1``, the preliminary choice), or a selection map (delay name or ``Link`` ->
        approximant; the comparisons then are the three fixed sets, e.g. the robust set of a
        batch on its nominal engine).
    t_end : float, optional
        End time ``T`` (s).  Default :func:`selector.analysis.timedomain.default_end_time`:
        five time constants ``5/|Re s*|`` of the slowest in-band exact root ``s*`` (the one with
        the smallest ``|Re s|`` and ``|Im s| <= 2 pi fmax``), clamped to
        ``[max(5 tau_max, 5/fmax), max(that, 100/fmax)]``.
    roots : RootSet, optional
        Exact roots already computed (:func:`selector.analysis.roots.exact_roots`).
    tol : float
        Accuracy target of the exact responses (relative to their range).
    n_points : int or None
        Points per returned array (errors are measured on the whole integration grid).
    comparisons : mapping label -> selection map, optional
        Replaces the comparison sets.
    progress : Progress or bool, optional
        Reports the exact roots (for the default end time) and the simulations
        (:mod:`selector.progress`).

    Returns
    -------
    TimeDomain
        Labels ``"selected"`` and those of :data:`STEP_LABELS`; a set that cannot be simulated
        (no explicit ODE, a key the engine does not know) is left out and named in ``notes``.
        An unstable exact model stops where its response leaves the plot range
        (``diverged_at``).

    Examples
    --------
    >>> from selector.model import load_engine
    >>> from selector.selection import select
    >>> from selector.spec import ScoringSpec
    >>> eng = load_engine("tests/data/chugging.yaml")
    >>> sel = select(eng, ScoringSpec.for_engine(eng, fmax=100.0))
    >>> td = step_responses(eng, sel)
    >>> td.end_time.t_end, td.accuracy.converged
    (0.05, True)
    >>> e = td.channels["W"].errors
    >>> bool(e["selected"].max < e["all P1,1"].max < e["all none"].max)
    True
    """
    if hasattr(selection, "fmax_hz"):                # a Selection (not a RobustSelection)
        chosen, fmax = selection.selection_map, selection.fmax_hz
        fixed = {curve_kind(c.label): dict(c.selection) for c in selection.comparisons}
    elif isinstance(selection, Mapping):
        chosen, fmax = dict(selection), engine.defaults.get("fmax")
        fixed = {}
    else:
        raise InputError(f"step responses need a Selection or a selection map, got "
                         f"{type(selection).__name__}")
    if comparisons is not None:
        fixed = dict(comparisons)
    elif not fixed:
        fixed = {k: v for k, v in timedomain.comparison_selections(engine, chosen).items()
                 if k != "selected"}
    sets, notes = {}, []
    for label, sel in [*((k, fixed[k]) for k in STEP_LABELS if k in fixed),
                       *((k, v) for k, v in fixed.items() if k not in STEP_LABELS),
                       ("selected", chosen)]:
        try:
            resolve_links(engine, sel)
        except InputError as exc:
            notes.append(f"approximation '{label}' not simulated: {exc}")
            continue
        sets[label] = sel
    if t_end is None and fmax is None:
        raise InputError(f"engine '{engine.name}': step responses need an end time or fmax")
    progress = as_progress(progress)
    if t_end is None and roots is None:
        roots = exact_roots(engine, float(fmax), progress=progress)
    with progress.task("step responses", total=1, unit="run") as bar:
        td = timedomain.simulate_steps(engine, sets, t_end=t_end, fmax=fmax, tol=tol,
                                       n_points=n_points, roots=roots)
        bar.update()
    if notes:
        td = dataclasses.replace(td, notes=(*notes, *td.notes))
    return td
