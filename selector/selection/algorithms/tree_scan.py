"""The exact search with pruning: levels of added states, each a tree of partial choices cut by
a rigorous bound.  Same answers as :mod:`.level_scan`, without scoring every combination.

Why a subtree may be cut
------------------------
Order the slots by the engine's sensitivity to them, most sensitive first, and fix them one at
a time.  A *node* fixes the first ``m`` slots (cost ``c_A``); its completions choose the other
slots with ``c_A + cost = K`` (the level).  Take as the node's model the fixed choices with
every free slot's delay dropped (``F = 1``), at a few witness frequencies.  From the
delays-dropped reference (:meth:`~selector.selection.evaluate.LowRankEvaluator._dropped_reference`)
one small solve gives the node's gain ``W_A`` and its sensitivities to the free links,
``p = [M_A^-1 C]_{o,F}``, ``y = [S M_A^-1 E]_{F,k}``, ``G = [S M_A^-1 C]_{F,F}``.  A completion
changes the free links by ``Δ = F_c - 1`` (zero where it keeps ``none``); exactly,

    W = W_A - p^T Δ (I + G Δ)^-1 y = W_A + sum_i a_i - R,
    a_i = -pi_i Δ_i,   pi_i = sum_{l in slot i} p_l y_l,   R = p^T Δ G Δ (I + G Δ)^-1 y,

with ``|R| <= |Δ|^2 |p_S| |G| |y_S| / (1 - |G| |Δ|)`` whenever ``|G| |Δ| < 1`` (Neumann; ``S`` the
links changed, at most ``r = K - c_A`` of them since each costs at least one state; norms: top-r
Euclidean norms of ``p`` and ``y``, Frobenius of ``G``, ``|Δ|`` the largest ``|F_c - 1|`` a
free slot can take within the budget).  With ``u = W_A / |W_A|``, ``|W| >= Re(u* W)`` and the
first-order terms project exactly:

    |W| >= |W_A| - sum_{r largest} |u* pi_i| h_i(arg(u* pi_i)) - |R|,
    |W| <= sqrt((|W_A| + sum_{r largest} |u* pi_i| h_i(arg(u* pi_i) + pi))^2
                + (sum_{r largest} |pi_i| rho_i)^2) + |R|,

where ``h_i(θ) = max_c Re(e^{jθ} Δ_{i,c})`` is the support function of the slot's candidate
set (cost <= r, ``none`` included, so ``h >= 0``), tabulated on a grid of directions with its
Lipschitz slack ``rho_i Δθ/2`` (``rho_i = max_c |Δ_{i,c}|``), and "the r largest" because at
most ``r`` free slots leave ``none``.  If at some witness frequency the modulus interval
``[lower, upper]`` lies farther than ``tol d`` from ``|W_e|`` (complex metric: the same bound on
``|W - W_e|`` with ``u`` along ``W_A - W_e``), every completion fails there: the subtree is cut
(with a relative margin of 1e-9 for rounding).  Nodes whose completions are few are expanded to
rows, and rows are scored as in the level scan (screening, full grid, refinement), so a level
is decided exactly: infeasible (proven), or its feasible combinations found and the one with
the smallest refined error that the second criterion accepts wins.

On many workers (:mod:`.parallel`) a level is expanded on the driver down to the first depth
whose front has ``_SPLIT`` nodes; the rows found above it are scored in blocks, and the front is
cut into at most ``_GROUPS`` blocks of contiguous nodes, each expanded, cut and scored where it
runs (:class:`_TreeState`): the same rows, in an order that depends only on the problem, merged
as in the level scan (:mod:`.blocks`), hence the same answer with any number of
workers.  A level cut short by the time limit proves nothing; every completed level is proven.  Robust
problems (several evaluators) and models whose delays-dropped reference is ill-conditioned at
the witness frequencies are searched by the plain level scan.
"""

from __future__ import annotations

import dataclasses
import time

import numpy as np

from ...errors import ClusterError
from ...progress import as_progress
from .base import Limits, Outcome, stop_warning
from .blocks import (_Block, _compact, _first_accepted, _level_best, _RowsState, _run_level,
                     _score_block, _wall)
from .level_scan import LevelScan, _Levels, _scan_outcome
from .parallel import POOL_ROWS, SERIAL, BlockPool, Workers
from ..result import ParetoPoint

__all__ = ["TreeScan"]

_ANGLES = 64                 # directions of the tabulated support functions
_EXPAND = 24                 # a node with at most this many completions is expanded to rows
_NODE_CHUNK = 2048           # nodes evaluated per numpy block
_MARGIN = 1e-9               # relative margin of a cut (rounding)
_ROW_CHUNK = 16384           # rows scored per block
_SPLIT = 512                 # a level's front of this many nodes is sent out as subtrees
_GROUPS = 128                # in at most this many blocks (of contiguous nodes)


class _Bounder:
    """The node bound of the module docstring, for one evaluator, at witness frequencies."""

    def __init__(self, problem, n_witness: int = 8):
        ev = problem.evaluator
        X0, P0, G0, Y0, ok, none = ev._dropped_reference()
        nf = len(ev.f_hz)
        mag = np.abs(ev.We)
        cand = np.unique(np.concatenate([np.linspace(0, nf - 1, n_witness).astype(int),
                                         mag.argmax(axis=0), [nf - 1]]))
        self.phi = cand[ok[cand]]
        self.usable = len(self.phi) > 0 and not ev._free.any() and (none >= 0).all()
        if not self.usable:
            return
        phi = self.phi
        self.ev, self.metric, self.tol = ev, ev.metric, problem.tolerance
        self.X0, self.P0, self.G0, self.Y0 = X0[phi], P0[phi], G0[phi], Y0[phi]
        self.We, self.d = ev.We[phi], ev.denom[phi]
        self.none = none
        dt = ev._dtab[..., phi]
        self.dp = dt - dt[np.arange(len(none)), none][:, None, :]          # F - 1: (ns, c, nφ)
        self.links = [np.array(s.links, int) for s in problem.slots]
        self.costs = [np.asarray(c, int) for c in problem.costs]
        self.kmax = int(max(c.max() for c in self.costs)) if self.costs else 0
        # per slot and budget r (0 .. the slot's largest cost): rho[i, r, f] = max |Δ_c| and the
        # support function h[i, r, f, k] = max Re(e^{jθ_k} Δ_c) + Lipschitz slack, over the
        # candidates of cost <= r (none included)
        rot = np.exp(2j * np.pi * np.arange(_ANGLES) / _ANGLES)
        self.rmax = max(int(c.max()) for c in self.costs) + 1
        nphi = len(phi)
        self.rho = np.zeros((len(self.costs), self.rmax, nphi))
        self.h = np.zeros((len(self.costs), self.rmax, nphi, _ANGLES))
        for i, cost in enumerate(self.costs):
            dp = self.dp[i, :len(cost)]
            sup = np.real(dp[:, :, None] * rot[None, None, :])               # (nc, nφ, nθ)
            for r in range(self.rmax):
                okc = cost <= r
                okc[none[i]] = True
                self.rho[i, r] = np.abs(dp[okc]).max(axis=0)
                self.h[i, r] = sup[okc].max(axis=0)
        self.h += (self.rho * (np.pi / _ANGLES))[..., None]

    def cut(self, prefix: np.ndarray, order: np.ndarray, m: int, r: np.ndarray) -> np.ndarray:
        """Which nodes (rows of ``prefix``: candidates of the slots ``order[:m]``) can be cut."""
        n = len(prefix)
        out = np.zeros(n, bool)
        free_slots = order[m:]
        F = np.concatenate([self.links[i] for i in free_slots])
        owner = np.concatenate([np.full(len(self.links[i]), j) for j, i in enumerate(free_slots)])
        nfs, nF = len(free_slots), len(F)
        fixed = order[:m]
        fl = [self.links[i] for i in fixed]
        live = np.zeros((n, sum(len(x) for x in fl)), bool)
        link_of = np.concatenate(fl) if fl else np.zeros(0, int)
        slot_of = np.concatenate([np.full(len(x), j) for j, x in enumerate(fl)]) if fl \
            else np.zeros(0, int)
        if len(link_of):
            live = prefix[:, slot_of] != self.none[fixed][slot_of][None, :]
        k = live.sum(axis=1)
        rho, htab = self.rho[free_slots], self.h[free_slots]                 # (nfs, R, nφ[, nθ])
        member = np.zeros((nF, nfs))
        member[np.arange(nF), owner] = 1.0
        nphi, nch = self.X0.shape
        fa = np.arange(nphi)
        for kk in np.unique(k):
            rows = np.flatnonzero(k == kk)
            for a in range(0, len(rows), _NODE_CHUNK):
                sel = rows[a:a + _NODE_CHUNK]
                out[sel] = self._cut_group(prefix[sel], fixed, slot_of, link_of, live[sel], kk,
                                           F, member, r[sel], rho, htab, fa, nch)
        return out

    def _cut_group(self, prefix, fixed, slot_of, link_of, live, kk, F, member, r, rho, htab, fa,
                   nch):
        nn = len(prefix)
        nF, nfs = member.shape
        X0, P0, G0, Y0 = self.X0, self.P0, self.G0, self.Y0
        P0F = P0[:, :, F][None]                                              # (1, nφ, nch, nF)
        Y0F = Y0[:, F, :][None]                                              # (1, nφ, nF, nch)
        G0FF = G0[:, F][:, :, F][None]                                       # (1, nφ, nF, nF)
        if kk == 0:
            W = np.broadcast_to(X0[None], (nn,) + X0.shape)
            Pn = np.broadcast_to(P0F, (nn,) + P0F.shape[1:])
            Yn = np.broadcast_to(Y0F, (nn,) + Y0F.shape[1:])
            Gn = np.broadcast_to(G0FF, (nn,) + G0FF.shape[1:])
        else:
            pos = np.argsort(~live, axis=1, kind="stable")[:, :kk]         # (nn, k) positions
            S = link_of[pos]
            sl = fixed[slot_of[pos]]
            d = np.swapaxes(self.dp[sl, prefix[np.arange(nn)[:, None], slot_of[pos]]], 1, 2)
            f4 = fa[None, :, None, None]
            A = G0[f4, S[:, None, :, None], S[:, None, None, :]] * d[:, :, None, :]
            A[..., np.arange(kk), np.arange(kk)] += 1.0
            YS = Y0[fa[None, :, None], S[:, None, :]]                         # (nn, nφ, k, nch)
            GSF = G0[f4, S[:, None, :, None], F[None, None, None, :]]          # (nn, nφ, k, nF)
            with np.errstate(all="ignore"):
                try:
                    Z = np.linalg.solve(A, np.concatenate([YS, GSF], axis=3))
                except np.linalg.LinAlgError:
                    return np.zeros(nn, bool)          # a node pole on the axis: keep all
            DZ = d[..., None] * Z
            PS = P0[fa[None, :, None], :, S[:, None, :]]                      # (nn, nφ, k, nch)
            GFS = G0[f4, F[None, None, :, None], S[:, None, None, :]]          # (nn, nφ, nF, k)
            W = X0[None] - np.einsum("nfkc,nfkc->nfc", PS, DZ[..., :nch])
            Pn = P0F - np.einsum("nfkc,nfkm->nfcm", PS, DZ[..., nch:])
            Yn = Y0F - np.einsum("nfmk,nfkc->nfmc", GFS, DZ[..., :nch])
            Gn = G0FF - np.einsum("nfmk,nfkj->nfmj", GFS, DZ[..., nch:])
        with np.errstate(all="ignore"):
            # per free slot and channel: pi_i = sum_{l in i} p_l y_l            (nn, nφ, nch, nfs)
            pi = (Pn * np.swapaxes(Yn, 2, 3)) @ member                       # (nn, nφ, nch, nfs)
            We = self.We[None]
            if self.metric == "modulus":
                base = W
            else:
                base = W - We
            mag = np.abs(base)
            u = np.where(mag > 0, base / np.where(mag > 0, mag, 1.0), 1.0)
            w = np.conj(u)[..., None] * pi                                    # (nn, nφ, nch, nfs)
            aw, th = np.abs(w), np.angle(w)
            kd = np.rint(th / (2 * np.pi / _ANGLES)).astype(int) % _ANGLES
            kp = (kd + _ANGLES // 2) % _ANGLES
            rr = np.minimum(r, self.rmax - 1)
            j = np.arange(nfs)
            # tables gathered at (slot j, budget r_n, frequency f)
            hneg = htab[j[None, None, None, :], rr[:, None, None, None],
                        fa[None, :, None, None], kd]
            hpos = htab[j[None, None, None, :], rr[:, None, None, None],
                        fa[None, :, None, None], kp]
            rh = rho[j[None, None, :], rr[:, None, None], fa[None, :, None]]   # (nn, nφ, nfs)
            q = np.minimum(r, nfs)
            neg = _top_sum(aw * hneg, q)
            pos = _top_sum(aw * hpos, q)
            im = _top_sum(np.abs(pi) * rh[:, :, None, :], q)
            # remainder: |Δ|^2 |p_S| |G| |y_S| / (1 - |G| |Δ|)
            dmax = rh.max(axis=2)                                             # (nn, nφ)
            ql = np.minimum(r, nF)
            pn = np.sqrt(_top_sum(np.abs(Pn) ** 2, ql))                         # (nn, nφ, nch)
            yn = np.sqrt(_top_sum(np.abs(np.swapaxes(Yn, 2, 3)) ** 2, ql))
            gn = np.sqrt((np.abs(Gn) ** 2).sum(axis=(2, 3)))                   # (nn, nφ)
            den = 1 - gn * dmax
            R2 = np.where(den > 0, dmax ** 2 * gn / np.where(den > 0, den, 1.0), np.inf)
            R2 = R2[..., None] * pn * yn
            if self.metric == "modulus":
                lower = mag - neg - R2
                upper = np.sqrt(np.maximum(mag + pos, neg - mag) ** 2 + im ** 2) + R2
                ew = np.abs(We)
                e = np.maximum(lower - ew, ew - upper)
            else:
                e = mag - neg - R2
            e = np.where(np.isfinite(e), e, -np.inf) / self.d[None]
        return np.max(e, axis=(1, 2)) > self.tol * (1 + _MARGIN) + 1e-15


def _top_sum(x: np.ndarray, q) -> np.ndarray:
    """Sum of the ``q[n]`` largest entries of ``x[n, ..., :]`` along the last axis."""
    s = -np.sort(-x, axis=-1)
    c = np.cumsum(s, axis=-1)
    qi = np.clip(np.asarray(q), 0, x.shape[-1])
    idx = (qi - 1).reshape((-1,) + (1,) * (x.ndim - 1))
    out = np.take_along_axis(c, np.broadcast_to(np.maximum(idx, 0), c.shape[:-1] + (1,)), -1)
    out = out[..., 0]
    return np.where(qi.reshape((-1,) + (1,) * (x.ndim - 2)) > 0, out, 0.0)


class _TreeState(_RowsState):
    """What a worker needs to score the blocks of a tree scan: the evaluator and tolerance,
    the node bound, the slot order and its enumeration (:class:`._Levels`)."""

    def __init__(self, ev, tol: float, bounder: _Bounder, order: np.ndarray, lvp: _Levels):
        super().__init__(ev, tol)
        self.bounder, self.order, self.lvp = bounder, order, lvp
        self.back = np.argsort(order)                 # permuted columns -> slot order

    def block(self, payload, bound: float, best_bound: float, hits, deadline):
        """``("rows", rows)``: rows in slot order; ``("tree", level, m, front, spent)``:
        the subtrees of the nodes ``front`` (candidates of the first ``m`` slots of the
        order, ``spent`` states each), cut by the bound, their rows scored."""
        screen = self.learned(hits)
        if payload[0] == "rows":
            out = _score_block(self.ev, np.asarray(payload[1], int), self.tol, screen,
                               deadline, bound=bound, best_bound=best_bound, lazy=self.lazy)
            return dataclasses.replace(out, hits=screen.hits.copy())
        _, level, m, front, spent = payload
        leaves, _, _, _, nodes, stop = _descend(self.lvp, self.bounder, self.order, level,
                                                np.asarray(front, int), np.asarray(spent, int),
                                                m, deadline)
        width = len(self.order)
        if stop != "none":
            return _Block.empty(width, nodes=nodes, stop=stop)
        rows = np.concatenate(leaves)[:, self.back] if leaves else np.zeros((0, width), int)
        blocks = []
        for a in range(0, len(rows), _ROW_CHUNK):
            blocks.append(_score_block(self.ev, rows[a:a + _ROW_CHUNK], self.tol, screen,
                                       deadline, bound=bound, best_bound=best_bound,
                                       lazy=self.lazy))
            if blocks[-1].stop != "none":
                return _Block.empty(width, nodes=nodes, stop=blocks[-1].stop)
            best_bound = min(best_bound, blocks[-1].top_max)
        return dataclasses.replace(_Block.merge(blocks, width), nodes=nodes,
                                   hits=screen.hits.copy())


def _descend(lvp: _Levels, b: _Bounder, order, level: int, front, spent, m0: int, deadline,
             split: int | None = None):
    """Expand the nodes ``front`` (candidates of ``order[:m0]``, ``spent`` states each) of one
    level, cutting subtrees by the bound: ``(leaves, front, spent, m, nodes, stop)``, the
    leaves as arrays of rows (permuted slot order), the nodes bounded, ``stop`` ``"time"``
    when the wall-clock ``deadline`` passed.  With ``split``: stop at the first depth ``m``
    whose front has that many nodes, returned not yet cut (the caller sends them out as
    subtrees); else the front returned is empty."""
    n = len(order)
    leaves, nodes = [], 0
    m = m0
    for m in range(m0, n + 1):
        if not len(front):
            break
        if deadline is not None and time.time() > deadline:
            return [], front[:0], spent[:0], m, nodes, "time"
        r = level - spent
        count = np.array([lvp.count[m].get(int(x), 0) for x in r], dtype=float)
        keep = count > 0
        front, spent, r, count = front[keep], spent[keep], r[keep], count[keep]
        small = (count <= _EXPAND) | (m == n)
        for rv in np.unique(r[small]):            # few completions: enumerate them
            heads = front[small & (r == rv)]
            tail = lvp._all(m, int(rv))
            leaves.append(np.column_stack([np.repeat(heads, len(tail), axis=0),
                                           np.tile(tail, (len(heads), 1))]))
        front, spent, r = front[~small], spent[~small], r[~small]
        if not len(front) or m == n:
            break
        if split is not None and len(front) >= split:
            return leaves, front, spent, m, nodes, "none"
        nodes += len(front)
        alive = np.ones(len(front), bool)
        for a in range(0, len(front), 8 * _NODE_CHUNK):
            if deadline is not None and time.time() > deadline:
                return [], front[:0], spent[:0], m, nodes, "time"
            sl = slice(a, a + 8 * _NODE_CHUNK)
            alive[sl] = ~b.cut(front[sl], order, m, r[sl])
        front, spent, r = front[alive], spent[alive], r[alive]
        # expand by the next slot's candidates within the budget
        cost = np.asarray(lvp.costs[m])
        ok = cost[None, :] <= r[:, None]
        i, c = np.nonzero(ok)
        front = np.column_stack([front[i], c])
        spent = spent[i] + cost[c]
    return leaves, front[:0], spent[:0], m, nodes, "none"


class TreeScan:
    """The exact level-by-level search with subtrees cut by a rigorous bound (module docstring).

    Parameters
    ----------
    start : int
        Levels below it are known to be infeasible and are skipped.
    stop_at : int, optional
        Scan no level above it.
    excluded_by : str, optional
        What proved the levels below ``start`` (default: an earlier scan).
    stop_note : bool
        Add the stop line (:func:`~.base.stop_warning`) when a limit cuts the scan short; off
        when the caller shares the limit and states it itself (``auto``).
    workers : Workers, optional
        Where the blocks of a level (its first rows and its subtrees below a fixed depth) are
        scored (:mod:`.parallel`; default inline); the same answer, bit for bit, anywhere.
    ceiling : callable, optional
        ``ceiling()`` -> a cost or None, asked before each level and while it runs: no level
        above it is scanned (``auto``: the upper bound, found while the scan runs); a level
        abandoned for it is not reported as scanned.

    Examples
    --------
    >>> from selector.selection import select
    >>> sel = select(engine, spec, TreeScan())      # the gas generator, (0, 50] Hz, 5 %
    >>> sel.added_states, sel.proven, sel.lower_bound_reason
    (6, True, ...)
    """

    name = "tree"

    def __init__(self, start: int = 0, stop_at: int | None = None,
                 excluded_by: str | None = None, stop_note: bool = True,
                 workers: Workers = SERIAL, ceiling=None):
        self.start, self.stop_at, self.excluded_by = int(start), stop_at, excluded_by
        self.stop_note, self.workers, self.ceiling = stop_note, workers, ceiling

    def _above(self, level: int) -> bool:
        """Whether ``level`` is above ``stop_at`` or the ``ceiling``."""
        if self.stop_at is not None and level > self.stop_at:
            return True
        top = None if self.ceiling is None else self.ceiling()
        return top is not None and level > top

    def run(self, problem, limits: Limits = Limits(), *, progress: bool = False) -> Outcome:
        if not hasattr(problem.evaluator, "_dropped_reference"):
            return LevelScan(start=self.start, stop_at=self.stop_at, excluded_by=self.excluded_by,
                             workers=self.workers).run(problem, limits, progress=progress)
        bounder = _Bounder(problem)
        if not bounder.usable:
            return LevelScan(start=self.start, stop_at=self.stop_at, excluded_by=self.excluded_by,
                             workers=self.workers).run(problem, limits, progress=progress)
        ev, tol = problem.evaluator, problem.tolerance
        deadline = None if limits.time_limit is None else time.perf_counter() + limits.time_limit
        order = self._order(problem, bounder)
        lvp = _Levels([problem.costs[i] for i in order])
        state = _TreeState(ev, tol, bounder, order, lvp)
        width = len(order)
        bar = as_progress(progress).task("search", unit="combinations", limit=limits.time_limit,
                                       of=limits.run_limit)
        winner, best_found, pareto = None, None, []
        evaluated, searched_up_to, stopped_by, lost = 0, self.start - 1, "none", ""
        try:
            with BlockPool(self.workers, state) as pool:
                for level in lvp.levels:
                    if level < self.start:
                        continue
                    if self._above(level):
                        break
                    leaves, front, spent, m, nodes, cut = _descend(
                        lvp, bounder, order, level, np.zeros((1, 0), int), np.zeros(1, int), 0,
                        _wall(deadline), split=_SPLIT)
                    if cut != "none":
                        stopped_by = cut
                        break
                    rows = np.concatenate(leaves)[:, state.back] if leaves \
                        else np.zeros((0, width), int)
                    groups = np.array_split(np.arange(len(front)), min(len(front), _GROUPS)) \
                        if len(front) else []
                    payloads = [(len(rows[a:a + _ROW_CHUNK]), ("rows", _compact(
                        rows[a:a + _ROW_CHUNK]))) for a in range(0, len(rows), _ROW_CHUNK)]
                    payloads += [(None, ("tree", level, m, front[g], spent[g]))
                                 for g in groups if len(g)]
                    bar.stage(f"level {level}", len(rows) if not len(front) else None)
                    left = None if limits.budget is None else limits.budget - evaluated
                    cache: dict = {}
                    try:
                        feasible, merged, cut = _run_level(
                            pool, ev, payloads, tol, problem.accept, deadline, left, bar,
                            width=width, rows=len(rows) + (POOL_ROWS if len(front) else 0),
                            cache=cache, screen=state.screen,
                            abandon=None if self.ceiling is None
                            else (lambda lv=level: self._above(lv)))
                    except ClusterError as exc:        # the levels done stay proven
                        stopped_by, lost = "workers", str(exc)
                        break
                    evaluated += merged.n
                    if cut == "ceiling":
                        break
                    if cut != "none":
                        stopped_by = cut
                        break
                    winner, done = _first_accepted(ev, feasible, tol, problem.accept, deadline,
                                                   cache)
                    if not done:
                        stopped_by = "time"
                        break
                    searched_up_to = level
                    if winner is not None:
                        err = float(winner[1].max())
                        pareto.append(ParetoPoint(level, err, problem.labels(winner[0])))
                        break
                    best = _level_best(ev, merged, state.screen.stages(), deadline)
                    if best.row is not None:           # best among the rows scored (not all)
                        per, at = ev.refine(best.row)
                        if best_found is None or per.max() < best_found[0]:
                            best_found = (float(per.max()), best.row, per, at)
                else:
                    searched_up_to = None
        finally:
            bar.close()
        warnings = [stop_warning(stopped_by, limits, searched_up_to, lost=lost)] \
            if stopped_by != "none" and (self.stop_note or stopped_by == "workers") else []
        return _scan_outcome(self, problem, winner, best_found, lvp.levels,
                             searched_up_to, stopped_by, pareto, evaluated, warnings)

    @staticmethod
    def _order(problem, b: _Bounder) -> np.ndarray:
        """Slots by first-order sensitivity at the dropped reference, most sensitive first."""
        sens = []
        for i, links in enumerate(b.links):
            py = np.einsum("fcl,flc->fc", b.P0[:, :, links], b.Y0[:, links, :])
            sens.append(float((np.abs(py) * np.abs(b.dp[i]).max(axis=0)[:, None] / b.d).max()))
        return np.argsort(sens, kind="stable")[::-1]
