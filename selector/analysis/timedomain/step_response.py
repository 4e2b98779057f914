"""Step responses: the exact delayed model against its approximations, and their error.

One concept, the step responses and their error (:class:`TimeDomain`): the approximated
models' responses on the exact model's grid, and the error against it.

The approximated models are ODEs (:func:`selector.analysis.system.assemble`, ``to_ode``); their step
responses come from :func:`control.step_response` on the same uniform grid (exact for a step
input: matrix exponential of the augmented system).

The time-domain error of an approximation on a channel is ``max_t |y_approx - y_exact|``
over the grid on ``[0, T]``, divided by the range ``max y_exact - min y_exact``, with the time
where it is reached.

Examples
--------
>>> from selector.model import load_engine
>>> from selector.analysis.timedomain import comparison_selections, simulate_steps
>>> eng = load_engine("engines/staged_combustion.yaml")
>>> sel = {"tau22r": "P1,1", "tau22": "Pi3,3", "tau26": "T0,1", "taukcr": "none",
...        "taukc": "P1,1"}
>>> td = simulate_steps(eng, comparison_selections(eng, sel))
>>> e = td.channels["W_D"].errors
>>> round(e["selected"].max, 4), e["selected"].at_s, round(e["all P1,1"].max, 4)
(0.0365, 0.12285, 0.1637)
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Mapping, Sequence

import numpy as np

from ...arrays import frozen
from ...errors import InputError, NumericalError
from ...model import Channel, Engine
from ..roots import exact_roots
from ..system import assemble
from .method_of_steps import _ALIGN_RTOL, _columns, commensurate_step, grid_links, integrate, \
    plot_range_time

__all__ = ["Accuracy", "ExactStep", "EndTime", "TimeError", "StepResponse", "TimeDomain",
           "exact_step_response", "default_end_time", "approximate_step_response", "time_error",
           "comparison_selections", "simulate_steps", "shortest_end_time", "longest_end_time",
           "end_time_bounds", "check_end_time", "MAX_STEPS", "STEPS_PER_END_TIME"]

#: Default work cap of one integration (steps).
MAX_STEPS = 200_000

#: The first step is at most the end time over this (:func:`_initial_step`).
STEPS_PER_END_TIME = 500.0


def shortest_end_time(engine: Engine, max_steps: int = MAX_STEPS) -> float:
    """The shortest end time whose first step (``t_end / 500``) is not below the smallest step
    the integrator can take: the longest delay over the work cap (a shorter step would need a
    history of more than ``max_steps`` steps for that delay); 0 for a model without delays.

    Examples
    --------
    >>> from selector.model import load_engine
    >>> e = load_engine("tests/data/chugging.yaml")
    >>> print(f"{shortest_end_time(e) / e.link_tau.max():.4g}")
    0.0025
    """
    taus = engine.link_tau
    return float(STEPS_PER_END_TIME * taus.max() / max_steps) if taus.size else 0.0


def longest_end_time(engine: Engine, max_steps: int = MAX_STEPS) -> float:
    """An end time no run within the work cap goes beyond: ``max_steps`` steps of a quarter of
    the shortest delay (the longest step the integrator takes; one aligned to the delays may
    be shorter); infinite for a model without delays (its steps grow with the end time).

    Examples
    --------
    >>> from selector.model import load_engine
    >>> e = load_engine("tests/data/chugging.yaml")
    >>> print(f"{longest_end_time(e) / e.link_tau.min():.4g}")
    5e+04
    """
    taus = engine.link_tau
    return float(max_steps * taus.min() / 4.0) if taus.size else math.inf


def check_end_time(engine: Engine, t_end: float | None, fmax: float | None = None, *,
                   name: str = "time domain: end time", max_steps: int = MAX_STEPS) -> None:
    """Raise InputError where the step responses cannot run within the work cap: an end time
    ``t_end`` below :func:`shortest_end_time` or beyond :func:`longest_end_time`; none given
    (``t_end`` None), the default's lower bound (:func:`end_time_bounds` of ``fmax``) beyond
    the latter.  ``name`` opens the message (what the caller calls the end time: a flag).

    Examples
    --------
    >>> from selector.model import load_engine
    >>> check_end_time(load_engine("tests/data/chugging.yaml"), 1.0) is None
    True
    """
    longest = longest_end_time(engine, max_steps)
    what = name.rsplit(": ", 1)[-1]                 # "--t-end", "end time": what to give
    if t_end is None:
        lo = end_time_bounds(engine, fmax)[0]
        if lo > longest:
            raise InputError(f"{name}: this engine's step responses need an end time of at "
                             f"least {lo:.3g} s (5 x its longest delay, 5/fmax), beyond the "
                             f"{longest:.3g} s the integrator's work cap reaches (its steps are "
                             "at most a quarter of the shortest delay)")
        return
    shortest = shortest_end_time(engine, max_steps)
    if t_end < shortest:
        raise InputError(f"{name} {t_end:.3g} s is too short for this engine: its first step "
                         f"(1/{STEPS_PER_END_TIME:g} of it) is below the smallest step the "
                         "integrator takes (the longest delay over the work cap); give "
                         f"{what} >= {shortest:.3g} s")
    if t_end > longest:
        raise InputError(f"{name} {t_end:.3g} s is too long for this engine: the integrator's "
                         "steps are at most a quarter of the shortest delay, and the work cap's "
                         f"number of them ends sooner; give {what} <= {longest:.3g} s")


@dataclass(frozen=True)
class Accuracy:
    """How accurate the exact step responses are (step halving, Richardson).

    Attributes
    ----------
    estimate : mapping channel -> float
        Estimated max error of the returned response over ``[0, T]``, relative to its range:
        ``max |y_h - y_2h| / (2^p - 1) / range`` with ``p = 2`` (the scheme's order), or the
        observed order clipped to ``[1, 2]`` once three runs exist; NaN when only one run
        fitted the cap.
    tolerance : float
        Requested bound on ``estimate``.
    converged : bool
        Every estimate is at most ``tolerance``.
    h : float
        Step of the returned run (s).
    steps : int
        Steps of the returned run.
    runs : tuple of (float, float)
        ``(h, max estimate)`` of every run (the first has no estimate: NaN).
    observed_order : float or None
        ``log2`` of the ratio of successive differences (needs three runs); 2 expected.
    aligned : bool
        The delays are integer multiples of ``h``.
    message : str
        What limited the result (tolerance met, work cap hit, a jump through a delay off the
        grid ...).
    off_grid : tuple of str
        Delays read from the history by interpolation (not multiples of ``h``).
    """

    estimate: Mapping[str, float]
    tolerance: float
    converged: bool
    h: float
    steps: int
    runs: tuple[tuple[float, float], ...]
    observed_order: float | None
    aligned: bool
    message: str
    off_grid: tuple[str, ...] = ()

    def to_dict(self) -> dict:
        return {"estimate": {k: _num(v) for k, v in self.estimate.items()},
                "tolerance": self.tolerance, "converged": self.converged, "h_s": self.h,
                "steps": self.steps,
                "runs": [{"h_s": h, "estimate": _num(e)} for h, e in self.runs],
                "observed_order": _num(self.observed_order), "aligned": self.aligned,
                "off_grid": list(self.off_grid), "message": self.message}


@dataclass(frozen=True, eq=False)
class ExactStep:
    """Exact step responses of some channels with their accuracy.

    Attributes
    ----------
    t : ndarray
        Uniform grid of the finest run.
    responses : mapping channel -> ndarray
    accuracy : Accuracy
    diverged_at : float or None
        See :attr:`Trajectory.diverged_at`; then ``t`` ends there.
    """

    t: np.ndarray
    responses: Mapping[str, np.ndarray]
    accuracy: Accuracy
    diverged_at: float | None = None

    def __post_init__(self):
        object.__setattr__(self, "t", frozen(self.t))
        object.__setattr__(self, "responses", {k: frozen(v) for k, v in self.responses.items()})

    @property
    def diverged(self) -> bool:
        return self.diverged_at is not None


@dataclass(frozen=True)
class EndTime:
    """The end time ``T`` of the step responses and why.

    Attributes
    ----------
    t_end : float
        Seconds.
    basis : str
        One line: the root it came from and any clamping, or "given".
    root : complex or None
        The slowest in-band exact root used.
    """

    t_end: float
    basis: str
    root: complex | None = None


@dataclass(frozen=True)
class TimeError:
    """Time-domain error of one approximation on one channel.

    ``max`` is ``max_t |y_approx - y_exact| / (max y_exact - min y_exact)`` over the grid,
    reached at ``at_s`` seconds.
    """

    max: float
    at_s: float


@dataclass(frozen=True, eq=False)
class StepResponse:
    """Step responses of one channel: exact and approximated, on the same output points.

    Attributes
    ----------
    channel, output, input : str
    t : ndarray
        Output points (s), a subsample of the integration grid.
    exact : ndarray
    approximations : mapping label -> ndarray
        ``"selected"`` and comparison schemes (``"all none"``, ``"all P1,1"`` ...).
    errors : mapping label -> TimeError
        Measured on the full integration grid (not only on ``t``).
    accuracy : float
        Estimated relative error of ``exact`` (see :class:`Accuracy`).
    diverged : bool
        The exact response left the plot range and the run stopped at ``t[-1]``.
    """

    channel: str
    output: str
    input: str
    t: np.ndarray
    exact: np.ndarray
    approximations: Mapping[str, np.ndarray]
    errors: Mapping[str, TimeError]
    accuracy: float
    diverged: bool

    def __post_init__(self):
        object.__setattr__(self, "t", frozen(self.t))
        object.__setattr__(self, "exact", frozen(self.exact))
        object.__setattr__(self, "approximations",
                           {k: frozen(v) for k, v in self.approximations.items()})
        object.__setattr__(self, "errors", dict(self.errors))

    def to_dict(self) -> dict:
        """``{"output", "input", "t", "exact", "selected", "comparisons": {label: [...]},
        "errors": {label: {"max", "at_s"}}, "accuracy", "diverged"}`` (JSON-ready)."""
        out = {"output": self.output, "input": self.input, "t": _list(self.t),
               "exact": _list(self.exact)}
        if "selected" in self.approximations:
            out["selected"] = _list(self.approximations["selected"])
        out["comparisons"] = {k: _list(v) for k, v in self.approximations.items()
                              if k != "selected"}
        out["errors"] = {k: {"max": _num(e.max), "at_s": _num(e.at_s)}
                         for k, e in self.errors.items()}
        out["accuracy"] = _num(self.accuracy)
        out["diverged"] = self.diverged
        return out


@dataclass(frozen=True, eq=False)
class TimeDomain:
    """Step responses of every channel of an engine, exact and approximated.

    Attributes
    ----------
    engine : str
    end_time : EndTime
    channels : mapping channel -> StepResponse
    accuracy : Accuracy
        Of the exact simulation (all channels).
    stable : bool or None
        Exact stability from :func:`selector.analysis.roots.exact_roots` when it was computed
        (None: not computed, or NOT DECIDED).
    diverged_at : float or None
        The exact response left the plot range there (the run stopped).
    notes : tuple of str
        Approximations that could not be simulated and why, the work cap, divergence.
    """

    engine: str
    end_time: EndTime
    channels: Mapping[str, StepResponse]
    accuracy: Accuracy
    stable: bool | None = None
    diverged_at: float | None = None
    notes: tuple[str, ...] = field(default_factory=tuple)
    verdict: str | None = None      # the exact verdict with its evidence, when computed

    def __post_init__(self):
        object.__setattr__(self, "channels", dict(self.channels))
        object.__setattr__(self, "notes", tuple(self.notes))

    @property
    def diverged(self) -> bool:
        return self.diverged_at is not None

    def to_dict(self) -> dict:
        """The ``time_domain`` JSON block: settings, accuracy and, per channel, the arrays."""
        return {"end_time_s": self.end_time.t_end, "end_time_basis": self.end_time.basis,
                "stable": self.stable, "verdict": self.verdict, "diverged": self.diverged,
                "diverged_at_s": _num(self.diverged_at), "accuracy": self.accuracy.to_dict(),
                "channels": {k: v.to_dict() for k, v in self.channels.items()},
                "notes": list(self.notes)}


def _num(x):
    if x is None:
        return None
    x = float(x)
    return x if math.isfinite(x) else None


def _list(a) -> list:
    return [_num(v) for v in np.asarray(a, dtype=float).ravel()]


# --------------------------------------------------------------------------------------------
# step-size control
# --------------------------------------------------------------------------------------------
def _channels(engine: Engine, channels) -> list[Channel]:
    if channels is None:
        if not engine.channels:
            raise InputError(f"engine '{engine.name}' has no channels: name output/input "
                             "pairs for the step responses")
        return list(engine.channels.values())
    if isinstance(channels, (str, Channel)):
        channels = [channels]
    out = []
    for c in channels:
        if isinstance(c, Channel):
            out.append(c)
        elif c in engine.channels:
            out.append(engine.channels[c])
        else:
            known = ", ".join(engine.channels) or "none"
            raise InputError(f"engine '{engine.name}' has no channel '{c}' (channels: {known})")
    for c in out:
        _columns(engine, [c.input], [c.output])
    return out


def _aligned_step(taus, target: float, t_end: float, max_steps: int) -> float | None:
    """An integer fraction of the delays' common divisor near ``target`` (or the divisor when it
    is smaller), if a halved run at it fits ``max_steps``; ``None`` otherwise."""
    if not len(taus):
        return target
    h0 = commensurate_step(taus)
    if h0 is None:
        return None
    h = h0 / math.ceil(h0 / target * (1 - 1e-12)) if h0 > target else h0
    return h if 2 * t_end / h <= max_steps else None


def _initial_step(engine: Engine, ins, t_end: float, max_steps: int) -> float:
    """``min(tau_min/4, T/500)``, made an integer fraction of the delays' common divisor: of all
    delays if that fits the work cap, else of those that must be on the grid (:func:`grid_links`)."""
    taus = engine.link_tau
    target = t_end / STEPS_PER_END_TIME
    if taus.size:
        target = min(target, taus.min() / 4.0)
    h = _aligned_step(taus, target, t_end, max_steps)
    if h is None:
        h = _aligned_step(taus[grid_links(engine, ins)], target, t_end, max_steps)
    return target if h is None else h


def _off_grid(engine: Engine, h: float) -> np.ndarray:
    m = engine.link_tau / h
    return np.abs(m - np.rint(m)) > _ALIGN_RTOL * np.maximum(m, 1.0)


def exact_step_response(engine: Engine, channels, t_end: float, *, tol: float = 1e-4,
                        h: float | None = None, max_steps: int = MAX_STEPS,
                        diverge_factor: float | None = 10.0) -> ExactStep:
    """Exact step responses with the step chosen by halving until the error estimate meets ``tol``.

    Runs :func:`integrate` at ``h, h/2, h/4 ...``; after each halving the error of the finer run
    is estimated as ``max_t |y_h - y_{2h}| / (2^p - 1)`` on the common grid points (Richardson;
    ``p = 2``, or the observed order clipped to ``[1, 2]`` from the third run on), relative to
    the channel's range.  Stops when every channel is within ``tol`` -- with a delay off the
    grid only after three runs, since the order is then observed, not proven -- or before a
    run would exceed ``max_steps`` steps (then ``accuracy.converged`` is False and the message
    says the cap was hit).

    Parameters
    ----------
    engine : Engine
    channels : sequence of str or Channel, or None
        None: all channels of the engine.
    t_end : float
        End time (s); see :func:`default_end_time`.
    tol : float
        Relative error target.
    h : float, optional
        First step.  Default ``min(tau_min/4, T/500)``, made an integer fraction of the delays'
        common divisor (:func:`commensurate_step`) when there is one whose halved run fits
        ``max_steps`` -- or that divisor itself when it is smaller -- so that no delay needs
        interpolation; failing that, of the divisor of the delays that must be on the grid
        (:func:`grid_links`: they carry jumps or kinks, see there).  When
        such a delay is off the grid of the final run, ``accuracy.converged`` is False and the
        message says why.
    max_steps : int
        Work cap: steps of the finest run.
    diverge_factor : float or None
        See :func:`integrate`; the first run decides where an unstable response is cut, the
        finer runs end there too.

    Returns
    -------
    ExactStep

    Examples
    --------
    >>> from selector.model import load_engine
    >>> eng = load_engine("tests/data/chugging.yaml")
    >>> ex = exact_step_response(eng, ["W"], t_end=0.05, tol=1e-5)
    >>> ex.accuracy.converged, ex.accuracy.aligned
    (True, True)
    >>> bool(abs(ex.responses["W"][-1] - 1 / 1.8) < 1e-4)   # static gain 1/(1 + a), a = 0.8
    True
    """
    chans = _channels(engine, channels)
    t_end = float(t_end)
    if not (math.isfinite(t_end) and t_end > 0):
        raise InputError(f"time domain: end time must be a positive number of seconds, "
                         f"got {t_end!r}")
    if h is None:
        check_end_time(engine, t_end, max_steps=max_steps)
    if not (math.isfinite(tol) and tol > 0):
        raise InputError(f"time domain: tolerance must be positive, got {tol!r}")
    ins = list(dict.fromkeys(c.input for c in chans))
    outs = list(dict.fromkeys(c.output for c in chans))
    pick = [(outs.index(c.output), ins.index(c.input)) for c in chans]
    h = _initial_step(engine, ins, t_end, max_steps) if h is None else float(h)
    if t_end / h > max_steps:
        raise InputError(f"time domain: end time {t_end:.3g} s needs {t_end / h:.3g} steps of "
                         f"{h:.3g} s (at most a quarter of the shortest delay), over the work "
                         f"cap of {max_steps:,} steps; the end time must be at most "
                         f"{max_steps * h:.3g} s")
    watch = np.zeros((len(outs), len(ins)), bool)
    watch[tuple(np.array(pick).T)] = True
    prev = first = integrate(engine, h, t_end, ins, outs, diverge_factor=diverge_factor,
                             watch=watch)
    t_run = prev.t[-1]
    runs = [(prev.h, float("nan"))]
    diffs: list[np.ndarray] = []
    est = np.full(len(chans), np.nan)
    order = None
    message = ""
    while True:
        h2 = prev.h / 2
        if t_run / h2 > max_steps * (1 + 1e-12):
            message = (f"work cap hit: halving to h = {h2:.3g} s needs "
                       f"{int(math.ceil(t_run / h2))} steps > max_steps = {max_steps}")
            break
        fine = integrate(engine, h2, t_run, ins, outs)
        yf = np.stack([fine.y[:, i, k] for i, k in pick], axis=1)
        yc = np.stack([prev.y[:, i, k] for i, k in pick], axis=1)
        m = min(yc.shape[0], (yf.shape[0] + 1) // 2)
        rng = np.ptp(yf, axis=0)
        diffs.append(np.abs(yf[: 2 * m - 1: 2] - yc[:m]).max(axis=0) / np.where(rng > 0, rng, 1))
        # error of the finer run ~ d / (2^p - 1): p = 2 in theory; the observed order (clipped
        # to [1, 2]) once there are two differences, so that a first-order stretch (a jump off
        # the grid) is not under-estimated
        p = 2.0
        if len(diffs) >= 2 and diffs[-1].max() > 0 and diffs[-2].max() > 0:
            order = float(np.log2(diffs[-2].max() / diffs[-1].max()))
            p = min(max(order, 1.0), 2.0)
        est = diffs[-1] / (2.0 ** p - 1.0)
        runs.append((fine.h, float(est.max())))
        prev = fine
        # off-grid delays: no proven order, so at least two differences (an observed order)
        if np.all(est <= tol) and (fine.aligned or len(diffs) >= 2):
            message = f"tolerance {tol:g} met at h = {fine.h:.3g} s"
            break
    converged = bool(np.all(est <= tol))
    off = _off_grid(engine, prev.h)
    off_names = tuple(dict.fromkeys(l.delay for l, o in zip(engine.links, off) if o))
    critical = off & grid_links(engine, ins)
    if critical.any():
        converged = False
        names = ", ".join(dict.fromkeys(l.delay for l, j in zip(engine.links, critical) if j))
        message = (f"a jump or kink reaches an equation through delay(s) {names} off the step "
                   f"grid: the error there has no clean order, the estimate is not reliable "
                   f"(give delays with a common divisor); {message}")
    elif off_names:
        message += f"; delay(s) {', '.join(off_names)} read by interpolation"
    acc = Accuracy({c.name: float(e) for c, e in zip(chans, est)}, float(tol), converged,
                   prev.h, prev.steps, tuple(runs), order, not off.any(), message, off_names)
    resp = {c.name: prev.y[:, i, k] for c, (i, k) in zip(chans, pick)}
    return ExactStep(prev.t, resp, acc, first.diverged_at)


# --------------------------------------------------------------------------------------------
# end time
# --------------------------------------------------------------------------------------------
def end_time_bounds(engine: Engine, fmax: float) -> tuple[float, float]:
    """``(lo, hi)`` of :func:`default_end_time`: ``lo = max(5 tau_max, 5/fmax)``, ``hi =
    max(lo, 100/fmax)`` (before the work cap, :func:`longest_end_time`).

    Examples
    --------
    >>> from selector.model import load_engine
    >>> [round(t, 3) for t in end_time_bounds(load_engine("engines/staged_combustion.yaml"), 50)]
    [0.16, 2.0]
    """
    taus = engine.link_tau
    lo = float(max(5.0 * (taus.max() if taus.size else 0.0), 5.0 / fmax))
    return lo, max(lo, 100.0 / fmax)


def default_end_time(engine: Engine, fmax: float, roots=None, *, time_constants: float = 5.0
                     ) -> EndTime:
    """End time ``T`` of the step responses from the slowest in-band exact root.

    ``T = time_constants / |Re s*|`` where ``s*`` is the root with the smallest ``|Re s|``
    among the exact roots with ``|Im s| <= 2 pi fmax`` (:func:`selector.analysis.roots.exact_roots`;
    all roots found when none is in band), clamped to ``[lo, hi]`` with
    ``lo = max(5 tau_max, 5/fmax)`` (the delays and the band's slowest period are seen) and
    ``hi = max(lo, 100/fmax)`` (a nearly undamped or growing mode does not make ``T`` endless),
    ``hi`` at most the work cap's reach (:func:`longest_end_time`; ``lo`` beyond it: an
    InputError).  With five time constants a stable response has settled to ``e^-5 < 1 %`` of
    its transient.

    Parameters
    ----------
    engine : Engine
    fmax : float
        Band top (Hz).
    roots : RootSet, optional
        Precomputed :func:`selector.analysis.roots.exact_roots` result.
    time_constants : float

    Returns
    -------
    EndTime

    Examples
    --------
    >>> from selector.model import load_engine
    >>> et = default_end_time(load_engine("engines/staged_combustion.yaml"), 50.0)
    >>> round(et.t_end, 3), round(et.root.real, 2)           # the real root -17.55 1/s
    (0.285, -17.55)
    """

    if not (fmax is not None and math.isfinite(fmax) and fmax > 0):
        raise InputError(f"time domain: fmax must be a positive number of Hz, got {fmax!r}")
    check_end_time(engine, None, fmax, name="time domain")
    lo, hi = end_time_bounds(engine, fmax)
    hi = min(hi, longest_end_time(engine))
    if roots is None:
        roots = exact_roots(engine, fmax)
    r = np.asarray(roots.roots)
    band = r[np.abs(r.imag) <= 2 * np.pi * fmax * (1 + 1e-12)]
    r = band if band.size else r
    if r.size == 0:
        return EndTime(lo, "no exact root in the searched box: lower bound max(5 tau_max, "
                           f"5/fmax) = {lo:.4g} s")
    s = complex(r[np.argmin(np.abs(r.real))])
    where = "in-band" if band.size else "(none in band) nearest-axis"
    raw = time_constants / abs(s.real) if s.real != 0 else math.inf
    T = min(max(raw, lo), hi)
    basis = (f"{time_constants:g} time constants of the slowest {where} exact root "
             f"s = {s.real:.4g}{s.imag:+.4g}j 1/s")
    if T != raw:
        basis += f", clamped to [{lo:.4g}, {hi:.4g}] s"
    return EndTime(float(T), basis, s)


# --------------------------------------------------------------------------------------------
# approximations and errors
# --------------------------------------------------------------------------------------------
def approximate_step_response(system, t, channels: Sequence[Channel]) -> dict[str, np.ndarray]:
    """Step responses of an approximated (delay-free) system by :func:`control.step_response`.

    Parameters
    ----------
    system : DescriptorSystem, ExplicitSystem or control.StateSpace
        A descriptor system is made explicit by ``to_ode()`` (index one), as its
        ``to_control()`` does.
    t : array_like
        Uniform grid starting at 0 (s).
    channels : sequence of Channel
        Their outputs and inputs must be signals of ``system``.

    Returns
    -------
    dict channel name -> ndarray shaped like ``t``

    Raises
    ------
    NumericalError
        The descriptor system has no explicit ODE (index > 1).

    Examples
    --------
    >>> from selector.model import load_engine
    >>> from selector.analysis.system import assemble
    >>> eng = load_engine("tests/data/chugging.yaml")
    >>> sys = assemble(eng, {"tau": "P1,1"})
    >>> y = approximate_step_response(sys, np.linspace(0, 0.05, 501), [eng.channels["W"]])
    >>> bool(abs(y["W"][-1] - 1 / 1.8) < 1e-3)
    True
    """
    import control

    ss = system
    if not isinstance(ss, control.StateSpace):
        # to_ode + control.ss rather than to_control(): python-control rejects system names
        # with a '.' (an engine called "v1.2"), and the name plays no part here
        ode = system.to_ode() if hasattr(system, "to_ode") else system
        A, B, C, D = ode
        ss = control.ss(A, B, C, D, inputs=list(ode.input_names), outputs=list(ode.output_names))
    t = np.asarray(t, dtype=float)
    out = {}
    for k in dict.fromkeys(ss.input_labels.index(c.input) for c in channels):
        resp = control.step_response(ss, timepts=t, input_indices=k, squeeze=False)
        y = np.asarray(resp.outputs)              # (n_outputs, 1, n_t)
        for c in channels:
            if ss.input_labels.index(c.input) == k:
                out[c.name] = y[ss.output_labels.index(c.output), 0]
    return out


def time_error(t, exact, approx) -> TimeError:
    """``max |approx - exact| / (max exact - min exact)`` over the samples, and where.

    A zero range (the exact response is constant) gives the absolute error (``inf`` never
    hides a difference: 0 when they agree).

    Examples
    --------
    >>> t = np.linspace(0, 1, 11)
    >>> e = time_error(t, t, t + 0.1 * (t == 0.5))
    >>> round(e.max, 12), e.at_s
    (0.1, 0.5)
    """
    t, e, a = (np.asarray(v, dtype=float) for v in (t, exact, approx))
    d = np.abs(a - e)
    if not np.all(np.isfinite(d)):
        i = int(np.argmax(~np.isfinite(d)))
        return TimeError(float("inf"), float(t[i]))
    i = int(np.argmax(d))
    rng = float(np.ptp(e))
    return TimeError(float(d[i] / rng) if rng > 0 else float(d[i]), float(t[i]))


def comparison_selections(engine: Engine, selection: Mapping) -> dict[str, Mapping]:
    """The selected set and the fixed comparison schemes of the search, as selection maps.

    ``{"selected": selection, "all none": ..., "all P1,1": ..., "all T0,1": ...}`` (the labels
    of :class:`selector.selection.Comparison`), over the delays that have links.

    Examples
    --------
    >>> from selector.model import load_engine
    >>> eng = load_engine("tests/data/chugging.yaml")
    >>> comparison_selections(eng, {"tau": "P2,2"})["all T0,1"]
    {'tau': 'T0,1'}
    """
    delays = [d for d in engine.delays if engine.links_of(d)]
    out = {"selected": dict(selection)}
    for label, name in (("all none", "none"), ("all P1,1", "P1,1"), ("all T0,1", "T0,1")):
        out[label] = {d: name for d in delays}
    return out


def _subsample(n_t: int, n_points: int) -> np.ndarray:
    if n_points is None or n_t <= n_points:
        return np.arange(n_t)
    stride = int(math.ceil((n_t - 1) / max(n_points - 1, 1)))
    idx = np.arange(0, n_t, stride)
    return idx if idx[-1] == n_t - 1 else np.r_[idx, n_t - 1]


def simulate_steps(engine: Engine, approximations: Mapping[str, object], channels=None, *,
                   t_end: float | None = None, fmax: float | None = None, tol: float = 1e-4,
                   max_steps: int = 200_000, n_points: int | None = 1001, roots=None,
                   diverge_factor: float = 10.0) -> TimeDomain:
    """Step responses of every channel, exact and of each given approximation, and the
    time-domain errors (the kernel of :func:`selector.analysis.exhibits.step_responses`,
    which takes a selection and its comparison sets).

    Parameters
    ----------
    engine : Engine
    approximations : mapping label -> selection map or DescriptorSystem
        E.g. :func:`comparison_selections`; a selection map is assembled with
        :func:`selector.analysis.system.assemble` (outputs: the channels' outputs).
    channels : sequence of str or Channel, optional
        Default every channel of the engine.
    t_end : float, optional
        End time (s); default :func:`default_end_time` (needs ``fmax``).
    fmax : float, optional
        Band top (Hz), default the engine file's ``selection: fmax``.
    tol, max_steps :
        Accuracy of the exact response, see :func:`exact_step_response`.
    n_points : int or None
        Output points per array (a subsample of the grid; None: all).  Errors are measured on
        the whole grid.
    roots : RootSet, optional
        Exact roots (for ``t_end`` and ``stable``); computed when ``t_end`` is not given.
    diverge_factor : float
        Plot range for unstable models, see :func:`integrate`: the exact run stops when a
        channel's response exceeds ``diverge_factor`` times the larger of ``|W(0)|`` and its
        peak up to :func:`plot_range_time`; ``diverged`` is then set.

    Returns
    -------
    TimeDomain
        An approximation that cannot be simulated (no explicit ODE) is left out of the
        channels' arrays and named in ``notes``.

    Examples
    --------
    >>> from selector.model import load_engine
    >>> eng = load_engine("tests/data/chugging.yaml")
    >>> td = simulate_steps(eng, comparison_selections(eng, {"tau": "P2,2"}), ["W"])
    >>> td.end_time.t_end, td.accuracy.converged
    (0.05, True)
    >>> e = td.channels["W"].errors
    >>> bool(e["selected"].max < e["all P1,1"].max < e["all none"].max)
    True
    """

    chans = _channels(engine, channels)
    if fmax is None:
        fmax = engine.defaults.get("fmax")
    stable = verdict = None
    if t_end is None:
        if fmax is None:
            raise InputError(f"engine '{engine.name}': no end time and no fmax to derive it")
        if roots is None:
            roots = exact_roots(engine, float(fmax))
        end = default_end_time(engine, float(fmax), roots)
    else:
        end = EndTime(float(t_end), "given")
    if roots is not None:
        stable = roots.stable            # None: not decided
        if roots.stability is not None:
            verdict = roots.stability.describe()
    ex = exact_step_response(engine, chans, end.t_end, tol=tol, max_steps=max_steps,
                             diverge_factor=diverge_factor)
    notes = []
    if not ex.accuracy.converged:
        notes.append(f"exact response: {ex.accuracy.message}")
    if ex.diverged:
        notes.append(f"exact response left the plot range ({diverge_factor:g} x max(|W(0)|, "
                     f"peak up to {plot_range_time(engine, end.t_end):.3g} s)) at "
                     f"t = {ex.diverged_at:.4g} s: it diverges")
    outs = list(dict.fromkeys(c.output for c in chans))
    approx: dict[str, dict[str, np.ndarray]] = {}
    for label, sel in approximations.items():
        try:
            system = sel if hasattr(sel, "to_control") else assemble(engine, sel, outs)
            approx[label] = approximate_step_response(system, ex.t, chans)
        except NumericalError as exc:
            notes.append(f"approximation '{label}' not simulated: {exc}")
    keep = _subsample(ex.t.size, n_points)
    out = {}
    for c in chans:
        y = ex.responses[c.name]
        errs = {k: time_error(ex.t, y, v[c.name]) for k, v in approx.items()}
        out[c.name] = StepResponse(c.name, c.output, c.input, ex.t[keep], y[keep],
                                   {k: v[c.name][keep] for k, v in approx.items()}, errs,
                                   ex.accuracy.estimate[c.name], ex.diverged)
    return TimeDomain(engine.name, end, out, ex.accuracy, stable, ex.diverged_at, tuple(notes),
                      verdict)
