"""What a selection is scored by: the :class:`ScoringSpec`, its candidate :class:`Families`, and
the error metric.

One concept, the scoring settings (:class:`ScoringSpec`): every setting, its check and its
reading, and the error metric they define.

The scoring settings -- band top ``fmax``, ``tolerance``, ``metric``, ``floor``,
``reference``, ``max_order``, ``families``, ``per_link`` -- are declared here once.  Every
source of settings (an engine file's ``selection:`` block, a sweep file's ``settings:``, a lock
file, keyword arguments from Python, command-line flags) goes through :func:`check_settings`,
and :meth:`ScoringSpec.for_engine` lays given settings over the engine file's defaults once.
Errors are :class:`~selector.errors.SettingError` naming the file, block and field.

The error of an approximated gain ``W_a`` against the reference ``W_e`` at one frequency
(paper §4; issue 4):

* ``modulus`` (the paper's): ``| |W_a| - |W_e| | / d``,
* ``complex``: ``|W_a - W_e| / d``,

with ``d = max(|W_e|, floor * max_f |W_e|)`` per channel (:func:`error_denominator`,
:func:`relative_error`).
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field, replace
from typing import Mapping

import numpy as np

from .approximants import MAX_ORDER, approximant, families as FAMILY_NAMES, parse as parse_name
from .errors import InputError, SettingError, show_value

__all__ = ["ScoringSpec", "Families", "ModesTolerance", "StepTolerance", "check_settings",
           "SETTINGS",
           "RECORD_KEYS", "METRICS",
           "B_FRACTIONS", "MODES_MAX_DECREMENT", "relative_error", "error_denominator",
           "reference_approximant", "percent", "percent_text"]

#: Error metrics (module docstring).
METRICS = ("modulus", "complex")

#: The scoring settings, in the order they are recorded.
SETTINGS = ("fmax", "tolerance", "metric", "floor", "reference", "max_order", "families",
            "per_link", "modes", "step", "stability")

#: The settings' keys in records (JSON, lock files): ``fmax`` is written ``fmax_hz``.
RECORD_KEYS = tuple("fmax_hz" if k == "fmax" else k for k in SETTINGS)

#: Default cap on the decrement of the exact roots the modes criterion asks for: the lightly
#: damped modes decide stability, heavily damped delay-born roots do not (``delta = 3`` is an
#: amplitude ratio e^-3 = 0.05 per period).
MODES_MAX_DECREMENT = 3.0

#: Default fractions of a delay's band ``x_max = 2 pi fmax tau`` its ``Bm,n`` candidates are
#: fitted on (``+B``).  ``+B@0.5/0.75/1`` asks for narrower bands too: the engine's sensitivity
#: to a delay may concentrate below its resonances, and the search scores every fit on the
#: ENGINE metric, so more fits can only lower (never raise) the minimal state count -- at the
#: price of more combinations per level.
B_FRACTIONS = (1.0,)

_TOKENS = re.compile(r"[\s;]+|,(?![^()]*\))")      # blanks, ';' or ',' outside parentheses


# --- the metric --------------------------------------------------------------------------------
def error_denominator(magnitude, floor: float, peak) -> np.ndarray:
    """``d = max(|W_e|, floor * peak)`` (``peak = max_f |W_e|`` per channel, last axis).

    Examples
    --------
    >>> error_denominator([0.001, 1.0], 0.01, 1.0)
    array([0.01, 1.  ])
    """
    return np.maximum(np.asarray(magnitude, float), floor * np.asarray(peak, float))


def relative_error(Wa, We, denominator, metric: str = "modulus") -> np.ndarray:
    """Pointwise gain error of ``Wa`` against ``We`` (module docstring); non-finite -> ``inf``.

    Examples
    --------
    >>> float(relative_error(1.1j, 1.0, 1.0, "modulus")), float(relative_error(1.0j, 1.0, 1.0, "complex"))
    ... # doctest: +ELLIPSIS
    (0.100..., 1.414...)
    """
    Wa, We = np.asarray(Wa), np.asarray(We)
    with np.errstate(invalid="ignore", over="ignore"):
        if metric == "modulus":
            e = np.abs(np.abs(Wa) - np.abs(We)) / denominator
        else:
            e = np.abs(Wa - We) / denominator
    return np.where(np.isfinite(e), e, np.inf)


def reference_approximant(reference: str):
    """The approximant every link is replaced by in the reference model: None for ``"exact"``,
    ``PN,N`` for ``"pade:N"`` (the paper's high-order reference).

    Examples
    --------
    >>> reference_approximant("pade:4").name
    'P4,4'
    """
    text = _reference(reference, "reference")
    return None if text == "exact" else approximant(f"P{text[5:]},{text[5:]}")


# --- candidate families ------------------------------------------------------------------------
@dataclass(frozen=True)
class Families:
    """The candidate families of a search.

    Attributes
    ----------
    closed : tuple of str or None
        Closed-form families (:data:`selector.approximants.families`: ``none, T0, P, Tn, Pi0,
        Pin, R(T0,1), R(T0,2), R(P1,1)``); None for all of them.  ``none`` (dropping a delay) is
        always a candidate.
    band_fractions : tuple of float
        ``Bm,n`` band-optimal fits per delay on these fractions of its band ``2 pi fmax tau``;
        empty: none.
    weighted : bool
        ``Bwm,n`` fits weighted by the engine's sensitivity to the delay.

    The spelling (what a user writes, and what results and lock files record): names separated
    by blanks, commas or semicolons (``R(T0,1)`` stays whole); ``B`` / ``+B`` /
    ``B@0.5/0.75/1`` ask for band-optimal fits, ``Bw`` / ``+Bw`` for weighted ones; without
    closed-form names, a ``+`` keeps all closed-form families and no ``+`` keeps only
    ``none``.  ``"+B"`` = all + B, ``"B"`` = none + B, ``"P,+B"`` = ``"P B"`` = P + B.

    Examples
    --------
    >>> Families.parse("P,+B@0.5/1")
    Families(closed=('P',), band_fractions=(0.5, 1.0), weighted=False)
    >>> Families.parse("+Bw").spelling()
    ('+Bw',)
    """

    closed: tuple[str, ...] | None = None
    band_fractions: tuple[float, ...] = ()
    weighted: bool = False

    @classmethod
    def parse(cls, value, *, file: str | None = None, block: str | None = None) -> "Families":
        """Families from their spelling (a string or a sequence of strings; None = default)."""
        if value is None:
            return cls()
        if isinstance(value, cls):
            return value
        if isinstance(value, str):
            value = [value]
        if not isinstance(value, (list, tuple)) or not all(isinstance(v, str) for v in value):
            raise SettingError("families", f"must be family names (text), got {show_value(value)}",
                               file=file, block=block)
        toks = [t for v in value for t in _TOKENS.split(v) if t]
        if not toks:                       # "" or ",,,": not the default said another way
            given = value[0] if len(value) == 1 else value
            raise SettingError("families", f"no family named in {show_value(given)}; valid: "
                               + ", ".join(FAMILY_NAMES) + ", B, Bw (or leave it out: every "
                               "closed-form family)", file=file, block=block)
        weighted = [t for t in toks if re.fullmatch(r"\+?Bw", t, flags=re.IGNORECASE)]
        band = [t for t in toks if t not in weighted
                and re.fullmatch(r"\+?B(@.*)?", t, flags=re.IGNORECASE)]
        rest = [t.lstrip("+") for t in toks if t not in weighted and t not in band]
        fractions: set[float] = set()
        for t in band:
            spec = t.partition("@")[2]
            if not spec:
                fractions.update(B_FRACTIONS)
                continue
            try:
                fr = [float(v) for v in re.split(r"[/:]", spec)]
            except ValueError:
                fr = [math.nan]
            if not all(0 < f <= 1 for f in fr):
                raise SettingError("families", f"{t}: band fractions after '@' must be numbers in "
                                   "(0, 1] separated by '/', e.g. B@0.5/0.75/1",
                                   file=file, block=block)
            fractions.update(fr)
        closed = None
        if rest:
            lookup = {f.upper(): f for f in FAMILY_NAMES}
            bad = [t for t in rest if t.upper().replace("Π", "PI") not in lookup]
            if bad:
                raise SettingError("families", f"unknown family {show_value(bad[0])}; valid: "
                                   + ", ".join(FAMILY_NAMES) + ", B, Bw", file=file, block=block)
            closed = tuple(dict.fromkeys(lookup[t.upper().replace("Π", "PI")] for t in rest))
        elif band or weighted:
            closed = None if any(t.startswith("+") for t in band + weighted) else ("none",)
        return cls(closed, tuple(sorted(fractions)), bool(weighted))

    def spelling(self) -> tuple[str, ...] | None:
        """The canonical spelling (inverse of :meth:`parse`); None for the default (all
        closed-form families, no fits)."""
        if self.closed is None and not self.band_fractions and not self.weighted:
            return None
        out = tuple(self.closed or ())
        if self.band_fractions:
            out += ("+B" if self.band_fractions == B_FRACTIONS else
                    "+B@" + "/".join(f"{f:g}" for f in self.band_fractions),)
        return out + (("+Bw",) if self.weighted else ())


# --- the modes criterion -----------------------------------------------------------------------
@dataclass(frozen=True)
class ModesTolerance:
    """The second acceptance criterion: the approximated model gets the modes right.

    Every exact root in the band with decrement up to ``max_decrement`` must be matched by a
    physical eigenvalue within ``frequency`` (relative) in frequency and ``decrement``
    (absolute) in decrement, and the stability verdicts must agree
    (:func:`selector.analysis.modes.modes_verdict`).

    Examples
    --------
    >>> ModesTolerance.parse("0.05,0.2")
    ModesTolerance(frequency=0.05, decrement=0.2, max_decrement=3.0)
    """

    frequency: float
    decrement: float
    max_decrement: float = MODES_MAX_DECREMENT

    @classmethod
    def parse(cls, value, *, file=None, block=None) -> "ModesTolerance":
        """From ``"DF,DD"``, ``[DF, DD]``, ``[DF, DD, MAX]`` or a mapping of the fields."""
        bad = lambda why: SettingError("modes", f"{why}, got {show_value(value)}",  # noqa: E731
                                       file=file, block=block)
        if isinstance(value, cls):
            return value
        if isinstance(value, str):
            try:
                value = [float(percent(v)) for v in value.split(",")]
            except ValueError:
                raise bad("must be DF,DD (two numbers: relative frequency and absolute "
                          "decrement tolerances)") from None
        if isinstance(value, Mapping):
            unknown = set(value) - {"frequency", "decrement", "max_decrement"}
            if unknown or not {"frequency", "decrement"} <= set(value):
                raise bad("must have frequency, decrement (and max_decrement)")
            value = [value["frequency"], value["decrement"],
                     value.get("max_decrement", MODES_MAX_DECREMENT)]
        if not isinstance(value, (list, tuple)) or len(value) not in (2, 3):
            raise bad("must be DF,DD or [DF, DD, MAX_DECREMENT]")
        nums = [_fraction("modes", v, file, block, low=0, low_open=False,
                          what="numbers >= 0 (fractions: 0.05 or 5%)") for v in value[:2]] + \
            [_number("modes", v, file, block, low=0, low_open=False,
                     what="numbers >= 0") for v in value[2:]]
        if len(nums) == 3 and not nums[2] > 0:
            raise bad("the decrement cap must be > 0")
        return cls(*map(float, nums))

    def to_dict(self) -> dict:
        return {"frequency": self.frequency, "decrement": self.decrement,
                "max_decrement": self.max_decrement}


@dataclass(frozen=True)
class StepTolerance:
    """The time-domain acceptance criterion: step responses close to the exact ones.

    Every channel's response to a unit step of its input, approximated against exact (the
    delayed model integrated in time), within ``tolerance`` of the exact response's range on
    ``[0, t_end]`` (``t_end`` None: from the slowest in-band mode,
    :func:`selector.analysis.timedomain.default_end_time`).

    Examples
    --------
    >>> StepTolerance.parse(0.1)
    StepTolerance(tolerance=0.1, t_end=None)
    """

    tolerance: float
    t_end: float | None = None

    @classmethod
    def parse(cls, value, *, file=None, block=None) -> "StepTolerance":
        """From a number (the tolerance) or a mapping ``{tolerance, t_end}``."""
        if isinstance(value, cls):
            return value
        if isinstance(value, Mapping):
            unknown = set(value) - {"tolerance", "t_end"}
            if unknown or "tolerance" not in value:
                raise SettingError("step", f"must have tolerance (and t_end), got "
                                   f"{show_value(value)}", file=file, block=block)
            tol, t_end = value["tolerance"], value.get("t_end")
        else:
            tol, t_end = value, None
        tol = _fraction("step", tol, file, block, low=0, high=1,
                        what="a fraction in (0, 1) of the exact response's range")
        if t_end is not None:
            t_end = _number("step", t_end, file, block, low=0, what="an end time > 0 s")
        return cls(float(tol), None if t_end is None else float(t_end))

    def to_dict(self) -> dict:
        return {"tolerance": self.tolerance, "t_end": self.t_end}


# --- the settings ------------------------------------------------------------------------------
_PERCENT = re.compile(r"\s*([^%\s]+)\s*%\s*")


def percent(value):
    """A fraction written as a percentage, ``"5%"`` or ``"12.5 %"``, as the fraction (0.05);
    any other value unchanged (the one reading of ``%``, for files and flags alike).

    Examples
    --------
    >>> percent("5%"), percent(" 12.5 % "), percent(0.05), percent("0.05")
    (0.05, 0.125, 0.05, '0.05')
    """
    m = _PERCENT.fullmatch(value) if isinstance(value, str) else None
    if m is None:
        return value
    try:
        return float(m.group(1)) / 100
    except ValueError:
        return value


def percent_text(x: float) -> str:
    """A fraction (an error, a tolerance) as a percentage with enough significant digits:
    two decimals from 0.1 %, three significant digits below (a tolerance of 1e-9 is not
    "0.00 %"), exponent form beyond 10,000 %, ``inf`` when unbounded (a pole on the axis).

    Examples
    --------
    >>> percent_text(0.0331), percent_text(1e-9), percent_text(0.000523), percent_text(0.0)
    ('3.31 %', '1e-07 %', '0.0523 %', '0.00 %')
    """
    if not math.isfinite(x):
        return "inf"
    v = 100 * x
    if abs(v) >= 10_000:
        return f"{v:.3g} %"
    return f"{v:.2f} %" if abs(v) >= 0.1 or v == 0 else f"{v:.3g} %"


def _fraction(field, value, file, block, **kw) -> float:
    """A fraction setting: a number, or a percentage string (``5%``) as on the command line
    (a bad one is shown as written and as a percentage: ``got '200%'``, ``got 2.0 (200 %)``)."""
    read = percent(value)
    return _number(field, read, file, block, written=value if read is not value else None,
                   as_percent=True, **kw)


def _number(field, value, file, block, *, low=None, high=None, low_open=True, high_open=True,
            what="a number", written=None, as_percent=False) -> float:
    bad = isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating))
    try:
        v = math.nan if bad else float(value)
    except OverflowError:
        v = math.inf
    ok = math.isfinite(v) and (low is None or (v > low if low_open else v >= low)) and \
        (high is None or (v < high if high_open else v <= high))
    if not ok:
        # as the user wrote it (``written``: a percentage), a fraction as a percentage too
        shown = show_value(value if written is None else written)
        if as_percent and written is None and math.isfinite(v) and \
                (isinstance(value, float) or abs(v) < 1e15):
            shown += f" ({100 * v:g} %)"
        raise SettingError(field, f"must be {what}, got {shown}", file=file, block=block)
    return value if isinstance(value, (int, float)) else v    # as written (records keep 50, not 50.0)


def _reference(value, field, file=None, block=None) -> str:
    """``exact`` or ``pade:N``; ``PN,N``, ``P N,N`` and ``pade(T, N)`` are the same reference.

    Examples
    --------
    >>> [_reference(v, "reference") for v in ("exact", "pade:4", "P 4,4", "pade(tau, 4)")]
    ['exact', 'pade:4', 'pade:4', 'pade:4']
    """
    text = value if isinstance(value, str) else None
    if text is not None and text.strip().lower() == "exact":
        return "exact"
    n = None
    if text is not None and len(text) <= 40:
        try:
            family, params, _ = parse_name(re.sub(r"(?i)^\s*pade\s*:\s*", "pade:", text))
        except InputError:
            family = None
        if family == "P" and params[0] == params[1]:
            n = params[1]
    if n is None or not 1 <= n <= MAX_ORDER:
        raise SettingError(field, f"must be 'exact' or 'pade:N' (PN,N) with 1 <= N <= "
                           f"{MAX_ORDER}, got {show_value(value)}", file=file, block=block)
    return f"pade:{n}"


def _check(field, value, file, block):
    """One setting's value, validated and normalized to plain JSON-able data."""
    if field == "fmax":
        return _number(field, value, file, block, low=0, what="a positive number of Hz")
    if field == "tolerance":
        return _fraction(field, value, file, block, low=0, high=1,
                         what="a fraction in (0, 1) (0.05 or 5%)")
    if field == "floor":
        return _fraction(field, value, file, block, low=0, high=1, low_open=False,
                         what="a fraction in [0, 1) of the channel's peak gain (0.01 or 1%)")
    if field == "metric":
        if value not in METRICS:
            raise SettingError(field, f"must be one of {', '.join(METRICS)}, got "
                               f"{show_value(value)}", file=file, block=block)
        return value
    if field == "reference":
        return _reference(value, field, file, block)
    if field == "max_order":
        ok = isinstance(value, (int, np.integer)) and not isinstance(value, bool) \
            and 0 <= value <= MAX_ORDER
        if not ok:
            raise SettingError(field, f"must be a whole number of states 0..{MAX_ORDER}, got "
                               f"{show_value(value)}", file=file, block=block)
        return int(value)
    if field == "families":
        return Families.parse(value, file=file, block=block).spelling()
    if field == "modes":
        return ModesTolerance.parse(value, file=file, block=block).to_dict()
    if field == "step":
        return StepTolerance.parse(value, file=file, block=block).to_dict()
    if field in ("per_link", "stability"):
        if not isinstance(value, (bool, np.bool_)):
            raise SettingError(field, f"must be true or false, got {show_value(value)}",
                               file=file, block=block)
        return bool(value)
    raise SettingError(field, f"is not a setting (expected one of: {', '.join(SETTINGS)})",
                       file=file, block=block)


def check_settings(settings: Mapping | None, *, file: str | None = None,
                   block: str | None = None) -> dict:
    """Validate scoring settings from any source; returns them normalized (plain values).

    ``None`` values mean "not given" and are dropped; unknown names are errors.

    Raises
    ------
    SettingError
        Naming ``file``, ``block`` and the field.

    Examples
    --------
    >>> check_settings({"fmax": 50, "tolerance": 0.05, "families": "P,+B"})
    {'fmax': 50, 'tolerance': 0.05, 'families': ('P', '+B')}
    """
    if settings is None:
        return {}
    if not isinstance(settings, Mapping):
        raise SettingError(block or "settings", f"must be a mapping of settings, got "
                           f"{show_value(settings)}", file=file)
    out = {}
    for key, value in settings.items():
        if not isinstance(key, str):
            raise SettingError(show_value(key), "is not a setting name", file=file, block=block)
        if value is not None:
            out[key] = _check(key, value, file, block)
    return out


@dataclass(frozen=True)
class ScoringSpec:
    """What a selection is scored by (frozen; see the module docstring).

    Attributes
    ----------
    fmax : float
        Band top, Hz: errors are scored on ``(0, fmax]``.
    tolerance : float
        Max gain error on every channel, a fraction (0.05 = 5 %).
    metric : {"modulus", "complex"}
    floor : float
        Error denominator ``max(|W_e|, floor * max|W_e|)``.
    reference : str
        ``"exact"`` (the delayed model) or ``"pade:N"`` (every delay replaced by ``PN,N``).
    max_order : int
        Highest candidate order (states per link).
    families : Families
    per_link : bool
        One choice per delay link instead of per delay.
    modes : ModesTolerance or None
        An acceptance criterion on the spectrum (None: none).
    step : StepTolerance or None
        An acceptance criterion on the step responses (None: none).
    stability : bool
        The stability-agreement criterion (:mod:`selector.analysis.agreement`): the approximated
        model must reach the exact model's stability verdict (default on).

    Examples
    --------
    >>> ScoringSpec(fmax=50.0, tolerance=0.02).to_dict()["tolerance"]
    0.02
    >>> from selector.model import load_engine
    >>> spec = ScoringSpec.for_engine(load_engine("engines/staged_combustion.yaml"),
    ...                               tolerance=0.02)     # the file's fmax, a tolerance of ours
    >>> spec.fmax, spec.tolerance, spec.metric, spec.max_order
    (50.0, 0.02, 'modulus', 6)
    """

    fmax: float
    tolerance: float = 0.05
    metric: str = "modulus"
    floor: float = 0.0
    reference: str = "exact"
    max_order: int = 6
    families: Families = field(default_factory=Families)
    per_link: bool = False
    modes: ModesTolerance | None = None
    step: StepTolerance | None = None
    stability: bool = True

    def __post_init__(self):
        given = {k: getattr(self, k) for k in SETTINGS if k not in ("families", "modes", "step")}
        for k, v in check_settings(given).items():
            object.__setattr__(self, k, float(v) if k in ("fmax", "tolerance", "floor") else v)
        object.__setattr__(self, "families", Families.parse(self.families))
        if self.modes is not None:
            object.__setattr__(self, "modes", ModesTolerance.parse(self.modes))
        if self.step is not None:
            object.__setattr__(self, "step", StepTolerance.parse(self.step))

    @classmethod
    def from_settings(cls, settings: Mapping, *, file: str | None = None,
                      block: str | None = None) -> "ScoringSpec":
        """A spec from a mapping of settings (``fmax`` required), validated."""
        s = check_settings(settings, file=file, block=block)
        if "fmax" not in s:
            raise SettingError("fmax", "no band: the band top fmax (Hz) is required",
                               file=file, block=block)
        return cls(**s)

    @classmethod
    def for_engine(cls, engine, settings: Mapping | None = None, **given) -> "ScoringSpec":
        """The given settings laid over the engine file's ``selection:`` defaults, once.

        ``settings`` and keyword arguments are the given values (None = not given).  Without
        ``fmax`` anywhere this is an error that names the engine file.
        """
        where = getattr(engine, "source", "") or getattr(engine, "name", None)
        merged = check_settings(engine.defaults, file=where, block="selection")
        merged.update(check_settings({**dict(settings or {}), **given}))
        if "fmax" not in merged:
            raise SettingError("fmax", "no band: give fmax, or 'selection: {fmax: ...}' in the "
                               "engine file", file=where)
        return cls(**merged)

    def replace(self, **changes) -> "ScoringSpec":
        """A copy with some settings changed (validated)."""
        return replace(self, **check_settings(changes))

    @property
    def reference_approximant(self):
        """None (exact reference) or the ``PN,N`` approximant of ``pade:N``."""
        return reference_approximant(self.reference)

    def to_dict(self) -> dict:
        """The settings as JSON-ready values (``families`` as its spelling, or None)."""
        fam = self.families.spelling()
        return {"fmax_hz": self.fmax, "tolerance": self.tolerance, "metric": self.metric,
                "reference": self.reference, "floor": self.floor, "per_link": self.per_link,
                "max_order": self.max_order, "families": list(fam) if fam else None,
                "modes": None if self.modes is None else self.modes.to_dict(),
                "step": None if self.step is None else self.step.to_dict(),
                "stability": self.stability}


def spec_from_record(record: Mapping, *, file: str | None = None) -> ScoringSpec:
    """A spec from :meth:`ScoringSpec.to_dict` (a lock file, a selection JSON)."""
    if not isinstance(record, Mapping):
        raise InputError(f"{file}: the settings must be a JSON object" if file else
                         "the settings must be a mapping")
    s = {("fmax" if k == "fmax_hz" else k): v for k, v in record.items()}
    return ScoringSpec.from_settings(s, file=file)
