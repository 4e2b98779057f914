"""Lock files: a CI gate for model changes (issue 4).

A lock file records a selection, the settings it was scored with (a
:class:`~selector.spec.ScoringSpec`), and the coefficients of every fitted (band-optimal)
approximant it uses, so it can be re-scored in any process without refitting.
:func:`check_lock` re-scores the locked selection on the (possibly changed) model and fails when

- the model's delays (or links, for a per-link lock) no longer match the lock,
- the locked selection no longer meets the tolerance (which channel, how much, where, and
  which delay's approximant matters most),
- a selection with fewer added states now meets it (which one), or
- the recorded per-channel gain errors do not reproduce (other channels, or errors moved by
  more than :data:`ERROR_DRIFT` of the tolerance): the lock no longer describes the model.

:func:`read_lock` validates every field (unknown keys, types, ranges, the approximant names,
the coefficients of fitted ones, the recorded errors); a malformed lock is a one-line
:class:`~selector.errors.InputError` naming the file and the field.
"""

from __future__ import annotations

import json
import math
import re
import unicodedata
from dataclasses import dataclass, field
from pathlib import Path
from typing import Mapping

import numpy as np

from .approximants import MAX_ORDER, approximant, rational
from .errors import InputError, SelectorError, show_value
from .files import read_text, write_text
from .model import Engine
from .model.checks import check_delay_band
from .output.report import pct
from .selection import Limits, Problem, Selection, select
from .spec import RECORD_KEYS, ScoringSpec, spec_from_record

__all__ = ["LOCK_FORMAT", "Lock", "LockCheck", "write_lock", "read_lock", "check_lock"]

LOCK_FORMAT = "selector-lock/1"

#: Approximant families whose functions are fitted, not closed forms: their coefficients travel
#: with the lock.
_FITTED = ("B", "Bw")


@dataclass(frozen=True)
class Lock:
    """A locked selection.

    Attributes
    ----------
    engine : str
    selection : mapping label -> approximant name
        Labels are ``delay`` or ``delay[variable]``.
    added_states : int
    spec : ScoringSpec
    max_error : float or None
    functions : mapping label -> Approximant
        The fitted approximants of the selection, rebuilt from their recorded coefficients.
    path : str
    gain_error : mapping channel -> (max, at_hz)
        The recorded per-channel maxima (compared by :func:`check_lock`).
    """

    engine: str
    selection: Mapping[str, str]
    added_states: int
    spec: ScoringSpec
    max_error: float | None = None
    functions: Mapping = field(default_factory=dict)
    path: str = ""
    gain_error: Mapping[str, tuple[float, float]] = field(default_factory=dict)


@dataclass(frozen=True)
class LockCheck:
    """Outcome of :func:`check_lock`: ``ok``, and one message line per problem found."""

    ok: bool
    messages: tuple[str, ...]
    max_error: float | None = None
    cheaper: Selection | None = None

    def __str__(self) -> str:
        return "\n".join(self.messages)


def write_lock(selection: Selection, path: str | Path) -> None:
    """Write the lock file of a (feasible) selection.

    Examples
    --------
    >>> write_lock(sel, "results/staged_combustion.lock.json")          # doctest: +SKIP
    """
    if not selection.feasible:
        raise InputError(f"{path}: refusing to lock an infeasible selection")
    d = selection.to_dict()
    data = {"format": LOCK_FORMAT, "engine": selection.engine, "source": selection.source,
            "selection": selection.names, "added_states": selection.added_states,
            "max_error": d["max_error"], "gain_error": d["gain_error"],
            **selection.spec.to_dict()}
    fitted = {c.delay: {"name": c.function.name, "num": list(map(float, c.function.num)),
                        "den": list(map(float, c.function.den)), "family": c.function.family}
              for c in selection.choices
              if c.function is not None and c.function.family in _FITTED}
    if fitted:
        data["approximants"] = fitted
    write_text(path, json.dumps(data, indent=2) + "\n")


#: The keys of a lock file (what :func:`write_lock` writes); any other key is an error.
LOCK_KEYS = ("format", "engine", "source", "selection", "added_states", "max_error",
             "gain_error", *RECORD_KEYS, "approximants")
_REQUIRED = ("format", "engine", "selection", "added_states", "max_error", "gain_error",
             "fmax_hz")

#: Largest lock file read (a lock of 100 delays is ~10 kB).
MAX_LOCK_BYTES = 4 * 2 ** 20

#: The recorded gain errors must reproduce, on the unchanged model and scoring, to within this
#: fraction of the tolerance (5e-4 at 5 %): a lock whose errors were edited, or whose model
#: changed enough to move them, fails the check.
ERROR_DRIFT = 0.01


_NO_VALUE = object()


class _Reader:
    """Validation of a lock file's JSON, every field; errors name the file and the field."""

    def __init__(self, where: str):
        self.where = where

    def fail(self, field: str, problem: str, value=_NO_VALUE):
        got = "" if value is _NO_VALUE else f", got {show_value(value)}"
        raise InputError(f"{self.where}: {field}: {problem}{got}")

    def number(self, field, value, *, low=0.0, high=math.inf) -> float:
        ok = isinstance(value, (int, float)) and not isinstance(value, bool)
        try:
            ok = ok and math.isfinite(value) and low <= value <= high
        except OverflowError:
            ok = False
        if not ok:
            self.fail(field, f"must be a number in [{low:g}, {high:g}]", value)
        return float(value)

    def integer(self, field, value, *, high: int) -> int:
        if isinstance(value, bool) or not isinstance(value, int) or not 0 <= value <= high:
            self.fail(field, f"must be a whole number 0..{high}", value)
        return value

    def text(self, field, value, *, limit: int = 200) -> str:
        if not isinstance(value, str) or not value.strip() or len(value) > limit:
            self.fail(field, f"must be non-empty text of at most {limit} characters", value)
        return value

    def mapping(self, field, value) -> dict:
        if not isinstance(value, dict):
            self.fail(field, "must be a JSON object", value)
        return value

    def selection(self, value) -> dict[str, str]:
        sel = self.mapping("selection", value)
        out = {}
        for label, name in sel.items():
            label = unicodedata.normalize("NFKC", self.text("selection (a delay)", label))
            out[label] = self.text(f"selection.{label}", name, limit=100)
        return out

    def functions(self, value, selection: Mapping[str, str]) -> dict:
        """The fitted approximants (``approximants`` block): one per fitted selection entry."""
        rec = self.mapping("approximants", {} if value is None else value)
        out = {}
        for label, r in rec.items():
            field = f"approximants.{show_value(label).strip(chr(39))}"
            if label not in selection:
                self.fail(field, "is not a delay of the lock's selection")
            r = self.mapping(field, r)
            if set(r) != {"name", "num", "den", "family"}:
                self.fail(field, "expected exactly name, family, num, den", sorted(map(str, r)))
            if r["name"] != selection[label]:
                self.fail(f"{field}.name", f"differs from the selection's "
                          f"{show_value(selection[label])}", r["name"])
            if r["family"] not in _FITTED:
                self.fail(f"{field}.family", f"must be one of {', '.join(_FITTED)}",
                          r["family"])
            for part in ("num", "den"):
                c = r[part]
                if not isinstance(c, list) or not 1 <= len(c) <= MAX_ORDER + 1:
                    self.fail(f"{field}.{part}", f"must be a list of 1..{MAX_ORDER + 1} "
                              "coefficients", c)
                for k, v in enumerate(c):
                    self.number(f"{field}.{part}[{k}]", v, low=-1e100, high=1e100)
            try:
                a = rational(r["name"], r["num"], r["den"], family=r["family"])
            except SelectorError as exc:
                self.fail(field, f"bad coefficients ({exc})")
            m = re.fullmatch(r"(Bw?)(\d+),(\d+)@.+", r["name"])
            if not (m and m.group(1) == r["family"] and int(m.group(3)) == a.order
                    and a.m <= int(m.group(2)) <= a.order):
                self.fail(f"{field}.name", f"is not a {r['family']}m,n@band name of the "
                          f"order of its coefficients ({a.order})", r["name"])
            out[label] = a
        for label, name in selection.items():
            if label in out:
                continue
            try:
                approximant(name)
            except SelectorError:
                self.fail(f"selection.{label}", "unknown approximant (a fitted one needs its "
                          "coefficients under 'approximants')", name)
        return out

    def gain_error(self, value, fmax: float) -> dict[str, tuple[float, float]]:
        rec = self.mapping("gain_error", value)
        if not rec:
            self.fail("gain_error", "records no channel")
        out = {}
        for ch, r in rec.items():
            field = f"gain_error.{show_value(ch).strip(chr(39))}"
            r = self.mapping(field, r)
            if set(r) != {"max", "at_hz"}:
                self.fail(field, "expected exactly max, at_hz", sorted(map(str, r)))
            out[ch] = (self.number(f"{field}.max", r["max"]),
                       self.number(f"{field}.at_hz", r["at_hz"], high=fmax))
        return out


def _load_json(path: Path):
    """The JSON document of a lock file; every defect is one line."""
    try:
        text = read_text(path, limit=MAX_LOCK_BYTES)
    except OSError as exc:
        raise InputError(f"{path}: cannot read lock file: {exc.strerror or exc}") from None
    except ValueError as exc:
        raise InputError(f"{path}: cannot read lock file: {exc}") from None
    try:
        return json.loads(text, parse_constant=_no_constant)
    except json.JSONDecodeError as exc:
        raise InputError(f"{path}: not a lock file (JSON error line {exc.lineno}: {exc.msg})") \
            from None
    except RecursionError:
        raise InputError(f"{path}: not a lock file (JSON nested too deeply)") from None
    except ValueError as exc:                   # a 5,000-digit integer, NaN/Infinity
        why = "a number of thousands of digits" if "digits" in str(exc) else \
            " ".join(str(exc).split())[:120]
        raise InputError(f"{path}: not a lock file ({why})") from None


def _no_constant(name):
    raise ValueError(f"{name} is not a JSON number")


def read_lock(path: str | Path) -> Lock:
    """Read a lock file, validating every field; a malformed one is an
    :class:`~selector.errors.InputError` naming the file and the field.

    Examples
    --------
    >>> read_lock("results/staged_combustion.lock.json").added_states    # doctest: +SKIP
    7
    """
    path = Path(path)
    where = str(path)
    data = _load_json(path)
    if not isinstance(data, dict) or data.get("format") != LOCK_FORMAT:
        raise InputError(f"{path}: not a lock file (expected \"format\": \"{LOCK_FORMAT}\")")
    r = _Reader(where)
    for key in data:
        if key not in LOCK_KEYS:
            r.fail(show_value(key).strip("'"), "unknown key (expected: "
                   + ", ".join(LOCK_KEYS) + ")")
    for key in _REQUIRED:
        if key not in data:
            raise InputError(f"{path}: lock file lacks key '{key}'")
    settings = {k: data[k] for k in RECORD_KEYS if k in data}
    spec = spec_from_record(settings, file=where)
    engine = r.text("engine", data["engine"])
    if data.get("source") is not None:
        r.text("source", data["source"], limit=4096)
    selection = r.selection(data["selection"])
    functions = r.functions(data.get("approximants"), selection)
    added = r.integer("added_states", data["added_states"], high=10 ** 6)
    max_error = r.number("max_error", data["max_error"], high=spec.tolerance)
    gain_error = r.gain_error(data["gain_error"], spec.fmax)
    recorded = max(e for e, _ in gain_error.values())
    if abs(recorded - max_error) > 1e-12 * max(1.0, max_error):
        r.fail("max_error", f"is not the largest recorded gain error ({recorded!r})", max_error)
    return Lock(engine=engine, selection=selection, added_states=added, spec=spec,
                max_error=max_error, functions=functions, path=where, gain_error=gain_error)


class _Exact:
    """Pseudo-approximant: the link kept exact (``F = e^{-jx}``), to see which delay matters."""

    name, order, rhp_poles, aliases = "exact", 0, 0, ()

    @staticmethod
    def response(x):
        return np.exp(-1j * np.asarray(x, float))


def check_lock(engine: Engine, lock: Lock, *, limits: Limits = Limits(),
               overrides: Mapping | None = None) -> LockCheck:
    """Re-score a locked selection on ``engine``; see the module docstring for what fails.

    ``overrides`` replaces settings of the lock's spec (names of
    :data:`selector.spec.SETTINGS`; None values are ignored), e.g. a tolerance given now.

    Examples
    --------
    >>> from selector.model import load_engine
    >>> res = check_lock(load_engine("engines/staged_combustion.yaml"),
    ...                  read_lock("results/staged_combustion.lock.json"))   # doctest: +SKIP
    >>> res.ok                                                                # doctest: +SKIP
    True
    """
    spec = lock.spec.replace(**{k: v for k, v in (overrides or {}).items() if v is not None})
    where = lock.path or "lock"
    check_delay_band(engine, spec.fmax)
    msgs: list[str] = []
    if lock.engine != engine.name:
        msgs.append(f"{where}: the lock is for engine '{lock.engine}', the model is '{engine.name}'")
    P = Problem(engine, spec)
    labels = {s.label: s.key for s in P.slots}
    missing = [k for k in labels if k not in lock.selection]
    extra = [k for k in lock.selection if k not in labels]
    if missing or extra:
        if extra:
            msgs.append(f"{where}: the lock names delay(s) the model no longer has: {', '.join(extra)}")
        if missing:
            msgs.append(f"{where}: the model has delay(s) the lock does not cover: {', '.join(missing)}")
        return LockCheck(False, tuple(msgs))
    locked = {labels[k]: lock.functions.get(k, v) for k, v in lock.selection.items()}
    try:
        choices, per, at = P.score(locked)
    except SelectorError as exc:
        raise type(exc)(f"{where}: {exc}") from None
    err = float(per.max())
    states = sum(c.added_states for c in choices)
    msgs += _recorded_errors(lock, spec, P.channels, per, at, where)
    if err > P.tolerance:
        bad = [f"{c} {pct(p)} at {f:.4g} Hz" for c, p, f in zip(P.channels, per, at)
               if p > P.tolerance]
        msgs.append(f"{where}: the locked selection ({_names(lock.selection)}) no longer meets "
                    f"the tolerance {pct(P.tolerance)}: " + "; ".join(bad))
        # which delay's approximant matters: the error with that one delay kept exact
        sens = []
        for s in P.slots:
            if lock.selection[s.label] == "exact":
                continue
            trial = dict(locked)
            trial[s.key] = _Exact()
            sens.append((float(P.score(trial)[1].max()), s.label, lock.selection[s.label]))
        sens.sort()
        if sens:
            msgs.append("  with one delay kept exact the error would be: "
                        + ", ".join(f"{lab} ({name} -> exact) {pct(e)}" for e, lab, name in sens))
    if states != lock.added_states:
        msgs.append(f"{where}: the locked selection now adds {states} states, "
                    f"the lock says {lock.added_states} (links changed)")
    best = select(P, limits=limits, comparisons=None)
    cheaper = None
    if best.feasible and best.added_states < states:
        cheaper = best
        msgs.append(f"{where}: a selection with fewer states now meets the tolerance: "
                    f"{_names(best.names)} ({best.added_states} added states, max error "
                    f"{pct(best.max_error)}) instead of the locked {states}")
    if not msgs:
        msgs.append(f"{where}: OK: the locked selection ({_names(lock.selection)}, {states} added "
                    f"states) meets the tolerance {pct(P.tolerance)} (max error {pct(err)}) and "
                    "no selection with fewer states does")
        return LockCheck(True, tuple(msgs), err, None)
    return LockCheck(False, tuple(msgs), err, cheaper)


def _recorded_errors(lock: Lock, spec: ScoringSpec, channels, per, at, where) -> list[str]:
    """Failures of the recorded gain errors against the re-scored ones: other channels, or
    errors that moved by more than :data:`ERROR_DRIFT` of the tolerance.  Not compared when
    the check scores differently from the lock (another fmax, metric, floor or reference)."""
    same = all(getattr(spec, k) == getattr(lock.spec, k)
               for k in ("fmax", "metric", "floor", "reference"))
    if not lock.gain_error or not same:
        return []
    if set(lock.gain_error) != set(channels):
        return [f"{where}: the lock records the channels {', '.join(lock.gain_error)}; the "
                f"model scores {', '.join(channels)}"]
    limit = ERROR_DRIFT * spec.tolerance
    moved = [f"{c} {pct(lock.gain_error[c][0])} recorded, {pct(p)} now (at {f:.4g} Hz)"
             for c, p, f in zip(channels, per, at) if abs(p - lock.gain_error[c][0]) > limit]
    if not moved:
        return []
    return [f"{where}: the recorded gain errors do not reproduce (by more than "
            f"{pct(limit)}): " + "; ".join(moved) + " -- the model or the scoring changed "
            "since the lock was written; write the lock again"]


def _names(sel: Mapping) -> str:
    return ", ".join(f"{k}={v}" for k, v in sel.items())
