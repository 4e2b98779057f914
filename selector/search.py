"""The provably minimal approximant set (paper §4, automated; issue 4).

For every delay (or link, ``per_link``) choose one candidate approximant; a combination costs
``sum(order x links)`` added states.  :func:`search` returns the cheapest combination whose
gain error is <= ``tolerance`` on every channel over ``(0, fmax]`` (ties: the smaller error).

Why the answer is minimal
-------------------------
Combinations are enumerated *level by level* in increasing total cost (the cost of a
combination is exactly its added states, so the order sum is a valid -- and tight -- lower
bound), every combination of a level is scored, and the search stops after the first level
with a feasible one.  Inside a level, a combination is discarded only on proof: its error at
some grid frequency already exceeds the tolerance (a value of the curve is a lower bound of its
maximum), so screening on a few "witness" frequencies first and the full grid afterwards loses
nothing.  Survivors' maxima are refined (:meth:`LowRankEvaluator.refine`) before they are
declared feasible.

What is *not* used to eliminate candidates: per-delay dominance of link-factor errors
``|F(jωτ) - e^{-jωτ}|``.  The engine error is not monotone in them -- the errors of two links
enter ``W`` with complex weights and can cancel, and the modulus metric ignores phase -- so a
candidate with a larger factor error can give a smaller engine error.  Identical functions
(``P1,1 = T1,1 = Pi1,1 = R1(P1,1)`` ...) are merged by the approximant library, which is safe.
``exhaustive=True`` scores every combination on the full grid, without screening or early stop;
it must (and does, see the tests) agree.
"""

from __future__ import annotations

import heapq
import sys
import time
from dataclasses import dataclass
from typing import Callable, Mapping, Sequence

import numpy as np

from .errors import InputError, NumericalError
from .evaluate import LowRankEvaluator, Slot, band_grid, parse_reference, reference_name, slots_of
from .model import Engine, Link
from .selection import ChannelError, Choice, Comparison, GasPathRule, ParetoPoint, Selection

#: Default cap on scored combinations before the search gives up (and says so).
DEFAULT_BUDGET = 500_000

#: Combinations handled per numpy block.
_CHUNK = 4096

#: Witness frequencies kept for screening.
_N_WITNESS = 12

#: Default fractions of a delay's band ``x_max = 2 pi fmax tau`` its ``Bm,n`` candidates are
#: fitted on (``--families +B``).  ``+B@0.5/0.75/1`` asks for narrower bands too: the engine's
#: sensitivity to a delay may concentrate below its resonances, and the search scores every fit
#: on the ENGINE metric, so more fits can only lower (never raise) the minimal state count --
#: at the price of more combinations per level (the search is exponential in them).
B_FRACTIONS = (1.0,)


# --- candidate families ------------------------------------------------------------------------
def split_families(families) -> tuple[tuple[str, ...] | None, tuple[float, ...]]:
    """``(closed-form families, band fractions)`` of a ``--families`` value.

    ``B`` or ``+B`` asks for band-optimal candidates ``Bm,n`` fitted per delay on its band
    (fractions :data:`B_FRACTIONS`); ``B@0.5/0.75/1`` on those fractions of it.  The other
    names are closed-form families (:data:`selector.approximants.families`).  Without any:
    ``+B`` keeps the default closed-form families (all), bare ``B`` keeps only ``none``.
    Examples: ``"+B"`` = all + B, ``"B"`` = none + B, ``"P,+B"`` = ``"P B"`` = P + B.
    A string may separate names by blanks, commas or semicolons (``R(T0,1)`` stays whole).
    The fractions are ``()`` when no ``B`` is asked for.
    """
    if families is None:
        return None, ()
    import re

    if isinstance(families, str):
        families = [families]
    toks = [t for f in families for t in re.split(r"[\s;]+|,(?![^()]*\))", str(f)) if t]
    band = [t for t in toks if re.fullmatch(r"\+?B(@.*)?", t, flags=re.IGNORECASE)]
    rest = tuple(t.lstrip("+") for t in toks if t not in band)
    if not band:
        return rest, ()
    fractions = set()
    for t in band:
        spec = t.partition("@")[2]
        if not spec:
            fractions.update(B_FRACTIONS)
            continue
        try:
            fr = [float(v) for v in re.split(r"[/:]", spec)]
        except ValueError:
            fr = [float("nan")]
        if not all(0 < f <= 1 for f in fr):
            raise InputError(f"--families {t}: band fractions after '@' must be numbers in "
                             f"(0, 1] separated by '/', e.g. B@0.5/0.75/1")
        fractions.update(fr)
    if not rest:
        rest = None if any(t.startswith("+") for t in band) else ("none",)
    return rest, tuple(sorted(fractions))


def split_weighted(families) -> tuple[object, bool]:
    """``(families without Bw, weighted)``: strip the ``Bw`` / ``+Bw`` token of a ``--families``.

    ``+Bw`` asks for engine-weighted band-optimal candidates (:func:`weighted_candidates`)
    besides the closed-form families (all by default); bare ``Bw`` keeps only ``none``
    (and whatever else is named).  The rest goes to :func:`split_families`.
    """
    import re

    if families is None:
        return None, False
    if isinstance(families, str):
        families = [families]
    toks = [t for f in families for t in re.split(r"[\s;]+|,(?![^()]*\))", str(f)) if t]
    bw = [t for t in toks if re.fullmatch(r"\+?Bw", t, flags=re.IGNORECASE)]
    if not bw:
        return tuple(toks), False
    rest = tuple(t for t in toks if t not in bw)
    if not rest:
        rest = None if any(t.startswith("+") for t in bw) else ("none",)
    return rest, True


def families_spelling(base, fractions, weighted: bool = False) -> tuple[str, ...]:
    """Inverse of :func:`split_families` (what a :class:`Selection` and a lock file record)."""
    if weighted:
        return families_spelling(base, fractions) + ("+Bw",)
    if not fractions:
        return tuple(base or ())
    b = "+B" if tuple(fractions) == tuple(B_FRACTIONS) else \
        "+B@" + "/".join(f"{f:g}" for f in fractions)
    return (tuple(base) if base else ()) + (b,)


def band_candidates(x_max: float, max_order: int, fractions=(1.0,), exclude=()) -> tuple:
    """Band-optimal candidates ``Bm,n@(f x_max)`` of one delay, ``m in {0, n-1, n}``.

    ``n = 1..min(max_order, band_optimal.MAX_ORDER)`` and ``f`` in ``fractions``: the low-pass
    ``B0,n`` (the shape of ``T0,n``/``Pi0,n``), ``Bn-1,n`` (Padé's best low-pass numerator) and
    the all-pass ``Bn,n``.  Every fit is Hurwitz (checked by the fit; a fit that fails is left
    out) and cached (:func:`selector.band_optimal.fit_band`), so a search never refits.  Fits
    equal to an ``exclude`` function (same :attr:`Approximant.key`) or to an earlier fit are
    dropped.  Ordered by order, then by fraction.
    """
    from .band_optimal import band_optimal, round_band

    specs = ((m, n, round_band(float(f) * float(x_max)))
             for n in _band_orders(max_order) for f in fractions for m in sorted({0, n - 1, n}))
    return _distinct_fits(band_optimal, specs, exclude)


def _band_orders(max_order: int) -> range:
    from .band_optimal import MAX_ORDER
    return range(1, min(int(max_order), MAX_ORDER) + 1)


def _distinct_fits(fit, specs, exclude=()) -> tuple:
    """``fit(m, n, band)`` for each spec, leaving out non-Hurwitz fits and repeated functions."""
    seen = set(exclude)
    out = []
    for m, n, band in specs:
        try:
            a = fit(m, n, band)
        except NumericalError:      # not Hurwitz: never offered
            continue
        if a.rhp_poles or a.key in seen:
            continue
        seen.add(a.key)
        out.append(a)
    return tuple(out)


def sensitivity_weights(ev: LowRankEvaluator, slot: int, x_max: float) -> np.ndarray:
    """Engine sensitivity to slot ``slot``'s delay factor, sampled for :func:`fit_weighted`.

    To first order in ``Δ = F - e^{-jωτ}`` (the Woodbury form of :class:`LowRankEvaluator` at
    ``Δ = 0``), channel ``c`` changes by ``dW_c = -sum_{l in slot} P_ref[c, l] Y_ref[l, c] Δ``,
    so the relative gain error is about ``w(ωτ) |Δ|`` with
    ``w = max_c |sum_l P_ref[c, l] Y_ref[l, c]| / max(|W_e,c|, floor)``.  Sampled at
    ``x = x_max * linspace(0, 1, WEIGHT_POINTS)`` (``f = x / (2 pi tau)``, linear
    interpolation on the scoring grid), floored at 1e-3 of its maximum (the fit needs w > 0).
    """
    from .band_optimal import WEIGHT_POINTS

    sl = ev.slots[slot]
    links = list(sl.links)
    d = np.einsum("fcl,flc->fc", ev._Po[:, :, links], ev._Y[:, links, :])
    w = np.max(np.abs(d) / ev._denom, axis=1)                       # (nf,)
    x = np.linspace(0.0, x_max, WEIGHT_POINTS)
    wx = np.interp(x / (2 * np.pi * sl.tau), ev.f_hz, w)
    if not (np.all(np.isfinite(wx)) and wx.max() > 0):
        raise NumericalError(f"delay '{sl.label}': the engine sensitivity to it is zero or not "
                             "finite on the band; +Bw cannot weight its fit")
    return np.maximum(wx, 1e-3 * wx.max())


def weighted_candidates(x_max: float, max_order: int, weights, exclude=()) -> tuple:
    """Engine-weighted band-optimal candidates ``Bwm,n@x_max#tag``, ``m in {0, n-1, n}``.

    Like :func:`band_candidates` (full band only) with the fits of
    :func:`selector.band_optimal.fit_weighted` for the given weight samples.
    """
    from .band_optimal import band_optimal_weighted, round_band

    band = round_band(float(x_max))
    specs = ((m, n, band) for n in _band_orders(max_order) for m in sorted({0, n - 1, n}))
    return _distinct_fits(lambda m, n, b: band_optimal_weighted(m, n, b, weights), specs, exclude)


# --- the problem -------------------------------------------------------------------------------
class Problem:
    """A scoring problem: engine, band, tolerance, metric, candidate sets and the evaluator.

    Parameters
    ----------
    engine : Engine
    fmax : float, optional
        Band top (Hz); default the engine file's ``selection: fmax``.
    tolerance : float, optional
        Default the file's ``selection: tolerance``, else 0.05.
    metric, floor, reference :
        See :class:`LowRankEvaluator` and :func:`parse_reference` (``"exact"``, ``"pade:N"``).
    max_order : int
        Highest candidate order (states per link).
    families : str or sequence of str, optional
        Candidate families (:func:`selector.approximants.candidates`); ``none`` is always a
        candidate (dropping a delay).  ``B`` / ``+B`` / ``+B@0.5/1`` add band-optimal candidates
        fitted per slot on (fractions of) its delay's band 2 pi fmax tau
        (:func:`split_families`, :func:`band_candidates`); they follow the common ones in
        :attr:`slot_candidates`, and :attr:`candidates` keeps the common ones only.
    per_link : bool
        One choice per link instead of per delay.
    f_hz : array_like, optional
        Scoring grid (default :func:`band_grid`).
    solve : callable, optional
        Replacement of :func:`selector.evaluate.reference_solve` (cached, :mod:`selector.batch`).
    """

    def __init__(self, engine: Engine, fmax: float | None = None, *, tolerance: float | None = None,
                 metric: str | None = None, floor: float | None = None,
                 reference: str | None = None, max_order: int | None = None, families=None,
                 per_link: bool = False, f_hz=None, channels: Sequence[str] | None = None,
                 solve=None):
        from .approximants import approximant, candidates

        d = engine.defaults
        where = engine.source or engine.name
        fmax = d.get("fmax") if fmax is None else fmax
        if fmax is None:
            raise InputError(f"{where}: no band: give --fmax or 'selection: {{fmax: ...}}' in the file")
        self.fmax = _positive(fmax, "fmax", where)
        self.tolerance = _positive(d.get("tolerance", 0.05) if tolerance is None else tolerance,
                                   "tolerance", where)
        self.metric = str(d.get("metric", "modulus") if metric is None else metric)
        self.floor = float(d.get("floor", 0.0) if floor is None else floor)
        self.reference = reference_name(d.get("reference", "exact") if reference is None else reference)
        self.max_order = int(d.get("max_order", 6) if max_order is None else max_order)
        fam = d.get("families") if families is None else families
        fam_rest, weighted = split_weighted(fam)
        base, fractions = split_families(fam_rest)
        self.families = None if fam is None else families_spelling(base, fractions, weighted)
        #: engine-weighted ``Bw`` candidates asked for (``--families +Bw``)
        self.weighted = weighted
        self.per_link = bool(per_link)
        self.engine = engine
        self.slots: tuple[Slot, ...] = slots_of(engine, per_link)
        cands = list(candidates(self.max_order, base))
        if not any(a.name == "none" for a in cands):
            cands.insert(0, approximant("none"))
        #: closed-form candidates, the same for every slot (first in each slot's list)
        self.candidates = tuple(cands)
        #: ``B`` band fractions in use (empty without ``+B``)
        self.band_fractions = fractions
        t0 = time.perf_counter()
        keys = {a.key for a in cands}
        fitted: dict[float, tuple] = {}       # per delay value: slots of one delay share fits
        for s in self.slots:
            if fractions and s.tau not in fitted:
                fitted[s.tau] = band_candidates(2 * np.pi * self.fmax * s.tau, self.max_order,
                                                self.band_fractions, keys)
        self.f_hz = band_grid(self.fmax) if f_hz is None else np.asarray(f_hz, float)
        slot_cands = [self.candidates + fitted.get(s.tau, ()) for s in self.slots]
        ev = LowRankEvaluator(engine, self.f_hz, self.slots, slot_cands,
                              reference=parse_reference(self.reference),
                              metric=self.metric, floor=self.floor, channels=channels,
                              solve=solve)
        if weighted:     # per slot: its links' sensitivity (the reference solve is reused)
            for i, s in enumerate(self.slots):
                x_max = 2 * np.pi * self.fmax * s.tau
                slot_cands[i] = slot_cands[i] + weighted_candidates(
                    x_max, self.max_order, sensitivity_weights(ev, i, x_max),
                    {a.key for a in slot_cands[i]})
            ev = ev.with_candidates(slot_cands)
        #: seconds spent fitting ``B`` candidates (0 when cached or not asked for)
        self.fit_seconds = time.perf_counter() - t0
        #: per slot: the common candidates, then the slot's band-optimal ones
        self.slot_candidates = tuple(slot_cands)
        self.costs = tuple(np.array([a.order * len(s.links) for a in c], int)
                           for s, c in zip(self.slots, self.slot_candidates))
        self.evaluator = ev
        self.channels = self.evaluator.channels

    # -- rows <-> maps --
    def cost(self, row) -> int:
        return int(sum(c[i] for c, i in zip(self.costs, row)))

    def picked(self, row) -> list:
        """The approximant objects of a row, one per slot."""
        return [c[i] for c, i in zip(self.slot_candidates, row)]

    def names(self, row) -> dict[str, str]:
        return {s.label: a.name for s, a in zip(self.slots, self.picked(row))}

    def selection_map(self, row) -> dict:
        return {s.key: a.name for s, a in zip(self.slots, self.picked(row))}

    def choices(self, row) -> tuple[Choice, ...]:
        return tuple(Choice(s.label, s.key, a.name, a.order, len(s.links), s.tau)
                     for s, a in zip(self.slots, self.picked(row)))

    # -- scoring any selection map --
    def score(self, selection: Mapping):
        """Refined per-channel maxima of any selection map ``{delay or Link: name}``.

        Returns ``(choices, per_channel (nch,), at_hz (nch,))``; approximants need not be
        among the candidates (lock files, comparisons).
        """
        from .approximants import approximant

        picked = []
        for s in self.slots:
            name = selection.get(s.key) if s.key in selection else (
                selection.get(s.delay) if isinstance(s.key, Link) else None)
            if name is None:
                raise InputError(f"no approximant given for delay '{s.label}'")
            if isinstance(name, str) and name.startswith("Bw"):
                # engine-weighted fits are re-created from the engine, not from the name
                own = [a for a in self.slot_candidates[len(picked)] if a.name == name]
                if not own:
                    raise InputError(f"delay '{s.label}': {name} is an engine-weighted fit that "
                                     f"this model does not reproduce (needs --families +Bw and "
                                     f"the same engine, fmax, metric and floor)")
                picked.append(own[0])
                continue
            picked.append(approximant(name) if isinstance(name, str) else name)
        # the problem's reference solve and gains, one candidate per slot
        ev = self.evaluator.with_candidates([[a] for a in picked])
        per, at = ev.refine(np.zeros(len(self.slots), int))
        choices = tuple(Choice(s.label, s.key, a.name, a.order, len(s.links), s.tau)
                        for s, a in zip(self.slots, picked))
        return choices, per, at

    def gain_error(self, per, at) -> dict[str, ChannelError]:
        return {c: ChannelError(float(p), float(f)) for c, p, f in zip(self.channels, per, at)}


def _positive(value, what, where) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        v = float("nan")
    if not (np.isfinite(v) and v > 0):
        raise InputError(f"{where}: {what} must be a positive number, got {value!r}")
    return v


# --- enumeration by cost ------------------------------------------------------------------------
class _Levels:
    """Combinations grouped by exact total cost, enumerated in blocks (no Python loop per row)."""

    def __init__(self, costs: Sequence[np.ndarray]):
        self.costs = [np.asarray(c, int) for c in costs]
        n = len(self.costs)
        # group candidates of each slot by cost: {cost: candidate indices}
        self.groups = [{int(v): np.flatnonzero(c == v) for v in np.unique(c)} for c in self.costs]
        # count[i][r]: combinations of slots i.. with total cost r (Python ints: no overflow)
        self.count: list[dict[int, int]] = [dict() for _ in range(n + 1)]
        self.count[n] = {0: 1}
        for i in range(n - 1, -1, -1):
            acc: dict[int, int] = {}
            for v, idx in self.groups[i].items():
                for r, k in self.count[i + 1].items():
                    acc[v + r] = acc.get(v + r, 0) + len(idx) * k
            self.count[i] = acc
        self._memo: dict[tuple[int, int], np.ndarray] = {}

    @property
    def levels(self) -> list[int]:
        return sorted(self.count[0])

    def size(self, total: int) -> int:
        return self.count[0].get(total, 0)

    def total(self) -> int:
        return sum(self.count[0].values())

    def _all(self, i: int, total: int) -> np.ndarray:
        n = len(self.costs)
        if i == n:
            return np.zeros((1, 0), int)
        key = (i, total)
        if key in self._memo:
            return self._memo[key]
        parts = []
        for v, idx in self.groups[i].items():
            r = total - v
            if self.count[i + 1].get(r, 0):
                sub = self._all(i + 1, r)
                parts.append(np.column_stack([np.repeat(idx, len(sub)),
                                              np.tile(sub, (len(idx), 1))]))
        out = np.concatenate(parts) if parts else np.zeros((0, n - i), int)
        if out.size < 1 << 18:
            self._memo[key] = out
        return out

    def blocks(self, total: int, i: int = 0, chunk: int = _CHUNK):
        """Yield arrays of candidate-index rows (slots i..) with exact cost ``total``."""
        k = self.count[i].get(total, 0)
        if not k:
            return
        if k <= chunk or i == len(self.costs) - 1:
            yield self._all(i, total)
            return
        for v, idx in self.groups[i].items():
            r = total - v
            if self.count[i + 1].get(r, 0):
                for c in idx:
                    for sub in self.blocks(r, i + 1, chunk):
                        yield np.column_stack([np.full(len(sub), c), sub])


# --- one level -----------------------------------------------------------------------------------
@dataclass
class _Scored:
    row: np.ndarray
    grid_max: float          # max over the full grid (lower bound of the true max)


class _Screen:
    """Witness frequencies: grid points where recent combinations failed (screening first)."""

    def __init__(self, nf: int):
        self.hits = np.zeros(nf)
        self.hits[np.linspace(0, nf - 1, 6).astype(int)] = 0.5
        self.sub = np.unique(np.concatenate([np.arange(0, nf, 6), [nf - 1]]))

    def witness(self, k: int = _N_WITNESS) -> np.ndarray:
        return np.sort(np.argsort(self.hits)[::-1][:k])

    def stages(self):
        """Frequency subsets to screen on, cheapest first."""
        return (self.witness(2), self.witness(), self.sub)

    def record(self, idx: np.ndarray):
        np.add.at(self.hits, idx, 1.0)
        self.hits *= 0.999


def _score_level(ev: LowRankEvaluator, blocks, tol: float, screen: _Screen | None, bar):
    """Score every combination of a level.

    Returns ``(feasible, best, n)``: grid-feasible combinations (grid max <= tol), the
    combination with the smallest grid max, and the number scored.  Screening discards a row
    only when some grid value exceeds ``tol``; the level's best is then found among the
    discarded rows by branch and bound on the same lower bounds (for the Pareto front).
    """
    feasible: list[_Scored] = []
    best = _Scored(None, np.inf)
    pending_rows, pending_lb = [], []
    n = 0

    def full(rows):
        nonlocal best
        m, per, arg = ev.max_errors(rows)
        ok = m <= tol
        if screen is not None and (~ok).any():
            screen.record(arg[~ok, per[~ok].argmax(axis=1)])
        for r, v in zip(rows[ok], m[ok]):
            feasible.append(_Scored(r, float(v)))
        j = int(np.argmin(m))
        if m[j] < best.grid_max:
            best = _Scored(rows[j], float(m[j]))
        return m

    for rows in blocks:
        n += len(rows)
        if bar is not None:
            bar.update(len(rows))
        if screen is None:
            full(rows)
            continue
        lb = np.zeros(len(rows))
        alive = np.arange(len(rows))
        for idx in screen.stages():
            if not len(alive):
                break
            m, per, arg = ev.max_errors(rows[alive], idx)
            lb[alive] = m
            dead = m > tol
            if dead.any():
                screen.record(idx[arg[dead, per[dead].argmax(axis=1)]])
            alive = alive[~dead]
        if len(alive):
            full(rows[alive])
        dead = np.ones(len(rows), bool)
        dead[alive] = False
        keep = dead & (lb < best.grid_max)
        if keep.any():
            pending_rows.append(rows[keep])
            pending_lb.append(lb[keep])
    if not pending_rows:
        return feasible, best, n
    # The level's best among the discarded rows: tighten lower bounds stage by stage, in
    # increasing bound order, dropping rows whose bound reaches the best full maximum so far.
    rows = np.concatenate(pending_rows)
    lb = np.concatenate(pending_lb)
    order = np.argsort(lb)
    rows, lb = rows[order], lb[order]
    if not np.isfinite(best.grid_max):
        full(rows[:1])
        rows, lb = rows[1:], lb[1:]
    for idx in screen.stages()[1:] + (None,):
        keep = lb < best.grid_max
        rows, lb = rows[keep], lb[keep]
        order = np.argsort(lb)
        rows, lb = rows[order], lb[order]
        step = 32 if idx is None else 512
        for a in range(0, len(rows), step):
            if lb[a] >= best.grid_max:
                break
            sl = slice(a, min(len(rows), a + step))
            m = full(rows[sl]) if idx is None else ev.max_errors(rows[sl], idx)[0]
            lb[sl] = np.maximum(lb[sl], m)
    return feasible, best, n


class _LevelScan:
    """Levels ``>= start`` in increasing cost, each scored by :func:`_score_level`.

    Iterating yields ``(level, feasible, best)``.  Afterwards: ``evaluated`` (rows scored),
    ``searched_up_to`` (every level up to it was scored; ``start - 1`` before any; None when
    the iteration ran through every level) and ``budget_hit`` (stopped before a level that
    would have scored more than ``budget`` rows in all).  Shared by :func:`search` and the
    robust search (:mod:`selector.batch`).
    """

    def __init__(self, ev, levels: "_Levels", tol: float, screen, bar, budget: int,
                 start: int = 0):
        self.ev, self.lv, self.tol, self.screen, self.bar = ev, levels, tol, screen, bar
        self.budget, self.start = budget, start
        self.evaluated, self.searched_up_to, self.budget_hit = 0, start - 1, False

    def __iter__(self):
        for level in self.lv.levels:
            if level < self.start:
                continue
            if self.evaluated + self.lv.size(level) > self.budget:
                self.budget_hit = True
                return
            feasible, best, n = _score_level(self.ev, self.lv.blocks(level), self.tol,
                                             self.screen, self.bar)
            self.evaluated += n
            self.searched_up_to = level
            yield level, feasible, best
        self.searched_up_to = None          # reached only when the caller did not stop early


def _by_true_error(ev: LowRankEvaluator, scored: Sequence[_Scored]):
    """Yield ``(row, per_channel, at_hz)`` in increasing refined max error.

    Lazy branch and bound: the grid max is a lower bound of the refined one, so a row is
    refined only when its grid max is below the smallest refined value not yet yielded.
    """
    heap = [(s.grid_max, k) for k, s in enumerate(scored)]
    heapq.heapify(heap)
    done: list = []                                   # (refined max, k, per, at)
    while heap or done:
        if heap and (not done or heap[0][0] < done[0][0]):
            _, k = heapq.heappop(heap)
            per, at = ev.refine(scored[k].row)
            heapq.heappush(done, (float(per.max()), k, per, at))
            continue
        v, k, per, at = heapq.heappop(done)
        yield scored[k].row, per, at


# --- the search ---------------------------------------------------------------------------------
def search(engine: Engine, fmax: float | None = None, *, tolerance: float | None = None,
           metric: str | None = None, floor: float | None = None, reference: str | None = None,
           max_order: int | None = None, families=None, per_link: bool = False,
           exhaustive: bool = False, accept: Callable[[dict], bool] | None = None,
           budget: int = DEFAULT_BUDGET, progress: bool = False, compare: bool = True,
           phase_tol: float = 15.0, amp_tol: float = 0.05, f_hz=None,
           problem: Problem | None = None) -> Selection:
    """The combination with the fewest added states whose gain error is within tolerance.

    Parameters
    ----------
    engine : Engine
    fmax, tolerance, metric, floor, reference, max_order, families, per_link :
        The scoring problem, see :class:`Problem` (defaults from the file's ``selection:``).
    exhaustive : bool
        Score every combination on the full grid (no screening, no early stop), and give the
        whole Pareto front.  Same answer, slower.
    accept : callable, optional
        A second acceptance criterion ``accept(selection_map) -> bool`` (e.g. the spectrum
        check of ``--modes-tol``), called in order of increasing error on the gain-feasible
        combinations of the current level before one is accepted; when it rejects all of them
        the search goes on to the next level.
    budget : int
        Give up (and say so) before scoring more combinations than this.
    progress : bool
        A tqdm bar on stderr, shown only when the search runs over 2 s.
    compare : bool
        Also score the comparison choices (all-``none``, all-``P1,1``, all-``T0,1``, the
        per-delay preliminary choice for ``phase_tol`` degrees and ``amp_tol``).

    Returns
    -------
    Selection
        ``feasible=False`` (with the best combination found) when none passes.
    """
    t0 = time.perf_counter()
    P = problem or Problem(engine, fmax, tolerance=tolerance, metric=metric, floor=floor,
                           reference=reference, max_order=max_order, families=families,
                           per_link=per_link, f_hz=f_hz)
    ev, tol = P.evaluator, P.tolerance
    lv = _Levels(P.costs)
    warnings: list[str] = []
    if exhaustive and lv.total() > budget:
        raise InputError(f"--exhaustive would score {lv.total()} combinations, more than the "
                         f"budget {budget}; lower --max-order or narrow --families")
    screen = None if exhaustive else _Screen(len(P.f_hz))
    bar = None
    if progress:
        from tqdm import tqdm
        bar = tqdm(desc="combinations", unit="comb", delay=2.0, file=sys.stderr, leave=False)

    winner = None                      # (row, per, at)
    pareto: list[ParetoPoint] = []
    best_found = None                  # (refined max, row, per, at)
    scan = _LevelScan(ev, lv, tol, screen, bar, budget)
    try:
        for level, feasible, best in scan:
            rep = None
            if winner is None:
                for row, per, at in _by_true_error(ev, feasible):
                    if per.max() > tol:
                        break                  # refined values increase: none left feasible
                    if accept is None or accept(P.selection_map(row)):
                        winner = (row, per, at)
                        rep = winner
                        break
            if rep is None and best.row is not None:
                per, at = ev.refine(best.row)
                rep = (best.row, per, at)
            if rep is not None:
                err = float(rep[1].max())
                if not pareto or err < pareto[-1].max_error:
                    pareto.append(ParetoPoint(level, err, P.names(rep[0])))
                if best_found is None or err < best_found[0]:
                    best_found = (err, *rep)
            if winner is not None and not exhaustive:
                break
    finally:
        if bar is not None:
            bar.close()
    evaluated, searched_up_to = scan.evaluated, scan.searched_up_to
    if scan.budget_hit:
        warnings.append(f"search stopped at the budget of {budget} combinations: " + (
            f"every combination with at most {searched_up_to} added states was checked, "
            "larger ones were not" if searched_up_to >= 0 else "no combination was checked"))

    if best_found is None:
        raise InputError(f"the budget {budget} does not cover a single level; raise --budget")
    chosen = winner if winner is not None else best_found[1:]
    row, per, at = chosen
    if P.fit_seconds > 1.0:
        n_b = sum(len(c) - len(P.candidates) for c in P.slot_candidates)
        warnings.append(f"fitting the band-optimal candidates ({n_b} over {len(P.slots)} slots) "
                        f"took {P.fit_seconds:.1f} s (cached in this process; set "
                        "SELECTOR_CACHE_DIR to keep the fits on disk)")
    for a in set(P.picked(row)):
        if a.rhp_poles:
            warnings.append(f"{a.name} has {a.rhp_poles} right-half-plane pole(s): the "
                            "approximated system cannot be integrated in time as is")
    comparisons = _comparisons(P, phase_tol, amp_tol, warnings) if compare else ()
    return Selection(
        engine=engine.name, source=str(engine.source), fmax_hz=P.fmax, tolerance=tol,
        metric=P.metric, reference=P.reference, floor=P.floor, per_link=P.per_link,
        choices=P.choices(row), feasible=winner is not None, max_error=float(per.max()),
        gain_error=P.gain_error(per, at), base_states=int(np.linalg.matrix_rank(engine.D)),
        pareto=tuple(pareto), evaluated=evaluated, elapsed_s=time.perf_counter() - t0,
        exhaustive=exhaustive, searched_up_to=searched_up_to, max_order=P.max_order,
        families=P.families, comparisons=comparisons, gas_paths=gas_path_rules(engine, P.fmax),
        warnings=tuple(warnings))


# --- comparisons ---------------------------------------------------------------------------------
def gas_path_rules(engine: Engine, fmax: float) -> tuple[GasPathRule, ...]:
    """The 10 % rule ``τ + τ' < 0.1/fmax`` for each gas path of the engine."""
    return tuple(GasPathRule(name, tuple(ds), float(sum(engine.delays[d] for d in ds)), 0.1 / fmax)
                 for name, ds in engine.gas_paths.items())


def preliminary_map(engine: Engine, fmax: float, phase_tol: float = 15.0, amp_tol: float = 0.05,
                    max_order: int = 6, families=None) -> dict[str, str]:
    """Per-delay phase-chart choice (paper §4 step 1): the lowest-order approximant whose
    amplitude and phase errors on ``[0, 2π fmax τ]`` are within tolerance
    (:func:`selector.approximants.accuracy.preliminary_choice`).  With ``B`` in ``families``
    the delay's band-optimal candidates (:func:`band_candidates`) compete.

    Raises InputError naming the delay when no candidate up to ``max_order`` is accurate enough.
    """
    from .approximants import candidates
    from .approximants.accuracy import preliminary_choice

    # engine-weighted Bw fits need the engine's sensitivity: not part of the per-delay chart
    base, fractions = split_families(split_weighted(families)[0])
    common = candidates(max_order, base)
    out = {}
    for name, tau in engine.delays.items():
        if engine.links_of(name):
            extra = band_candidates(2 * np.pi * fmax * tau, max_order, fractions,
                                    {a.key for a in common}) if fractions else ()
            pool = list(common) + list(extra)
            # The choice is the best of the lowest feasible order and every candidate is
            # scored on its own: scoring order by order and stopping at the first order with a
            # feasible one gives the same choice at a fraction of the cost.
            for n in sorted({a.order for a in pool}):
                pc = preliminary_choice(tau, fmax, amp_tol, phase_tol, max_order=max_order,
                                        candidates=[a for a in pool if a.order == n])
                if pc.best is not None:
                    break
            if pc.best is None:
                raise InputError(f"delay '{name}' (tau = {tau:g} s): no approximant up to order "
                                 f"{max_order} is within {phase_tol:g} deg and {amp_tol:g}")
            out[name] = pc.best
    return out


def _comparisons(P: Problem, phase_tol: float, amp_tol: float, warnings: list) -> tuple:
    delays = sorted({s.delay for s in P.slots}, key=list(P.engine.delays).index)
    fixed = [("all none", {d: "none" for d in delays}),
             ("all P1,1", {d: "P1,1" for d in delays}),
             ("all T0,1", {d: "T0,1" for d in delays})]
    try:
        fixed.append((f"preliminary ({phase_tol:g} deg, {amp_tol:g})",
                      preliminary_map(P.engine, P.fmax, phase_tol, amp_tol, P.max_order,
                                      P.families)))
    except InputError as exc:     # a delay with no approximant within tolerance
        warnings.append(f"no preliminary choice: {exc}")
    out = []
    for label, sel in fixed:
        choices, per, at = P.score(sel)
        out.append(Comparison(label, {c.delay: c.approximant for c in choices},
                              sum(c.added_states for c in choices), float(per.max()),
                              P.gain_error(per, at), bool(per.max() <= P.tolerance)))
    return tuple(out)
