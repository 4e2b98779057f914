"""Lock files: a CI gate for model changes (issue 4, ``--lock FILE`` / ``--check FILE``).

A lock file records a selection and the settings it was scored with.  :func:`check_lock`
re-scores the locked selection on the (possibly changed) model and fails when

- the model's delays (or links, for a per-link lock) no longer match the lock,
- the locked selection no longer meets the tolerance (which channel, how much, where, and
  which delay's approximant matters most), or
- a selection with fewer added states now meets it (which one).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Mapping

import numpy as np

from .errors import InputError
from .model import Engine
from .report import pct
from .search import DEFAULT_BUDGET, Problem, search
from .selection import Selection

LOCK_FORMAT = "selector-lock/1"
SETTINGS = ("fmax_hz", "tolerance", "metric", "reference", "floor", "per_link", "max_order",
            "families")


@dataclass(frozen=True)
class Lock:
    """A locked selection: ``selection`` maps labels (``delay`` or ``delay[variable]``) to names."""

    engine: str
    selection: Mapping[str, str]
    added_states: int
    fmax_hz: float
    tolerance: float
    metric: str = "modulus"
    reference: str = "exact"
    floor: float = 0.0
    per_link: bool = False
    max_order: int = 6
    families: tuple[str, ...] | None = None
    max_error: float | None = None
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
    """Write the lock file of a (feasible) selection."""
    if not selection.feasible:
        raise InputError(f"{path}: refusing to lock an infeasible selection")
    d = selection.to_dict()
    data = {"format": LOCK_FORMAT, "engine": selection.engine, "source": selection.source,
            "selection": selection.names, "added_states": selection.added_states,
            "max_error": d["max_error"], "gain_error": d["gain_error"],
            **{k: d[k] for k in SETTINGS}}
    Path(path).write_text(json.dumps(data, indent=2) + "\n")


def read_lock(path: str | Path) -> Lock:
    """Read a lock file; a malformed one is an :class:`~selector.errors.InputError`."""
    path = Path(path)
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
        fam = data.get("families")
        return Lock(engine=str(data["engine"]), selection=dict(sel),
                    added_states=int(data["added_states"]), fmax_hz=float(data["fmax_hz"]),
                    tolerance=float(data["tolerance"]), metric=str(data.get("metric", "modulus")),
                    reference=str(data.get("reference", "exact")),
                    floor=float(data.get("floor", 0.0)), per_link=bool(data.get("per_link", False)),
                    max_order=int(data.get("max_order", 6)),
                    families=tuple(fam) if fam else None,
                    max_error=data.get("max_error"), path=str(path))
    except KeyError as exc:
        raise InputError(f"{path}: lock file lacks key {exc}") from None
    except (TypeError, ValueError) as exc:
        raise InputError(f"{path}: bad lock file: {exc}") from None


class _Exact:
    """Pseudo-approximant: the link kept exact (``F = e^{-jx}``), to see which delay matters."""

    name, order, rhp_poles = "exact", 0, 0

    @staticmethod
    def response(x):
        return np.exp(-1j * np.asarray(x, float))


def check_lock(engine: Engine, lock: Lock, *, budget: int = DEFAULT_BUDGET,
               overrides: Mapping | None = None) -> LockCheck:
    """Re-score a locked selection on ``engine``; see the module docstring for what fails.

    ``overrides`` replaces lock settings (keys of :data:`SETTINGS`), e.g. a CLI ``--tolerance``.
    """
    cfg = {k: getattr(lock, k) for k in SETTINGS}
    cfg.update({k: v for k, v in (overrides or {}).items() if v is not None})
    where = lock.path or "lock"
    msgs: list[str] = []
    if lock.engine != engine.name:
        msgs.append(f"{where}: the lock is for engine '{lock.engine}', the model is '{engine.name}'")
    P = Problem(engine, cfg["fmax_hz"], tolerance=cfg["tolerance"], metric=cfg["metric"],
                floor=cfg["floor"], reference=cfg["reference"], max_order=cfg["max_order"],
                families=cfg["families"], per_link=cfg["per_link"])
    labels = {s.label: s.key for s in P.slots}
    missing = [k for k in labels if k not in lock.selection]
    extra = [k for k in lock.selection if k not in labels]
    if missing or extra:
        if extra:
            msgs.append(f"{where}: the lock names delay(s) the model no longer has: {', '.join(extra)}")
        if missing:
            msgs.append(f"{where}: the model has delay(s) the lock does not cover: {', '.join(missing)}")
        return LockCheck(False, tuple(msgs))
    locked = {labels[k]: v for k, v in lock.selection.items()}
    choices, per, at = P.score(locked)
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
            if locked[s.key] == "exact":
                continue
            trial = dict(locked)
            trial[s.key] = _Exact()
            sens.append((float(P.score(trial)[1].max()), s.label, locked[s.key]))
        sens.sort()
        if sens:
            msgs.append("  with one delay kept exact the error would be: "
                        + ", ".join(f"{lab} ({name} -> exact) {pct(e)}" for e, lab, name in sens))
    if states != lock.added_states:
        msgs.append(f"{where}: the locked selection now adds {states} states, "
                    f"the lock says {lock.added_states} (links changed)")
    best = search(engine, problem=P, budget=budget, compare=False)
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
