"""Cheap approximant sets for many delays: sequential MILP on a linearized error, verified exactly.

The level scan (:func:`selector.search.search`) proves minimality but scores every combination
of every level below the answer, out of reach beyond ~10 delays.  :func:`milp_search` is an
*upper-bound* search: the cheapest set it finds within a wall-time limit, every set it returns
or records verified EXACTLY (the evaluator on its full grid, then
:meth:`~selector.evaluate.LowRankEvaluator.refine` for the true maximum of the continuous
curve, then the problem's ``accept``).  It proves nothing about minimality (a heuristic); the
lower bound is the exact scan's.

The linear model
----------------
Around a *center* set ``x0`` (gains ``W0``), every single-slot change ``(i, c)`` (slot ``i``
set to candidate ``c``, the others kept) is scored EXACTLY at the *witness* frequencies (a
coarse subgrid, the center's error peaks, every frequency where an earlier proposal failed)
in one batched call of the evaluator: ``W_ic``.  A set changing several slots is predicted by
adding the single-change effects,

    modulus:  |W(x)| - |W_e| ≈ (|W0| - |W_e|) + sum_i (|W_{i x_i}| - |W0|),
    complex:  W(x) - W_e ≈ (W0 - W_e) + sum_i (W_{i x_i} - W0),

exact for every single change (a trust region of one slot is an exact 1-opt step on the
witness grid) and blind to the interactions of changed slots (the off-diagonal ``G Δ`` terms
of the Woodbury update).  With binary choice variables ``x_ic`` (one-hot per slot) the error
constraints ``|z| <= tol' d`` become linear rows

    Re(u z(x)) / d <= tol',    z(x) = base + sum_ic dz_ic x_ic,

with ``u = ±1`` for the modulus (both sides of ``| |W| - |W_e| | <= tol' d``) and, for the
complex metric, outer-approximation cuts of the disc (``u`` along a proposal's predicted
``z`` where it leaves the disc).  Rows are added lazily: the center's peaks and every row used
before (a pool), then, after each solve, the peaks where the solution's predicted error
exceeds ``tol' = tol (1 - margin)``; re-solve until the solution is model-feasible.  The MILP
(``scipy.optimize.milp``, HiGHS) minimizes the cost under a cap one below the incumbent, a
trust region (at most ``K`` slots changed) and no-good cuts; candidates whose effect on every
witness value is within ``merge * tol`` of a cheaper one are left out.  For ``K <= 2`` the
model is enumerated instead (no MILP).

The loop
--------
1. Start: the cheapest feasible *uniform* set (one family, numerator and denominator order on
   every slot), else the uniform set closest to feasible (the MILP then looks for any set).
2. Propose, verify exactly.  Feasible: the new incumbent and center, ``K`` doubled (at least 3).
   Failing at frequencies the model did not have: add them, re-solve.  Failing where the
   model had them (the interactions): no-good cut, ``K`` halved.  Nothing cheaper within a
   small ``K``: once more with every slot free.
3. Stuck: *repair* rounds centered on the cheaper failed proposals closest to feasible (the
   model around one is exact for its own single changes), exact 2-slot descent (every cheaper
   pair of changes, model-ranked, screened exactly), a large-neighbourhood step (three slots
   freed, their cheaper combinations screened exactly with the others fixed), *kicks* (three
   random slots made more accurate, then a MILP round from there).
4. Stop when none of them improves (``stopped_by="none"``) or at the time limit (``"time"``).

Deterministic for a given ``seed`` as long as the time limit does not cut a step (HiGHS is
deterministic; the random choices come from ``numpy.random.default_rng(seed)``).

Robust problems
---------------
One combination for several engine variants: the problem is a list of :class:`Part` objects, each an
evaluator, the columns of the combination row it reads (``cols``) and a tolerance scale
(``errors * scale <= tol``).  The model needs per part only ``gains(rows, idx)``, ``We`` and
``denom``: its rows are the union of the parts' rows (every witness frequency of every part),
the exact verdict the worst over parts.  :func:`parts_of` reads them from the problem
(``problem.parts``, or an evaluator with ``evs``/``cols``/``scale`` like the robust search's
worst-case wrapper, or a single evaluator).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Callable, Sequence

import numpy as np

#: The wall clock of the time limit (a module attribute so that studies can swap it).
_clock = time.perf_counter

#: Most one- or two-slot changes enumerated in place of a MILP (trust region <= 2).
_ENUMERATE_MAX = 400_000

#: Single-change and screening rows per evaluator call.
_CHUNK = 2048


# --- problem parts -------------------------------------------------------------------------------
@dataclass(frozen=True)
class Part:
    """One evaluator of a (robust) problem.

    Attributes
    ----------
    evaluator : LowRankEvaluator
        Provides ``gains(rows, idx)``, ``max_errors(rows, idx)``, ``refine(row)``, ``We``,
        ``denom`` (or ``_denom``), ``f_hz``, ``metric``, ``channels``.
    cols : ndarray of int
        Columns of the combination row that are this evaluator's slots, in its slot order.
    scale : float
        Errors are multiplied by it before comparing with the tolerance (``tol / tol_v``).
    """

    evaluator: object
    cols: np.ndarray
    scale: float = 1.0

    @property
    def denom(self) -> np.ndarray:
        """The error denominator ``d`` (nf, nch) of the evaluator."""
        d = getattr(self.evaluator, "denom", None)
        return self.evaluator._denom if d is None else d


def parts_of(problem) -> tuple[Part, ...]:
    """The :class:`Part` list of a problem (see the module docstring, *Robust problems*).

    Examples
    --------
    >>> from selector.model import load_engine
    >>> from selector.search import Problem
    >>> P = Problem(load_engine("engines/gas_generator.yaml"))
    >>> [(len(p.cols), p.scale) for p in parts_of(P)]
    [(2, 1.0)]
    """
    if getattr(problem, "parts", None) is not None:
        return tuple(problem.parts)
    ev = problem.evaluator
    if hasattr(ev, "evs"):
        return tuple(Part(e, np.asarray(c, int), float(s))
                     for e, c, s in zip(ev.evs, ev.cols, ev.scale))
    return (Part(ev, np.arange(len(problem.slot_candidates)), 1.0),)


# --- results -------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Bound:
    """One improvement of the upper bound: at ``elapsed_s``, a verified set of ``cost`` states
    with true max error ``max_error``, found by ``how``."""

    elapsed_s: float
    cost: int
    max_error: float
    how: str


@dataclass(frozen=True)
class MilpOutcome:
    """Result of :func:`milp_search`.

    Attributes
    ----------
    row : ndarray of int or None
        Candidate indices of the best verified set (None: no feasible set found).
    per_channel, at_hz : ndarray or None
        Its refined max errors per channel (scaled, concatenated over parts) and where (Hz).
    cost : int or None
        Its added states.
    max_error : float
        ``per_channel.max()`` (inf without a set).
    evaluated : int
        Combinations scored by the evaluator (single changes, proposals, screened rows).
    milps : int
        MILPs solved.
    elapsed_s : float
    history : tuple of Bound
        The upper bound over time, first the start.
    stopped_by : str
        ``"none"`` (no strategy improved any more) or ``"time"``.
    """

    row: np.ndarray | None
    per_channel: np.ndarray | None
    at_hz: np.ndarray | None
    cost: int | None
    max_error: float
    evaluated: int
    milps: int
    elapsed_s: float
    history: tuple[Bound, ...] = field(default=())
    stopped_by: str = "none"

    @property
    def feasible(self) -> bool:
        return self.row is not None


@dataclass(frozen=True)
class MilpSettings:
    """Tuning of :func:`milp_search` (the defaults are what the benchmarks measured best).

    Attributes
    ----------
    margin : float
        The model's tolerance is ``tol (1 - margin)``.
    n_coarse : int
        Points of the coarse witness subgrid (plus the center's peaks and learned failures).
    merge : float
        MILP columns: a candidate is left out when a kept one of no larger cost changes every
        witness value by less than ``merge * tol``.
    gap : float
        Relative MIP gap of HiGHS (a proposal need not be the model's optimum).
    milp_time : float
        Time cap of one MILP solve (s).
    error_term : bool
        Minimize ``cost + t/(2 tol)`` (``t`` the predicted max error) instead of the cost.
    max_fail : int
        Model failures (proposals failing where the model had the frequency) at one center
        before it is given up.
    max_repairs : int
        Repair rounds (re-centered on failed proposals) per stuck incumbent.
    repair_k : int
        Trust region of a repair round (slots changed).
    pair_rows, lns_rows : int
        Rows screened exactly per pair descent / per freed subset.
    lns_slots, lns_subsets : int
        Slots freed by a large-neighbourhood step; subsets tried per stuck incumbent.
    max_kicks, kick_slots : int
        Kicks per stuck incumbent (0: stop when stuck); slots a kick changes.
    lp_rows : bool
        Seed the MILP's lazy rows with those the LP relaxation over every witness row holds
        at their bound.
    presolve : bool
        HiGHS presolve of the MILPs.
    probe : int
        Witness frequencies on which near-duplicate candidates (the ``merge`` rule) are found
        before the others are scored for one candidate of each group (0: score all).
    """

    margin: float = 0.0
    n_coarse: int = 60
    merge: float = 0.02
    gap: float = 0.1
    milp_time: float = 20.0
    error_term: bool = False
    max_fail: int = 5
    max_repairs: int = 8
    repair_k: int = 4
    pair_rows: int = 4000
    lns_rows: int = 4000
    lns_slots: int = 3
    lns_subsets: int = 40
    max_kicks: int = 4
    kick_slots: int = 3
    lp_rows: bool = True
    probe: int = 16
    presolve: bool = True


# --- exact scoring ------------------------------------------------------------------------------
class _Exact:
    """Exact scores of combination rows over all parts (the evaluators on their full grids)."""

    def __init__(self, parts: Sequence[Part], tol: float):
        self.parts, self.tol = tuple(parts), float(tol)
        self.evaluated = 0

    def grid(self, row):
        """Per part: the full-grid error curves ``(nf_p, nch_p)`` of one row, scaled."""
        self.evaluated += 1
        return [p.evaluator.errors(np.asarray(row)[None, p.cols])[0] * p.scale for p in self.parts]

    def failures(self, curves, top: int = 3):
        """``(grid max, [(part, grid indices)])``: local maxima above the tolerance, the ``top``
        highest per channel (where a proposal fails)."""
        worst, out = 0.0, []
        for k, e in enumerate(curves):
            worst = max(worst, float(e.max()))
            bad = []
            for c in range(e.shape[1]):
                ec = e[:, c]
                if not ec.max() > self.tol:
                    continue
                left = np.concatenate([[-np.inf], ec[:-1]])
                right = np.concatenate([ec[1:], [-np.inf]])
                loc = np.flatnonzero((ec >= left) & (ec >= right) & (ec > self.tol))
                bad.extend(loc[np.argsort(ec[loc])[::-1][:top]].tolist())
                if not np.isfinite(ec).all():
                    bad.append(int(np.argmax(~np.isfinite(ec))))
            if bad:
                out.append((k, np.unique(bad)))
        return worst, out

    def refine(self, row):
        """Refined per-channel maxima (scaled) and where, concatenated over parts."""
        per, at = [], []
        for p in self.parts:
            a, b = p.evaluator.refine(np.asarray(row)[p.cols])
            per.append(a * p.scale)
            at.append(b)
        return np.concatenate(per), np.concatenate(at)

    def screen(self, rows, stages) -> np.ndarray:
        """Full-grid max error of each row, ``inf`` for rows discarded on a frequency subset.

        ``stages[k]`` are grid-index subsets per part, cheapest first; a row is dropped as soon
        as a subset value exceeds the tolerance (a lower bound of its maximum)."""
        rows = np.atleast_2d(rows)
        out = np.full(len(rows), np.inf)
        self.evaluated += len(rows)
        alive = np.arange(len(rows))
        for stage in list(stages) + [None]:
            m = np.zeros(len(alive))
            live = np.ones(len(alive), bool)
            for k, p in enumerate(self.parts):
                sel = np.flatnonzero(live)
                if not len(sel):
                    break
                idx = slice(None) if stage is None else stage[k]
                mk = np.concatenate([p.evaluator.max_errors(rows[alive[sel[a:a + _CHUNK]]][:, p.cols],
                                                            idx)[0]
                                     for a in range(0, len(sel), _CHUNK)]) * p.scale
                m[sel] = np.maximum(m[sel], mk)
                live[sel] = mk <= self.tol
            if stage is None:
                out[alive[live]] = m[live]
            alive = alive[live]
            if not len(alive):
                break
        return out


# --- the linear model around a center ------------------------------------------------------------
class _Model:
    """Exact single-slot changes of a center set at the witness frequencies (module docstring).

    Per part ``p``: ``fidx[p]`` (grid indices), ``base[p]`` (``|W0| - |W_e|`` or ``W0 - W_e``,
    shape (nfw, nch)), ``delta[p]`` (the single-change effects, (n_slots, cmax, nfw, nch);
    0 for the center's own candidate and for padding), ``scale_den[p] = denom / scale``.
    """

    def __init__(self, search: "_Search", center, fidx):
        self.S = search
        self.center = np.asarray(center, int)
        self._offer(search.valid)
        probe = search.cfg.probe
        if probe and any(len(f) > probe for f in fidx):
            # near-duplicate candidates (high orders all but exact on a short delay's band)
            # found on a few witness frequencies first: the rest is scored for one of each
            for k, f in enumerate(fidx):
                self.add(k, f[np.unique(np.linspace(0, len(f) - 1, min(len(f), probe)).astype(int))])
            self._offer(search._columns(self))
        for k, f in enumerate(fidx):
            self.add(k, f)

    def _offer(self, avail):
        """Restart the model with the candidates ``avail`` (n_slots, cmax) on offer."""
        self.avail = avail.copy()
        self.avail[np.arange(len(self.center)), self.center] = True
        sl, ca = np.nonzero(self.avail)
        keep = ca != self.center[sl]
        self._sl, self._ca = sl[keep], ca[keep]
        rows = np.repeat(self.center[None], len(self._sl), axis=0)
        rows[np.arange(len(self._sl)), self._sl] = self._ca
        self._rows = rows
        self.keep = None                 # MILP columns (search._columns), per witness set
        self.fidx = [np.zeros(0, int) for _ in self.S.parts]
        self.base = [None] * len(self.S.parts)
        self.delta = [None] * len(self.S.parts)
        self.den = [None] * len(self.S.parts)

    def add(self, k: int, idx) -> bool:
        """Add grid indices ``idx`` of part ``k`` to the witness set; False when none is new."""
        idx = np.setdiff1d(np.asarray(idx, int), self.fidx[k])
        if not len(idx):
            return False
        S, p = self.S, self.S.parts[k]
        ev = p.evaluator
        self.keep = None
        rows = np.concatenate([self.center[None], self._rows])
        W = np.concatenate([ev.gains(rows[a:a + _CHUNK][:, p.cols], idx)
                            for a in range(0, len(rows), _CHUNK)])          # (1 + nr, nf', nch)
        S.exact.evaluated += len(rows)
        W0, Wc = W[0], W[1:]
        We = ev.We[idx]
        n, cmax = S.valid.shape
        if S.metric == "modulus":
            base = np.abs(W0) - np.abs(We)
            d = np.abs(Wc) - np.abs(W0)[None]
            dt = np.zeros((n, cmax) + base.shape)
        else:
            base = W0 - We
            d = Wc - W0[None]
            dt = np.zeros((n, cmax) + base.shape, complex)
        d = np.where(np.isfinite(d), d, 1e6 * np.abs(We).max())   # a singular change: forbidden
        dt[self._sl, self._ca] = d
        den = p.denom[idx] / p.scale
        if self.base[k] is None:
            self.fidx[k], self.base[k], self.delta[k], self.den[k] = idx, base, dt, den
        else:
            order = np.argsort(np.concatenate([self.fidx[k], idx]))
            self.fidx[k] = np.concatenate([self.fidx[k], idx])[order]
            self.base[k] = np.concatenate([self.base[k], base])[order]
            self.delta[k] = np.concatenate([self.delta[k], dt], axis=2)[:, :, order]
            self.den[k] = np.concatenate([self.den[k], den])[order]
        return True

    def predict_z(self, rows, k: int) -> np.ndarray:
        """Predicted ``|W| - |W_e|`` (modulus) or ``W - W_e`` (complex) of rows at part ``k``'s
        witness frequencies, (nr, nfw, nch)."""
        rows = np.atleast_2d(rows)
        return self._sum(k, np.broadcast_to(np.arange(rows.shape[1]), rows.shape), rows)

    def _sum(self, k: int, slots, cands) -> np.ndarray:
        """``base + sum_m delta[slots[:, m], cands[:, m]]`` for part ``k``, (nr, nfw, nch)."""
        out = np.empty((len(cands),) + self.base[k].shape, self.base[k].dtype)
        step = max(1, (1 << 22) // max(1, self.base[k].size * cands.shape[1]))
        for a in range(0, len(cands), step):
            out[a:a + step] = self.base[k][None] + \
                self.delta[k][slots[a:a + step], cands[a:a + step]].sum(axis=1)
        return out

    def predicted_max(self, rows) -> np.ndarray:
        """Predicted max scaled error of each row over every part's witness frequencies."""
        rows = np.atleast_2d(rows)
        return self.changes_max(np.broadcast_to(np.arange(rows.shape[1]), rows.shape), rows)

    def changes_max(self, slots, cands) -> np.ndarray:
        """Predicted max scaled error of the center with ``slots[r, m]`` set to ``cands[r, m]``."""
        if not len(cands):
            return np.zeros(0)
        out = np.zeros(len(cands))
        for k in range(len(self.S.parts)):
            step = max(1, (1 << 20) // max(1, self.base[k].size))
            for a in range(0, len(cands), step):
                e = np.abs(self._sum(k, slots[a:a + step], cands[a:a + step])) / self.den[k][None]
                out[a:a + step] = np.maximum(out[a:a + step], e.reshape(len(e), -1).max(axis=1))
        return out


# --- the search -----------------------------------------------------------------------------------
@dataclass
class _Verdict:
    ok: bool
    grid_max: float
    failures: list                  # [(part, grid indices)] where the grid max exceeds tol
    per: np.ndarray | None = None   # refined, when the grid passed
    at: np.ndarray | None = None


class _Search:
    """State of one :func:`milp_search` run (incumbent, history, counters, caches)."""

    def __init__(self, problem, time_limit: float, seed: int, progress, cfg: "MilpSettings"):
        self.t0 = _clock()
        self.deadline = self.t0 + float(time_limit)
        self.P = problem
        self.parts = parts_of(problem)
        self.tol = float(problem.tolerance)
        self.metric = self.parts[0].evaluator.metric
        self.rng = np.random.default_rng(seed)
        self.progress = progress
        self.cfg = cfg
        cands = problem.slot_candidates
        n, cmax = len(cands), max(len(c) for c in cands)
        self.valid = np.zeros((n, cmax), bool)
        self.cost = np.zeros((n, cmax), int)
        for i, (c, k) in enumerate(zip(cands, problem.costs)):
            self.valid[i, :len(c)] = True
            self.cost[i, :len(c)] = np.asarray(k, int)
        self.cost[~self.valid] = 1 << 30
        self.n = n
        self.accept = getattr(problem, "accept", None)
        self.exact = _Exact(self.parts, self.tol)
        self.verdicts: dict[tuple, _Verdict] = {}
        self.learned = [set() for _ in self.parts]       # grid indices where proposals failed
        self.best = None                                  # (row, per, at, cost)
        self.history: list[Bound] = []
        self.milps = 0
        self.pool: dict[tuple, float] = {}               # failed proposals: grid max
        self.cut_pool: dict[tuple, tuple] = {}           # every model row used so far
        self.nogoods: list[np.ndarray] = []               # proposals the model cannot see fail

    # -- bookkeeping --
    def left(self) -> float:
        return self.deadline - _clock()

    def row_cost(self, row) -> int:
        return int(self.cost[np.arange(self.n), np.asarray(row)].sum())

    def bound(self) -> float:
        return np.inf if self.best is None else self.best[3]

    def verify(self, row, how: str) -> _Verdict:
        """Exact verdict on one row: full grid, then refined maxima, then ``accept``; a
        feasible row cheaper than the incumbent (or as cheap, with a smaller error) becomes
        the incumbent, recorded as found by ``how``."""
        key = tuple(int(v) for v in row)
        if key in self.verdicts:
            return self.verdicts[key]
        curves = self.exact.grid(row)
        gmax, fails = self.exact.failures(curves)
        if gmax > self.tol:
            v = _Verdict(False, gmax, fails)
        else:
            per, at = self.exact.refine(row)
            ok = bool(per.max() <= self.tol)
            if ok and self.accept is not None:
                ok = bool(self.accept(np.asarray(row, int)))
            v = _Verdict(ok, gmax, fails, per, at)
        self.verdicts[key] = v
        c = self.row_cost(row)
        if v.ok and (self.best is None or c < self.best[3] or (
                c == self.best[3] and v.per.max() < self.best[1].max())):
            self.best = (np.array(row, int), v.per, v.at, c)
            self.history.append(Bound(_clock() - self.t0, c, float(v.per.max()), how))
            if self.progress is not None:
                self.progress(self.history[-1])
        return v

    # -- witness frequencies --
    def witness(self, row) -> list[np.ndarray]:
        """A coarse subgrid, the local maxima of the row's error curves and learned failures."""
        curves = self.exact.grid(row)
        self.exact.evaluated -= 1
        out = []
        for k, (p, e) in enumerate(zip(self.parts, curves)):
            nf = len(p.evaluator.f_hz)
            coarse = np.unique(np.linspace(0, nf - 1, min(nf, self.cfg.n_coarse)).astype(int))
            peaks = []
            for c in range(e.shape[1]):
                ec = np.where(np.isfinite(e[:, c]), e[:, c], 1e300)
                left = np.concatenate([[-np.inf], ec[:-1]])
                right = np.concatenate([ec[1:], [-np.inf]])
                loc = np.flatnonzero((ec >= left) & (ec >= right))
                peaks.extend(loc[np.argsort(ec[loc])[::-1][:4]].tolist())
            out.append(np.unique(np.concatenate([coarse, peaks,
                                                 np.array(sorted(self.learned[k]), int)])))
        return out

    # -- the MILP --
    def propose(self, model: _Model, cuts: dict, cap: float, K: int, nogoods: list,
                rounds: int = 40):
        """Cheapest row that the model predicts within ``tol (1 - margin)``.

        ``cuts`` maps ``(part, grid index, channel, angle)`` to the unit ``u`` of the row
        ``Re(u z) <= tol' den`` (mutated: lazy rows are added where a solution's predicted
        error exceeds ``tol'``).  Returns ``(row, predicted max)`` or None.
        """
        from scipy.optimize import Bounds, LinearConstraint
        from scipy.sparse import coo_array

        if K <= 2:
            got = self._enumerate(model, cap, K, nogoods)
            if got is not False:
                return got
        keep = self._columns(model)
        sl, ca = np.nonzero(keep)
        nv = len(sl)
        var = -np.ones(keep.shape, int)
        var[sl, ca] = np.arange(nv)
        tol_eff = self.tol * (1.0 - self.cfg.margin)
        et = 1 if self.cfg.error_term else 0
        c = np.concatenate([self.cost[sl, ca].astype(float), [0.5 / self.tol] * et])
        integrality = np.concatenate([np.ones(nv), [0] * et])
        bounds = Bounds(np.zeros(nv + et), np.concatenate([np.ones(nv), [tol_eff] * et]))
        nc = nv + et
        fixed = [LinearConstraint(coo_array((np.ones(nv), (sl, np.arange(nv))),
                                            shape=(self.n, nc)), 1, 1)]
        if np.isfinite(cap):
            fixed.append(LinearConstraint(np.concatenate([c[:nv], [0] * et])[None], -np.inf, cap))
        if K < self.n:
            a = np.zeros(nc)
            a[var[np.arange(self.n), model.center]] = 1
            fixed.append(LinearConstraint(a[None], self.n - K, np.inf))
        ng = [r for r in nogoods if (var[np.arange(self.n), r] >= 0).all()]
        if ng:
            ng = np.asarray(ng)
            r = np.repeat(np.arange(len(ng)), self.n)
            fixed.append(LinearConstraint(
                coo_array((np.ones(ng.size), (r, var[np.tile(np.arange(self.n), len(ng)),
                                                    ng.ravel()])), shape=(len(ng), nc)),
                -np.inf, self.n - 1))
        # costs are integers and the error term is < 1/2: an absolute gap below 1/2 proves the
        # cost minimal without proving the error term minimal (which can take much longer)
        top = cap if np.isfinite(cap) else float(self.cost[keep].max()) * self.n
        gap = self.cfg.gap / (top + 1.0) if self.cfg.error_term else self.cfg.gap
        if self.cfg.lp_rows:
            self._lp_rows(model, cuts, sl, ca, c, integrality, bounds, fixed, tol_eff)
        for _ in range(rounds):
            cons = list(fixed)
            if cuts:
                A, b = self._cut_rows(model, list(cuts.values()), sl, ca, tol_eff)
                cons.append(LinearConstraint(A, -np.inf, b))
            left = self.left()
            if left <= 0:
                return None
            self.milps += 1
            xs = _solve(c, integrality, bounds, cons, max(0.05, min(self.cfg.milp_time, left)),
                        gap, self.cfg.presolve)
            if xs is None:
                return None
            x = xs[:nv] > 0.5
            row = np.empty(self.n, int)
            row[sl[x]] = ca[x]
            worst, added = 0.0, 0
            for k in range(len(self.parts)):
                z = model.predict_z(row, k)[0]                         # (nfw, nch)
                e = np.abs(z) / model.den[k]
                worst = max(worst, float(e.max()))
                for jj, ch in _peaks_above(e, tol_eff * (1 + 1e-7), 10):
                    added += self._add_cut(cuts, k, int(model.fidx[k][jj]), int(ch),
                                           z[jj, ch])
            if not added:
                return row, worst
        return None

    def _lp_rows(self, model: _Model, cuts: dict, sl, ca, c, integrality, bounds, fixed,
                 tol_eff):
        """Seed the lazy rows from the LP relaxation with EVERY witness row: the rows it
        holds at their bound are the ones the MILP's solution will likely press on (one LP
        instead of several MILP rounds that discover them one peak at a time)."""
        from scipy.optimize import LinearConstraint

        every = {}
        for k in range(len(self.parts)):
            z = model.base[k]
            for j in range(z.shape[0]):
                for ch in range(z.shape[1]):
                    if self.metric == "modulus":
                        units = (1.0, -1.0)
                    else:               # four directions, the first along the center's error
                        u0 = np.conj(z[j, ch]) / max(abs(z[j, ch]), 1e-300)
                        units = tuple(u0 * 1j ** q for q in range(4))
                    for u in units:
                        every[(k, int(model.fidx[k][j]), ch, round(float(np.angle(u)), 3))] = \
                            (k, int(model.fidx[k][j]), ch, u)
        keys = list(every)
        A, b = self._cut_rows(model, [every[q] for q in keys], sl, ca, tol_eff, keep_all=True)
        cons = list(fixed) + [LinearConstraint(A, -np.inf, b)]
        x = _solve(c, np.zeros_like(integrality), bounds, cons, max(0.05, self.left()), 0.0)
        if x is None:
            return
        tight = np.flatnonzero(A @ x >= b - 1e-7 * (1 + np.abs(b)))
        for i in tight:
            cuts.setdefault(keys[i], every[keys[i]])
            self.cut_pool.setdefault(keys[i], every[keys[i]])

    def _changes(self, model: _Model, cap: float, K: int):
        """Every change of one slot (``K = 1``) or of two slots (``K = 2``) of the center with
        cost <= ``cap``: ``(slots (nr, K), candidates (nr, K), costs (nr,))``."""
        x = model.center
        sl, ca = model._sl, model._ca
        dc = self.cost[sl, ca] - self.cost[sl, x[sl]]
        base = self.row_cost(x)
        if K == 1:
            m = np.flatnonzero(base + dc <= cap)
            return sl[m][:, None], ca[m][:, None], base + dc[m]
        a, b = np.triu_indices(len(sl), 1)
        m = (sl[a] != sl[b]) & (base + dc[a] + dc[b] <= cap)
        a, b = a[m], b[m]
        return np.stack([sl[a], sl[b]], 1), np.stack([ca[a], ca[b]], 1), base + dc[a] + dc[b]

    @staticmethod
    def _rows(center, slots, cands) -> np.ndarray:
        rows = np.repeat(np.asarray(center)[None], len(slots), axis=0)
        for j in range(slots.shape[1]):
            rows[np.arange(len(slots)), slots[:, j]] = cands[:, j]
        return rows

    def _enumerate(self, model: _Model, cap: float, K: int, nogoods):
        """:meth:`propose` for a trust region of one or two slots, by enumeration (the model
        of a single change is exact on the witness grid; no MILP needed).  ``False`` when
        there are too many pairs to enumerate (the MILP does it then)."""
        best = None
        bad = {tuple(int(i) for i in r) for r in nogoods}
        for k in range(1, K + 1):
            s, c, costs = self._changes(model, cap, k)
            if len(s) > _ENUMERATE_MAX:
                return False
            if not len(s):
                continue
            pred = model.changes_max(s, c)
            ok = np.flatnonzero(pred <= self.tol * (1.0 - self.cfg.margin) * (1 + 1e-9))
            for j in ok[np.lexsort((pred[ok], costs[ok]))]:
                row = self._rows(model.center, s[j:j + 1], c[j:j + 1])[0]
                if tuple(int(i) for i in row) not in bad:
                    if best is None or (costs[j], pred[j]) < (self.row_cost(best[0]), best[1]):
                        best = (row, float(pred[j]))
                    break
        return best

    def _add_cut(self, cuts: dict, k: int, f: int, ch: int, z) -> int:
        """Add the row ``Re(u z) <= tol' den`` with ``u`` along ``z``; 1 when it is new."""
        u = np.sign(z.real) if self.metric == "modulus" else np.conj(z) / max(abs(z), 1e-300)
        key = (k, f, ch, round(float(np.angle(u)), 3))
        if key in cuts:
            return 0
        cuts[key] = (k, f, ch, u)
        self.cut_pool[key] = (k, f, ch, u)
        self.learned[k].add(f)
        return 1

    def _columns(self, model: _Model) -> np.ndarray:
        """Candidates offered to the MILP: per slot, a candidate is left out when a kept one
        of no larger cost changes every witness value by less than ``merge * tol`` (near
        duplicates: high orders that are all but exact on the band); the center's stays."""
        if model.keep is not None:
            return model.keep
        keep = np.zeros(self.valid.shape, bool)
        d = np.concatenate([(model.delta[k] / model.den[k][None, None]).reshape(
            self.valid.shape + (-1,)) for k in range(len(self.parts))], axis=2)
        for i in range(self.n):
            cs = np.flatnonzero(model.avail[i])
            di = d[i, cs]
            diff = np.abs(di[:, None] - di[None]).max(axis=2)            # (C, C)
            order = np.lexsort((np.abs(di).max(axis=1), self.cost[i, cs]))
            kept: list[int] = []
            for j in order:
                if cs[j] == model.center[i] or not any(
                        self.cost[i, cs[q]] <= self.cost[i, cs[j]] and diff[j, q] <= self.cfg.merge * self.tol
                        for q in kept):
                    kept.append(j)
            keep[i, cs[kept]] = True
        model.keep = keep
        return keep

    def _cut_rows(self, model: _Model, cuts, sl, ca, tol_eff, keep_all: bool = False):
        """Rows ``[Re(u dW)/den | -1]`` (or without the error column) and right-hand sides
        ``-Re(u base)/den`` (``+ tol'``) of the cuts; negligible coefficients dropped."""
        nv = len(sl)
        et = 1 if self.cfg.error_term else 0
        A = np.zeros((len(cuts), nv + et))
        b = np.zeros(len(cuts))
        ks = np.array([q[0] for q in cuts])
        for k in np.unique(ks):
            m = np.flatnonzero(ks == k)
            f = np.array([cuts[i][1] for i in m])
            ch = np.array([cuts[i][2] for i in m])
            u = np.array([cuts[i][3] for i in m])
            j = np.minimum(np.searchsorted(model.fidx[k], f), len(model.fidx[k]) - 1)
            here = model.fidx[k][j] == f                 # (the pool's rows are witnesses)
            m, j, ch, u = m[here], j[here], ch[here], u[here]
            den = model.den[k][j, ch]
            d = model.delta[k][sl, ca][:, j, ch]                           # (nv, ncuts)
            A[m, :nv] = (np.real(u[None, :] * d) / den[None, :]).T
            b[m] = -np.real(u * model.base[k][j, ch]) / den
        A[:, :nv][np.abs(A[:, :nv]) < 1e-4 * self.tol] = 0.0
        if not keep_all:      # a row whose frequency is not a witness here stays 0: dropped
            live = np.abs(A[:, :nv]).any(axis=1) | (b < 0)
            A, b = A[live], b[live]
        if et:
            A[:, nv] = -1.0
        else:
            b += tol_eff
        return A, b

    # -- one center --
    def milp_round(self, center, K: int):
        """Propose and verify around ``center`` until an improvement, a stall or exhaustion.

        Trust region: at most ``K`` slots changed; a proposal that fails where the model
        already had the frequency (the model's error, i.e. the interactions of the changed
        slots) halves it, down to one slot (exact on the witness grid).  Returns
        ``(status, K)``: ``"improved"`` (with the step's size), ``"stalled"`` (``max_fail``
        model failures), ``"exhausted"`` (nothing cheaper in the model within ``K``) or
        ``"time"``.
        """
        model = _Model(self, center, self.witness(center))
        tol_eff = self.tol * (1.0 - self.cfg.margin)
        # rows that bound earlier proposals (their frequencies are witnesses: learned), and
        # the center's own peaks near the tolerance
        cuts = {key: q for key, q in self.cut_pool.items()}
        for k in range(len(self.parts)):
            e0 = np.abs(model.base[k]) / model.den[k]
            for jj, ch in _peaks_above(e0, 0.3 * tol_eff, 3):
                self._add_cut(cuts, k, int(model.fidx[k][jj]), int(ch), model.base[k][jj, ch])
        fails = 0
        while True:
            if self.left() <= 0:
                return "time", K
            got = self.propose(model, cuts, self.bound() - 1, K, self.nogoods)
            if got is None:
                return ("time" if self.left() <= 0 else "exhausted"), K
            row, _ = got
            changed = int(np.count_nonzero(row != model.center))
            v = self.verify(row, f"milp (K={K})")
            if v.ok:
                return "improved", changed
            self.pool[tuple(int(i) for i in row)] = v.grid_max
            for k, idx in v.failures:
                self.learned[k].update(int(i) for i in idx)
                model.add(k, idx)
            # does the model (now with the failing frequencies) see the failure?
            if model.predicted_max(row)[0] > tol_eff * (1 + 1e-7):
                continue                    # yes: the lazy rows will exclude it
            self.nogoods.append(row)
            K = max(1, min(K, changed) // 2)
            fails += 1
            if fails >= self.cfg.max_fail:
                return "stalled", K

    # -- start --
    def uniform_rows(self) -> np.ndarray:
        """One row per candidate kind (family, numerator and denominator order) offered on
        every slot, in the first slot's order."""
        def key(a):
            fam = getattr(a, "family", None)
            return (fam, getattr(a, "m", None), a.order) if fam is not None else a.name

        first = [{} for _ in range(self.n)]
        for i, cands in enumerate(self.P.slot_candidates):
            for c, a in enumerate(cands):
                first[i].setdefault(key(a), c)
        common = [k for k in first[0] if all(k in f for f in first)]
        return np.array([[f[k] for f in first] for k in common], int).reshape(-1, self.n)

    def start_row(self, start=None):
        """The given start, else the cheapest feasible uniform set (verified), else the
        uniform set with the smallest grid error (an infeasible center)."""
        if start is not None:
            row = np.asarray(start, int)
            self.verify(row, "start (given)")
            return row
        rows = self.uniform_rows()
        self.exact.evaluated += len(rows)
        m = np.max([np.concatenate([p.evaluator.max_errors(rows[a:a + _CHUNK][:, p.cols])[0]
                                    for a in range(0, len(rows), _CHUNK)]) * p.scale
                    for p in self.parts], axis=0)
        costs = np.array([self.row_cost(r) for r in rows])
        for j in np.lexsort((m, costs)):
            if m[j] <= self.tol and self.verify(rows[j], "start (uniform)").ok:
                return rows[j]
        return rows[int(np.argmin(m))]

    # -- exact neighbourhoods --
    def _screen_ranked(self, rows, pred, model: _Model, budget: int, how: str) -> bool:
        """Screen ``rows`` exactly in order of (cost, predicted error), at most ``budget`` of
        them; the first one verified feasible becomes the incumbent.  True on improvement."""
        if not len(rows):
            return False
        costs = self.cost[np.arange(self.n)[None, :], rows].sum(axis=1)
        order = np.lexsort((pred, costs))[:budget]
        rows, costs = rows[order], costs[order]
        stages = [[f[np.argsort(-np.abs(b).max(axis=1) / d.max(axis=1))[:8]]
                   for f, b, d in zip(model.fidx, model.base, model.den)],
                  list(model.fidx)]
        for a in range(0, len(rows), 256):
            if self.left() <= 0:
                return False
            blk = rows[a:a + 256]
            g = self.exact.screen(blk, stages)
            for j in np.lexsort((g, costs[a:a + 256])):
                if not np.isfinite(g[j]):
                    break
                if self.verify(blk[j], how).ok:
                    return True
        return False

    def pairs(self, model: _Model) -> bool:
        """Exact 2-slot descent around the incumbent: every pair of slot changes that lowers the
        cost, ranked by the model, screened exactly (at most ``pair_rows`` rows)."""
        s, c, _ = self._changes(model, self.bound() - 1, 2)
        pred = model.changes_max(s, c)
        ok = pred <= self.tol * 1.5
        return self._screen_ranked(self._rows(model.center, s[ok], c[ok]), pred[ok], model,
                                   self.cfg.pair_rows, "pair descent")

    def lns(self, model: _Model, tried: set) -> bool:
        """Large neighbourhood: free ``lns_slots`` slots, screen their cheaper combinations
        exactly with the other slots fixed (model-ranked, at most ``lns_rows`` per subset).

        Subsets not tried since the last improvement, the ones holding the most states first
        (only they can get cheaper), ties in a seeded random order; ``lns_subsets`` per call."""
        x = model.center
        room = self.bound() - 1 - self.row_cost(x)            # cost change needed: <= room
        here = self.cost[np.arange(self.n), x]
        subsets = [q for q in _subsets(self.n, self.cfg.lns_slots, self.rng)
                   if q not in tried and here[list(q)].sum() > 0]
        subsets.sort(key=lambda q: -here[list(q)].sum())       # stable: seeded order in ties
        for q in subsets[:self.cfg.lns_subsets]:
            if self.left() <= 0:
                return False
            tried.add(q)
            q = list(q)
            grids = np.meshgrid(*[np.flatnonzero(model.avail[i]) for i in q], indexing="ij")
            combo = np.stack([g.ravel() for g in grids], axis=1)
            dc = self.cost[q, combo].sum(axis=1) - here[q].sum()
            combo = combo[dc <= room]
            if not len(combo):
                continue
            pred = model.changes_max(np.broadcast_to(np.array(q), combo.shape), combo)
            ok = pred <= self.tol * 1.5
            rows = np.repeat(x[None], int(ok.sum()), axis=0)
            rows[:, q] = combo[ok]
            if self._screen_ranked(rows, pred[ok], model, self.cfg.lns_rows,
                                   f"large neighbourhood {tuple(q)}"):
                return True
        return False

    # -- the driver --
    def run(self, start=None) -> str:
        """The loop of the module docstring; returns ``stopped_by``."""
        center = self.start_row(start)
        K, seen = self.n, {tuple(center)}
        while self.left() > 0:
            # descend: MILP rounds from the incumbent, the trust region adapting
            status, k = self.milp_round(center, K)
            if status == "improved":
                center, K = self.best[0], min(self.n, max(3, 2 * k))
                seen.add(tuple(center))
                continue
            if status == "time":
                break
            if K < self.n:
                # nothing within a small trust region: once more with all slots free (the
                # no-goods of the failed proposals stay)
                status, k = self.milp_round(center, self.n)
                if status == "improved":
                    center, K = self.best[0], min(self.n, max(3, 2 * k))
                    continue
            if self.best is None and not self.pool:
                return "time" if self.left() <= 0 else "none"
            if self.escape(seen):
                center, K = self.best[0], self.n
                continue
            return "time" if self.left() <= 0 else "none"
        return "time"

    def escape(self, seen: set) -> bool:
        """Everything that may improve on a stuck incumbent, cheapest first: repair rounds
        around failed proposals, exact pair descent, large neighbourhoods, kicks.  True when
        the incumbent improved."""
        U = self.bound()
        # 1. re-center on the cheaper failed proposals closest to feasible: the model around
        #    one is exact for its own single changes (a repair step)
        for _ in range(self.cfg.max_repairs):
            pool = sorted((g, r) for r, g in self.pool.items()
                          if r not in seen and self.row_cost(r) < U)
            if not pool or self.left() <= 0:
                break
            seen.add(pool[0][1])
            if self.milp_round(np.array(pool[0][1]), min(self.n, self.cfg.repair_k))[0] == "improved":
                return True
        if self.best is None:
            return False
        # 2. exact neighbourhoods of the incumbent
        model = _Model(self, self.best[0], self.witness(self.best[0]))
        if self.pairs(model) or self.lns(model, set()):
            return True
        # 3. kicks (iterated local search): a few random slots made more accurate, then the
        #    MILP from there for a set cheaper than the incumbent
        for _ in range(self.cfg.max_kicks):
            if self.left() <= 0:
                return False
            center = self.kick(model)
            seen.add(tuple(center))
            if self.milp_round(center, self.n)[0] == "improved":
                return True
        return False

    def kick(self, model: _Model) -> np.ndarray:
        """The center with ``kick_slots`` random slots (seeded) moved to the candidate of at
        most two more states per link with the smallest predicted error."""
        x = model.center.copy()
        room = 2 * np.where(self.cost > 0, self.cost, 1 << 30).min(axis=1)   # 2 x links
        for i in self.rng.choice(self.n, size=min(self.cfg.kick_slots, self.n), replace=False):
            c = np.flatnonzero(model.avail[i] & (self.cost[i] <= self.cost[i, x[i]] + room[i]))
            c = c[c != x[i]]
            if len(c):
                pred = model.changes_max(np.full((len(c), 1), i), c[:, None])
                x[i] = c[int(np.argmin(pred))]
        return x


def _solve(c, integrality, bounds, constraints, time_limit: float, gap: float,
           presolve: bool = True):
    """Solution vector of the MILP (HiGHS through ``scipy.optimize.milp``), or None
    (infeasible, or no solution within the time limit)."""
    from scipy.optimize import milp

    res = milp(c, integrality=integrality, bounds=bounds, constraints=constraints,
               options={"time_limit": time_limit, "mip_rel_gap": gap, "presolve": presolve})
    return res.x


def _peaks_above(e: np.ndarray, level: float, top: int):
    """``(grid position, channel)`` of the local maxima of each column of ``e`` above
    ``level``, the ``top`` highest per channel."""
    out = []
    for ch in range(e.shape[1]):
        ec = e[:, ch]
        left = np.concatenate([[-np.inf], ec[:-1]])
        right = np.concatenate([ec[1:], [-np.inf]])
        loc = np.flatnonzero((ec >= left) & (ec >= right) & (ec > level))
        out.extend((int(j), ch) for j in loc[np.argsort(ec[loc])[::-1][:top]])
    return out


def _subsets(n: int, k: int, rng) -> list[tuple[int, ...]]:
    """All ``k``-subsets of ``range(n)`` in a seeded random order (k clipped to n)."""
    import itertools

    subs = list(itertools.combinations(range(n), min(k, n)))
    return [subs[i] for i in rng.permutation(len(subs))]


def milp_search(problem, *, time_limit: float = 60.0, start=None, seed: int = 0,
                progress: Callable[[Bound], None] | None = None,
                settings: MilpSettings | None = None) -> MilpOutcome:
    """Cheapest exactly verified approximant set found within ``time_limit`` seconds.

    Parameters
    ----------
    problem
        Has ``slot_candidates``, ``costs``, ``tolerance``, ``evaluator`` (or ``parts``, see
        :func:`parts_of`), optionally ``accept(row) -> bool`` (called on exactly verified sets
        only); :class:`selector.search.Problem` qualifies.
    time_limit : float
        Wall-time limit (s).
    start : array_like of int, optional
        A start row (default: the cheapest feasible uniform set).
    seed : int
        Seeds the random choices (large-neighbourhood order in ties, kicks).
    progress : callable, optional
        Called with each new :class:`Bound`.
    settings : MilpSettings, optional
        Tuning of the search (defaults: :class:`MilpSettings`).

    Returns
    -------
    MilpOutcome

    Examples
    --------
    >>> from selector.model import load_engine
    >>> from selector.search import Problem
    >>> P = Problem(load_engine("engines/staged_combustion.yaml"), tolerance=0.05)
    >>> out = milp_search(P, time_limit=30)
    >>> out.cost, out.max_error <= 0.05
    (7, True)
    """
    S = _Search(problem, time_limit, seed, progress, settings or MilpSettings())
    stopped = S.run(start)
    elapsed = _clock() - S.t0
    if S.best is None:
        return MilpOutcome(None, None, None, None, np.inf, S.exact.evaluated, S.milps, elapsed,
                           tuple(S.history), stopped)
    row, per, at, cost = S.best
    return MilpOutcome(row, per, at, cost, float(per.max()), S.exact.evaluated, S.milps,
                       elapsed, tuple(S.history), stopped)
