"""The selection problem of one engine: slots, candidates per slot, costs and the evaluator.

For every *slot* -- a delay (all its links), or a link with ``per_link`` -- choose one candidate
approximant; a combination (a *row* of candidate indices, one per slot) costs ``sum(order x
links)`` added states, and its gain error is scored by the
:class:`~selector.selection.evaluate.LowRankEvaluator`.  A :class:`Problem` is what every
search algorithm (:mod:`selector.selection.algorithms`) works on; the robust problem over many
engine variants (:class:`selector.selection.robust.RobustProblem`) has the same protocol:

``slots``, ``slot_candidates``, ``costs``, ``tolerance``, ``evaluator`` (``max_errors``,
``errors``, ``gains``, ``refine``, ``f_hz``), ``labels(row)``, ``accept(row)``.
"""

from __future__ import annotations

from typing import Mapping, Sequence

import numpy as np

from .. import clock
from ..analysis.agreement import stability_agreement
from ..analysis.roots import Stability, exact_roots, exact_stability
from ..approximants import approximant
from ..errors import InputError
from ..executor import reuse_freed_memory
from ..model import Engine, Link
from ..progress import as_progress
from ..spec import ScoringSpec
from .candidates import band_candidates, common_candidates, sensitivity_weights, \
    weighted_candidates
from .evaluate import LowRankEvaluator, Slot, band_grid, slots_of
from .result import ChannelError, Choice

__all__ = ["Problem"]


#: Share of the time left that the exact stability verdict may take when a problem needs it
#: (the stability agreement criterion, before the search).
VERDICT_SHARE = 0.5


class Problem:
    """A scoring problem: an engine, its :class:`~selector.spec.ScoringSpec`, the candidates.

    Parameters
    ----------
    engine : Engine
    spec : ScoringSpec
        What is scored (:meth:`ScoringSpec.for_engine` lays settings over the file's defaults).
    f_hz : array_like, optional
        Scoring grid (default :func:`~selector.selection.evaluate.band_grid` of ``spec.fmax``).
    channels : sequence of str, optional
        Channels scored (default all of the engine's).
    solve : callable, optional
        Replacement of :func:`selector.selection.evaluate.reference_solve` (cached:
        :mod:`selector.batch`).
    accept : callable, optional
        A further acceptance criterion ``accept(selection_map) -> bool``, asked only of
        gain-feasible combinations; default the spec's criteria, if any: the stability
        agreement (:func:`selector.analysis.agreement.stability_agreement`, on unless
        ``spec.stability`` is False), the modes (:func:`selector.analysis.modes.modes_check`)
        and the step responses (:func:`selector.analysis.timedomain.step_check`).
    criteria : sequence of (str, callable), optional
        Further named criteria ``check(selection_map) -> verdict`` (truthy when it passes, with
        ``message`` and ``to_dict()``), asked after the spec's: the stability map's
        (:class:`selector.batch.stability_map.MapCriterion`).
    progress : Progress or bool, optional
        Reports the band-optimal fits (:mod:`selector.progress`).

    Attributes
    ----------
    slots : tuple of Slot
    common : tuple of Approximant
        The closed-form candidates every slot is offered, ``none`` first.
    slot_candidates : tuple of tuple of Approximant
        Per slot: the common candidates, then the slot's band-optimal fits (``B``, ``Bw``).
    costs : tuple of ndarray of int
        Per slot: added states of each candidate (``order x links``).
    evaluator : LowRankEvaluator

    Examples
    --------
    >>> from selector.model import load_engine
    >>> from selector.spec import ScoringSpec
    >>> eng = load_engine("engines/gas_generator.yaml")
    >>> P = Problem(eng, ScoringSpec.for_engine(eng))
    >>> [s.label for s in P.slots], P.cost([0, 0])
    (['tau22', 'tau22r'], 0)
    """

    def __init__(self, engine: Engine, spec: ScoringSpec, *, f_hz=None,
                 channels: Sequence[str] | None = None, solve=None, accept=None,
                 progress=None, criteria: Sequence = ()):
        # the scans free and allocate large temporaries all along: keep the freed memory for
        # reuse, as every worker does (else each is mapped and page-faulted anew: 7,000 page
        # faults a run of the demo)
        reuse_freed_memory()
        self.engine, self.spec = engine, spec
        self.slots: tuple[Slot, ...] = slots_of(engine, spec.per_link)
        if not self.slots:
            raise InputError(f"{engine.source or engine.name}: the model has no delay link (no "
                             "term x(t - tau) in its equations): there is nothing to approximate")
        self.common = common_candidates(spec)
        fam = spec.families
        keys = {a.key for a in self.common}
        fitted: dict[float, tuple] = {}       # per delay value: slots of one delay share fits
        progress = as_progress(progress)
        if fam.band_fractions:
            taus = list(dict.fromkeys(s.tau for s in self.slots))
            with progress.task("band fits", total=len(taus), unit="delays") as bar:
                for tau in taus:
                    fitted[tau] = band_candidates(2 * np.pi * spec.fmax * tau, spec.max_order,
                                                  fam.band_fractions, keys)
                    bar.update()
        self.f_hz = band_grid(spec.fmax) if f_hz is None else np.asarray(f_hz, float)
        slot_cands = [self.common + fitted.get(s.tau, ()) for s in self.slots]
        ev = LowRankEvaluator(engine, self.f_hz, self.slots, slot_cands,
                              reference=spec.reference_approximant, metric=spec.metric,
                              floor=spec.floor, channels=channels, solve=solve)
        if fam.weighted:     # per slot: its links' sensitivity (the reference solve is reused)
            with progress.task("weighted band fits", total=len(self.slots), unit="slots") as bar:
                for i, s in enumerate(self.slots):
                    x_max = 2 * np.pi * spec.fmax * s.tau
                    slot_cands[i] = slot_cands[i] + weighted_candidates(
                        x_max, spec.max_order, sensitivity_weights(ev, i, x_max),
                        {a.key for a in slot_cands[i]})
                    bar.update()
            ev = ev.with_candidates(slot_cands)
        self.slot_candidates = tuple(slot_cands)
        self.costs = tuple(np.array([a.order * len(s.links) for a in c], int)
                           for s, c in zip(self.slots, self.slot_candidates))
        self.evaluator = ev
        self.channels = ev.channels
        self._stability: Stability | None = None
        if accept is None and (spec.modes is not None or spec.step is not None
                               or spec.stability or criteria):
            accept = Criteria(engine, spec, stability=lambda: self._verdict(VERDICT_SHARE),
                              extra=criteria)
        elif criteria:
            raise InputError("a Problem takes either accept or further named criteria")
        self._accept = accept
        self._verdicts: dict = {}

    @property
    def exact_stability(self) -> Stability:
        """The exact model's verdict (:func:`~selector.analysis.roots.exact_stability`), once.

        Under a deadline (a run's time limit, :mod:`selector.clock`) a verdict cut by it is NOT
        DECIDED, saying so; that verdict is this problem's from then on (the criteria asked of
        its sets used it: a problem built with more time decides it).
        """
        return self._verdict(None)

    def _verdict(self, share: float | None) -> Stability:
        """:attr:`exact_stability`, taking at most ``share`` of the time left (the stability
        agreement asks for it before the search: :data:`VERDICT_SHARE`, the search keeping the
        rest); None: until the deadline in force."""
        if self._stability is None:
            left = clock.remaining()
            try:
                with clock.within(None if left is None or share is None else share * left,
                                  "exact stability verdict"):
                    self._stability = exact_stability(self.engine)
            except clock.TimeUp:
                self._stability = Stability(None, False, None, np.zeros(0, complex), (
                    "its verdict was cut at the time limit: no certified count of "
                    f"right-half-plane roots ({self.engine.n_variables} variables)",))
        return self._stability

    @property
    def tolerance(self) -> float:
        return self.spec.tolerance

    # -- rows <-> maps --
    def cost(self, row) -> int:
        """Added states of a row."""
        return int(sum(c[i] for c, i in zip(self.costs, row)))

    def picked(self, row) -> list:
        """The approximant objects of a row, one per slot."""
        return [c[i] for c, i in zip(self.slot_candidates, row)]

    def labels(self, row) -> dict[str, str]:
        """``{slot label: approximant name}`` of a row."""
        return {s.label: a.name for s, a in zip(self.slots, self.picked(row))}

    def selection_map(self, row) -> dict:
        """``{delay name or Link: approximant}`` of a row (objects: fitted ones included)."""
        return {s.key: a for s, a in zip(self.slots, self.picked(row))}

    def choices(self, row) -> tuple[Choice, ...]:
        return self._choices(self.picked(row))

    def _choices(self, picked) -> tuple[Choice, ...]:
        return tuple(Choice(s.label, s.key, a.name, a.order, len(s.links), s.tau, a)
                     for s, a in zip(self.slots, picked))

    def criterion(self, row):
        """The further criteria's verdict on a row (truthy when it passes); asked once per row."""
        key = tuple(int(i) for i in row)
        if key not in self._verdicts:
            self._verdicts[key] = self._accept(self.selection_map(row))
        return self._verdicts[key]

    def verdicts(self, row) -> dict:
        """Every criterion of the spec on a row (JSON-ready, by name), for the report."""
        if not isinstance(self._accept, Criteria):
            return {}
        return self._accept(self.selection_map(row), every=True).to_dict()

    def criterion_named(self, name: str):
        """The spec's criterion ``name`` (``"stability"``, ``"modes"``, ``"step"``) as
        ``check(selection_map) -> verdict``, or None when it is not asked."""
        return self._accept.check(name) if isinstance(self._accept, Criteria) else None

    def accept(self, row) -> bool:
        """The second acceptance criterion on a gain-feasible row (True without one)."""
        return self._accept is None or bool(self.criterion(row))

    # -- scoring any selection map --
    def resolve(self, selection: Mapping) -> list:
        """The approximant of every slot from a map ``{delay or Link or label: name or object}``.

        A name is looked up among the slot's own candidates first (fitted ``B``/``Bw`` ones
        included), then by :func:`selector.approximants.approximant`.
        """
        picked = []
        for s, cands in zip(self.slots, self.slot_candidates):
            value = next((selection[k] for k in (s.key, s.label) if k in selection), None)
            if value is None and isinstance(s.key, Link):
                value = selection.get(s.delay)
            if value is None:
                raise InputError(f"no approximant given for delay '{s.label}'")
            if isinstance(value, str):
                own = [a for a in cands if a.name == value or value in a.aliases]
                value = own[0] if own else approximant(value)
            picked.append(value)
        return picked

    def score(self, selection: Mapping):
        """Refined per-channel maxima of any selection map (see :meth:`resolve`).

        Returns ``(choices, per_channel (nch,), at_hz (nch,))``; approximants need not be
        among the candidates (lock files, comparisons).
        """
        return self.score_many([selection])[0]

    def score_many(self, selections: Sequence[Mapping]) -> list:
        """:meth:`score` of several selection maps at once (refined together: the same
        numbers, fewer solves)."""
        picked = [self.resolve(sel) for sel in selections]
        if not picked:
            return []
        # the problem's reference solve and gains, each slot offered the approximants picked
        offered = [list(dict.fromkeys(p[i] for p in picked)) for i in range(len(self.slots))]
        ev = self.evaluator.with_candidates(offered)
        rows = [[offered[i].index(a) for i, a in enumerate(p)] for p in picked]
        return [(self._choices(p), per, at)
                for p, (per, at) in zip(picked, ev.refine_many(rows))]

    def gain_error(self, per, at) -> dict[str, ChannelError]:
        """``{channel: ChannelError}`` from refined maxima and where they are."""
        return {c: ChannelError(float(p), float(f)) for c, p, f in zip(self.channels, per, at)}


class Criteria:
    """The spec's acceptance criteria beyond the gains, asked in turn (cheapest first).

    ``criteria(selection_map)`` returns a :class:`Verdict`: truthy when every criterion passes,
    with each one's verdict (the ones not reached after a failure are not computed).  The exact
    references (roots, step responses) are computed once, here.
    """

    def __init__(self, engine: Engine, spec: ScoringSpec, *, stability=None, extra=()):
        self.checks = []
        roots = None
        if spec.stability:       # first: cheap for a stable exact model (eigenvalues only)
            st = stability() if callable(stability) else stability
            self.checks.append(("stability", stability_agreement(engine, spec.fmax,
                                                                 stability=st)))
        if spec.modes is not None or (spec.step is not None and spec.step.t_end is None):
            roots = exact_roots(engine, spec.fmax)
        # the criteria's modules load only when they are asked for (a fast start, issue 22)
        if spec.modes is not None:
            from ..analysis.modes import modes_check
            m = spec.modes
            self.checks.append(("modes", modes_check(engine, spec.fmax, m.frequency, m.decrement,
                                                     max_decrement=m.max_decrement,
                                                     roots=roots)))
        if spec.step is not None:
            from ..analysis.timedomain import step_check
            self.checks.append(("step", step_check(engine, spec.fmax, spec.step.tolerance,
                                                   t_end=spec.step.t_end, roots=roots)))
        self.checks += [(name, check) for name, check in extra]    # the costliest last

    def check(self, name: str):
        """The criterion ``name``'s ``check(selection_map)``, or None when it is not asked."""
        return dict(self.checks).get(name)

    def __call__(self, selection_map, *, every: bool = False) -> "Verdict":
        """The verdict; ``every``: ask every criterion, also after one fails (for reports)."""
        parts = {}
        for name, check in self.checks:
            parts[name] = check(selection_map)
            if not parts[name] and not every:
                break
        return Verdict(parts)


class Verdict:
    """The verdicts of several criteria on one set; truthy when all pass."""

    def __init__(self, parts: Mapping):
        self.parts = dict(parts)

    def __bool__(self) -> bool:
        return all(bool(v) for v in self.parts.values())

    @property
    def message(self) -> str:
        return "; ".join(v.message for v in self.parts.values())

    def to_dict(self) -> dict:
        return {name: v.to_dict() for name, v in self.parts.items()}
