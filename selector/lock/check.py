"""Checking lock files: :func:`check_lock` (one engine) and :func:`check_variants` (a robust
lock on its variants) re-score the locked functions and search for a cheaper set.

The check is a gate for model changes.  It passes (``ok``) when, on the model as it is now,

* the locked functions meet the tolerance on every channel,
* the stability agreement holds (:mod:`selector.analysis.agreement`; unless the lock's spec
  turns it off), and
* no set with fewer added states meets the tolerance (proven, or searched up to what the
  message says).

The gain errors' drift since the lock was written (recorded -> now, per channel) is a note.  It
fails the check only when the engine file is byte-identical to the one the lock records (same
SHA-256) and the scoring too: then the errors cannot have moved unless the scoring code
changed, and "the scoring changed" is its own message.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Mapping, Sequence

import numpy as np

from ..errors import InputError, SelectorError
from ..model import Engine
from ..model.checks import check_delay_band
from ..output.format import added, pct, set_text
from ..provenance import file_sha256
from ..analysis.agreement import stability_agreement
from ..selection import Limits, Problem, RobustSelection, Selection, select, select_robust
from ..selection.candidates import rhp_warnings
from ..selection.problem import Criteria
from ..spec import Families, ScoringSpec
from .read import Lock

__all__ = ["LockCheck", "check_lock", "check_variants", "ERROR_DRIFT", "NOT_SEARCHED"]

#: How an OK check without the search for cheaper sets ends (a caller searching them itself
#: replaces it with what it found).
NOT_SEARCHED = "; cheaper sets not searched"

#: The recorded gain errors must reproduce, on a byte-identical engine file and the same
#: scoring, to within this fraction of the tolerance (5e-4 at 5 %): otherwise the scoring
#: changed (or the lock was edited) and the check fails.  After a model change the drift is a
#: note.
ERROR_DRIFT = 0.01


@dataclass(frozen=True)
class LockCheck:
    """Outcome of :func:`check_lock`: ``ok``, one message line per problem found (or the OK
    line), and ``notes`` that inform and do not fail (a changed engine file, an old format)."""

    ok: bool
    messages: tuple[str, ...]
    max_error: float | None = None
    cheaper: Selection | RobustSelection | None = None
    notes: tuple[str, ...] = ()
    stability: Mapping | None = None     # the stability agreement's verdict (JSON form)
    selection_map: Mapping | None = None  # slot key -> locked function (one engine)

    def __str__(self) -> str:
        return "\n".join([*self.messages, *(f"note: {n}" for n in self.notes)])

    def to_dict(self) -> dict:
        """The check as JSON-ready data (``format: selector-check/1``, docs/json.md)."""
        return {"format": "selector-check/1", "ok": self.ok, "messages": list(self.messages),
                "notes": list(self.notes),
                "max_error": None if self.max_error is None or not math.isfinite(self.max_error)
                else float(self.max_error),
                "stability_agreement": None if self.stability is None else dict(self.stability),
                "cheaper": None if self.cheaper is None else
                {"added_states": int(self.cheaper.added_states),
                 "max_error": float(self.cheaper.max_error),
                 "selection": dict(self.cheaper.names)}}


class _Exact:
    """Pseudo-approximant: the link kept exact (``F = e^{-jx}``), to see which delay matters."""

    name, order, rhp_poles, aliases = "exact", 0, 0, ()

    @staticmethod
    def response(x):
        return np.exp(-1j * np.asarray(x, float))


@dataclass(frozen=True)
class _Rescore:
    """The locked functions re-scored on one engine."""

    messages: tuple[str, ...]
    matched: bool                     # the model's delays are the lock's
    max_error: float = math.nan
    links: Mapping[str, int] = field(default_factory=dict)     # label -> links in this model
    selection_map: Mapping = field(default_factory=dict)       # slot key -> locked function
    drift: tuple[str, ...] = ()                                # notes: recorded -> now


def _scoring_spec(spec: ScoringSpec) -> ScoringSpec:
    """The spec without fitted families or criteria: re-scoring the locked functions fits
    nothing and needs no exact roots."""
    return dataclasses.replace(spec, families=Families(spec.families.closed), modes=None,
                               step=None, stability=False)


def _rescore(engine: Engine, spec: ScoringSpec, lock: Lock, recorded, recorded_spec,
             where: str, *, variant: str | None = None,
             identical: bool = False) -> _Rescore:
    """Re-score ``lock``'s functions on ``engine``: structure, tolerance, recorded errors."""
    pre = f"{where}: " if variant is None else f"{where}: variant '{variant}': "
    check_delay_band(engine, spec.fmax)
    P = Problem(engine, _scoring_spec(spec))
    labels = {s.label: s.key for s in P.slots}
    missing = [k for k in labels if k not in lock.selection]
    extra = [k for k in lock.selection if k not in labels] if variant is None else []
    if missing or extra:
        msgs = []
        if extra:
            msgs.append(f"{pre}the lock names delay(s) the model no longer has: {', '.join(extra)}")
        if missing:
            msgs.append(f"{pre}the model has delay(s) the lock does not cover: "
                        f"{', '.join(missing)}")
        return _Rescore(tuple(msgs), False)
    locked = {labels[k]: lock.functions[k] for k in labels}
    try:
        choices, per, at = P.score(locked)
    except SelectorError as exc:
        raise type(exc)(f"{where}: {exc}") from None
    err = float(per.max())
    msgs, drift = _recorded_errors(recorded, recorded_spec, spec, P.channels, per, at, pre,
                                   identical)
    if err > P.tolerance:
        bad = [f"{c} {pct(p)} at {f:.4g} Hz" for c, p, f in zip(P.channels, per, at)
               if p > P.tolerance]
        names = {k: lock.selection[k] for k in labels}
        msgs.append(f"{pre}the locked selection ({set_text(names)}) no longer meets "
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
    return _Rescore(tuple(msgs), True, err, {c.delay: c.links for c in choices}, locked,
                    tuple(drift))


def _spec_now(spec: ScoringSpec, overrides: Mapping | None) -> ScoringSpec:
    return spec.replace(**{k: v for k, v in (overrides or {}).items() if v is not None})


def _recorded(lock: Lock, source: str):
    """The lock's record of the engine file ``source`` (by path, else the lock's only engine
    file), or None."""
    if lock.provenance is None:
        return None
    engines = [i for i in lock.provenance.inputs
               if i.role == "engine" or i.role.startswith("variant:")]
    same = [i for i in engines if i.path == source]
    return same[0] if same else (engines[0] if len(engines) == 1 else None)


def _identical(lock: Lock, source: str) -> bool:
    """The engine file is byte-identical to the one the lock was written from (same SHA-256)."""
    was, now = _recorded(lock, source), file_sha256(source)
    return was is not None and was.sha256 is not None and now is not None and now == was.sha256


def _stability_check(engine: Engine, spec: ScoringSpec, selection_map, pre: str):
    """``(messages, notes, verdict dict)`` of the stability agreement on the locked set."""
    if not spec.stability:
        return [], [], None
    v = stability_agreement(engine, spec.fmax)(selection_map)
    if not v:
        return [f"{pre}the locked selection breaks the stability agreement: {v.message}"], \
            [], v.to_dict()
    return [], [f"{pre}{v.message}"], v.to_dict()


def _provenance_notes(lock: Lock, sources: Sequence[str], where: str) -> list[str]:
    """Informative lines: the input files' digests against the recorded ones."""
    if lock.provenance is None:
        return [f"{where}: a lock of format {lock.format} (no provenance); write it again "
                "to record the tool version and the engine file's digest"]
    out = []
    for src in dict.fromkeys(sources):
        now, was = file_sha256(src), _recorded(lock, src)
        if now is None or was is None or was.sha256 is None or now == was.sha256:
            continue
        if was.path == src:
            out.append(f"{where}: the engine file {src} changed since the lock was "
                       f"written (sha256 {was.sha256[:12]}... then, {now[:12]}... now)")
        else:
            out.append(f"{where}: the engine file {src} (sha256 {now[:12]}...) is not the "
                       f"one the lock was written from ({was.path}, sha256 "
                       f"{was.sha256[:12]}...)")
    return out


def check_lock(engine: Engine, lock: Lock, *, limits: Limits = Limits(),
               overrides: Mapping | None = None, cheaper: bool = True,
               progress=False) -> LockCheck:
    """Re-score a locked selection on ``engine``; see the module docstring for what fails.

    ``overrides`` replaces settings of the lock's spec (names of
    :data:`selector.spec.SETTINGS`; None values are ignored), e.g. a tolerance given now.
    The locked functions are re-scored from their recorded coefficients (nothing is fitted);
    ``cheaper=False`` also skips the search for a cheaper selection (which fits the changed
    model's band-optimal candidates when the lock's families ask for them).  ``progress``
    (:class:`selector.progress.Progress` or bool) reports that search and its fits.

    Examples
    --------
    >>> from selector.lock import read_lock
    >>> from selector.model import load_engine
    >>> res = check_lock(load_engine("engines/gas_generator.yaml"),
    ...                  read_lock("results/gas_generator.lock.json"))
    >>> res.ok
    True
    """
    where = lock.path or "lock"
    if lock.robust:
        raise InputError(f"{where}: the lock of a robust set over {len(lock.variants)} "
                         "variants: check it on the variants (all the engine files, or the "
                         "sweep)")
    spec = _spec_now(lock.spec, overrides)
    notes = _provenance_notes(lock, [engine.source], where)
    msgs: list[str] = []
    if lock.engine != engine.name:
        # a display name: renaming the model is no change to it (the check is of the model)
        notes.append(f"{where}: the lock was written for engine '{lock.engine}'; the model is "
                     f"named '{engine.name}' now (a name is not checked)")
    r = _rescore(engine, spec, lock, lock.gain_error, lock.spec, where,
                 identical=_identical(lock, str(engine.source)))
    msgs += r.messages
    if not r.matched:
        return LockCheck(False, tuple(msgs), notes=tuple(notes))
    notes += list(r.drift)
    notes += [f"{where}: {w}" for w in rhp_warnings(list(r.selection_map.values()))]
    bad, ok_notes, stab = _stability_check(engine, spec, r.selection_map, f"{where}: ")
    msgs += bad
    notes += ok_notes
    states = sum(n * lock.functions[k].order for k, n in r.links.items())
    if states != lock.added_states:
        msgs.append(f"{where}: the locked selection now adds {states} states, "
                    f"the lock says {lock.added_states} (links changed)")
    if spec.modes is not None or spec.step is not None:
        verdict = Criteria(engine, spec)(r.selection_map, every=True)
        if not verdict:
            msgs.append(f"{where}: the locked selection fails the further criteria: "
                        f"{verdict.message}")
    found = best = None
    if cheaper:
        best = select(Problem(engine, spec, progress=progress), limits=limits,
                      comparisons=None, progress=progress)
        if best.feasible and best.added_states < states:
            found = best
            msgs.append(f"{where}: a selection with fewer states now meets the tolerance: "
                        f"{set_text(best.names)} ({added(best.added_states)}, max error "
                        f"{pct(best.max_error)}) instead of the locked {states}")
    if not msgs:
        msgs.append(f"{where}: OK: the locked selection ({set_text(lock.selection)}, {states} added "
                    f"states) meets the tolerance {pct(spec.tolerance)} (max error "
                    f"{pct(r.max_error)})" + (_cheaper_text(best, states, "selection")
                                              if cheaper else NOT_SEARCHED))
        return LockCheck(True, tuple(msgs), r.max_error, None, tuple(notes), stab,
                         r.selection_map)
    return LockCheck(False, tuple(msgs), r.max_error, found, tuple(notes), stab, r.selection_map)


def _cheaper_text(best, states: int, what: str) -> str:
    """What the search for a cheaper set proved: nothing cheaper exists (its lower bound reaches
    the locked cost), or none was found within its limits (a claim only up to its bound)."""
    lower = getattr(best, "lower_bound", None)
    if lower is not None and lower >= states:
        return f" and no {what} with fewer states does (proven)"
    if lower is None:
        return f"; the search found no {what} with fewer states"
    why = {"time": "the search stopped at its time limit",
           "budget": "the search stopped at its budget"}.get(best.stopped_by, "not searched")
    return (f"; no {what} with fewer states was found (none with at most "
            f"{added(lower - 1)}, proven; {lower} to {states - 1}: {why})" if lower > 0 else
            f"; no {what} with fewer states was found ({why}; nothing proven)")


def check_variants(engines: Sequence[Engine], lock: Lock, *,
                   names: Sequence[str] | None = None, limits: Limits = Limits(),
                   overrides: Mapping | None = None, cheaper: bool = True) -> LockCheck:
    """Re-score a robust lock on its variants (the engines of a batch or a sweep).

    Parameters
    ----------
    engines : sequence of Engine
        The variants now, one per variant of the lock.
    lock : Lock
        A robust lock (:func:`write_lock` of a :class:`~selector.selection.RobustSelection`).
    names : sequence of str, optional
        The variants' names, matched with the lock's by name; default: by position.
    limits, overrides, cheaper
        As for :func:`check_lock`; the search for a cheaper robust set is the batch's: every
        variant's own selection, then :func:`~selector.selection.select_robust` (the active-set
        search with every variant active).

    Examples
    --------
    The robust set of three variants of the gas generator (``res``, a batch study), locked
    and checked on the same variants:

    >>> from selector.lock import read_lock, write_lock
    >>> path = write_lock(res.robust, tmp / "robust.lock.json", variants=own)
    >>> check = check_variants([v.engine() for v in res.variants], read_lock(path))
    >>> check.ok
    True
    """
    where = lock.path or "lock"
    if not lock.robust:
        raise InputError(f"{where}: the lock of one engine ('{lock.engine}'), not of a robust "
                         "set: check it on that engine")
    engines = list(engines)
    locked = {v.name: v for v in lock.variants}
    if names is None:
        if len(engines) != len(lock.variants):
            return LockCheck(False, (f"{where}: the lock has {len(lock.variants)} variants, "
                                     f"{len(engines)} given",))
        names = [v.name for v in lock.variants]
    names = list(names)
    if len(names) != len(engines):
        raise InputError(f"{len(names)} variant names for {len(engines)} engines")
    gone = [n for n in locked if n not in names]
    new = [n for n in names if n not in locked]
    if gone or new:
        msgs = []
        if gone:
            msgs.append(f"{where}: the lock's variant(s) {', '.join(gone)} are not given")
        if new:
            msgs.append(f"{where}: variant(s) {', '.join(new)} are not in the lock")
        return LockCheck(False, tuple(msgs))
    msgs, specs, worst, links, matched = [], [], 0.0, {}, True
    tol_ref = _spec_now(lock.spec, overrides).tolerance    # the robust set's error is in its units
    notes = _provenance_notes(lock, [e.source for e in engines], where)
    for eng, name in zip(engines, names):
        lv = locked[name]
        spec = _spec_now(lv.spec, overrides)
        specs.append(spec)
        if lv.engine != eng.name:
            notes.append(f"{where}: variant '{name}': the lock was written for engine "
                         f"'{lv.engine}'; the model is named '{eng.name}' now (a name is not "
                         "checked)")
        r = _rescore(eng, spec, lock, lv.gain_error, lv.spec, where, variant=name,
                     identical=_identical(lock, str(eng.source)))
        msgs += r.messages
        matched = matched and r.matched
        if r.matched:
            notes += list(r.drift)
            bad, _, _ = _stability_check(eng, spec, r.selection_map,
                                         f"{where}: variant '{name}': ")
            msgs += bad
        if r.matched:       # errors as fractions of each variant's tolerance, like the batch's
            worst = max(worst, r.max_error * tol_ref / spec.tolerance)
            for k, n in r.links.items():
                links[k] = max(links.get(k, 0), n)
    unused = [k for k in lock.selection if k not in links]
    if matched and unused:
        msgs.append(f"{where}: no variant has the locked delay(s) {', '.join(unused)}")
    if not matched or unused:
        return LockCheck(False, tuple(msgs), notes=tuple(notes))
    states = sum(n * lock.functions[k].order for k, n in links.items())
    if states != lock.added_states:
        msgs.append(f"{where}: the locked robust set now adds {states} states, the lock says "
                    f"{lock.added_states} (links changed)")
    found = best = None
    if cheaper:
        problems = [Problem(e, s) for e, s in zip(engines, specs)]
        own = [select(P, limits=limits, comparisons=None) for P in problems]
        best = select_robust(problems, names, own, limits=limits)
        if best.feasible and best.added_states < states:
            found = best
            msgs.append(f"{where}: a robust set with fewer states now meets the tolerance on "
                        f"every variant: {set_text(best.names)} ({best.added_states} added "
                        f"states, max error {pct(best.max_error)}) instead of the locked "
                        f"{states}")
    if not msgs:
        msgs.append(f"{where}: OK: the locked robust set ({set_text(lock.selection)}, {states} "
                    f"added states) meets the tolerance on all {len(engines)} variants (max "
                    f"error {pct(worst)})" + (_cheaper_text(best, states, "set") if cheaper
                                              else NOT_SEARCHED))
        return LockCheck(True, tuple(msgs), worst, None, tuple(notes))
    return LockCheck(False, tuple(msgs), worst, found, tuple(notes))


def _recorded_errors(recorded: Mapping, recorded_spec: ScoringSpec, spec: ScoringSpec,
                     channels, per, at, pre: str,
                     identical: bool) -> tuple[list[str], list[str]]:
    """``(failures, notes)`` of the recorded gain errors against the re-scored ones.

    Other channels fail.  Errors that moved by more than :data:`ERROR_DRIFT` of the tolerance
    fail only when the engine file is byte-identical (``identical``): the scoring changed;
    after a model change the drift per channel (recorded -> now) is a note.  Not compared when
    the check scores differently from the lock (another fmax, metric, floor or reference)."""
    same = all(getattr(spec, k) == getattr(recorded_spec, k)
               for k in ("fmax", "metric", "floor", "reference"))
    if not recorded or not same:
        return [], []
    if set(recorded) != set(channels):
        return [f"{pre}the lock records the channels {', '.join(recorded)}; the "
                f"model scores {', '.join(channels)}"], []
    limit = ERROR_DRIFT * spec.tolerance
    moved = [f"{c} {pct(recorded[c][0])} -> {pct(p)} (at {f:.4g} Hz)"
             for c, p, f in zip(channels, per, at) if abs(p - recorded[c][0]) > limit]
    if not moved:
        return [], []
    if identical:
        return [f"{pre}the scoring changed: the engine file is byte-identical to the one the "
                f"lock was written from (same SHA-256), yet the gain errors moved by more than "
                f"{pct(limit)}: " + "; ".join(moved) + " -- a change of the tool's scoring, or "
                "an edited lock; write the lock again"], []
    return [], [f"{pre}gain errors since the lock was written (recorded -> now): "
                + "; ".join(moved)]


