"""Lock files: a CI gate for model changes (issue 4).

A lock file records a selection, the settings it was scored with (a
:class:`~selector.spec.ScoringSpec`), and the coefficients of every fitted (band-optimal)
approximant it uses, so it can be re-scored in any process without refitting.
:func:`check_lock` re-scores the locked selection on the (possibly changed) model and fails when

- the model's delays (or links, for a per-link lock) no longer match the lock,
- the locked selection no longer meets the tolerance (which channel, how much, where, and
  which delay's approximant matters most), or
- a selection with fewer added states now meets it (which one).
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Mapping

import numpy as np

from .approximants import rational
from .errors import InputError, SelectorError
from .files import write_text
from .model import Engine
from .output.report import pct
from .selection import Limits, Problem, Selection, select
from .spec import ScoringSpec, spec_from_record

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
    """

    engine: str
    selection: Mapping[str, str]
    added_states: int
    spec: ScoringSpec
    max_error: float | None = None
    functions: Mapping = field(default_factory=dict)
    path: str = ""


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


def _functions(data, where) -> dict:
    """The fitted approximants recorded in a lock (``approximants`` block)."""
    rec = data.get("approximants") or {}
    if not isinstance(rec, dict):
        raise InputError(f"{where}: 'approximants' must map delays to coefficients")
    out = {}
    for label, r in rec.items():
        if not (isinstance(r, dict) and isinstance(r.get("name"), str)
                and r.get("family") in _FITTED):
            raise InputError(f"{where}: approximants.{label}: expected name, family, num, den")
        try:
            out[label] = rational(r["name"], r["num"], r["den"], family=r["family"])
        except (TypeError, ValueError) as exc:
            raise InputError(f"{where}: approximants.{label}: bad coefficients ({exc})") from None
    return out


def read_lock(path: str | Path) -> Lock:
    """Read a lock file; a malformed one is an :class:`~selector.errors.InputError`."""
    path = Path(path)
    where = str(path)
    try:
        data = json.loads(path.read_text())
    except OSError as exc:
        raise InputError(f"{path}: cannot read lock file: {exc.strerror or exc}") from None
    except json.JSONDecodeError as exc:
        raise InputError(f"{path}: not a lock file (JSON error line {exc.lineno}: {exc.msg})") from None
    if not isinstance(data, dict) or data.get("format") != LOCK_FORMAT:
        raise InputError(f"{path}: not a lock file (expected \"format\": \"{LOCK_FORMAT}\")")
    try:
        sel = data["selection"]
        if not isinstance(sel, dict) or not all(isinstance(v, str) for v in sel.values()):
            raise TypeError("'selection' must map delays to approximant names")
        settings = {k: data[k] for k in ("fmax_hz", "tolerance", "metric", "reference", "floor",
                                         "per_link", "max_order", "families") if k in data}
        return Lock(engine=str(data["engine"]), selection=dict(sel),
                    added_states=int(data["added_states"]),
                    spec=spec_from_record(settings, file=where),
                    max_error=data.get("max_error"), functions=_functions(data, where),
                    path=where)
    except KeyError as exc:
        raise InputError(f"{path}: lock file lacks key {exc}") from None
    except (TypeError, ValueError) as exc:
        raise InputError(f"{path}: bad lock file: {exc}") from None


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


def _names(sel: Mapping) -> str:
    return ", ".join(f"{k}={v}" for k, v in sel.items())
