r"""A lower bound on the added states beyond enumeration: the LP relaxation of the first-order
gains, with a rigorous remainder.

One concept, the relaxation bound (:func:`relaxation_bound`): a linear programme whose optimum
no feasible combination can undercut, certified by its dual.

Notation
--------
Grid frequencies :math:`f` (the problem's grid), channels :math:`h`, slots :math:`i` with links
:math:`l \in \mathcal L_i`, candidates :math:`c` of slot :math:`i` with cost :math:`k_{ic}`
(added states).  A combination picks one candidate per slot; at a frequency its link factors
differ from an *expansion point* :math:`F^0_l(f)` by

.. math::  \delta_l = F_{c(i)}(j\omega\tau_i) - F^0_l, \qquad l \in \mathcal L_i,

and :math:`\delta_l = 0` on links outside every slot (they stay exact).  With the Woodbury
quantities of the expansion point (:meth:`LowRankEvaluator.shifted_reference`; for the exact
reference :math:`F^0 = e^{-j\omega\tau}` they are the evaluator's ``_Xo, _Po, _G, _Y``) the
evaluator's gain formula is exact:

.. math::  W = X - P D (I + G D)^{-1} Y, \qquad D = \operatorname{diag}(\delta).

Three expansion points are used (:data:`POINTS`), and the constraints of all three enter one
LP: the *cheapest combination* (``none`` everywhere: the delays-dropped model; there
:math:`\delta = 0`, so the first-order model is exact at the LP's starting point), the *exact*
model, and per slot and frequency the *centre* :math:`z_i(f)` of a small circle enclosing the
slot's candidate factors (:math:`F^0_l = z_i`), which makes the largest :math:`|\delta|` up to
twice smaller and so reaches higher frequencies.  Any point is a valid choice; nothing below
depends on the centre being optimal, and a shifted point is used only at frequencies where its
Woodbury step is well conditioned (reciprocal condition above ``1e-6``).

First order and remainder
-------------------------
:math:`W = W_1 + R` with the first-order gains, affine in :math:`\delta`,

.. math::  W_{1,h} = X_h - \sum_i \delta_i\, a_{ih}, \qquad
           a_{ih} = \sum_{l \in \mathcal L_i} P_{hl} Y_{lh},

and the remainder :math:`R_h = P_h D\, w`, :math:`w = G D (I + G D)^{-1} Y_h`.  Let
:math:`m_l = \max_c |\delta_{l}|` over the slot's candidates and
:math:`D_m = \operatorname{diag}(m)`;
every combination has :math:`D = D_m U`, :math:`U` diagonal with :math:`|U_{ll}| \le 1`.

*Claim.* If (a) :math:`\rho = \|G D_m\|_2 < 1`, or (b) the non-negative matrix
:math:`N = |G| D_m` has spectral radius below 1, then for every combination

.. math::  |R_h| \le \sum_i |\delta_i| \, b_{ih}, \qquad
           b_{ih} = \sum_{l \in \mathcal L_i} |P_{hl}| \min(v^{(a)}_h, v^{(b)}_{lh}),

with :math:`v^{(a)}_h = \rho/(1-\rho)\, \|Y_h\|_2` (:math:`+\infty` unless (a)) and
:math:`v^{(b)} = N (I - N)^{-1} |Y_h|` (:math:`+\infty` unless (b)).

*Proof.*  :math:`|R_h| \le \sum_l |P_{hl}|\, |\delta_l|\, |w_l|`, so it suffices that
:math:`|w_l|` is below both :math:`v`'s.  (a): :math:`\|G D\| \le \|G D_m\| \|U\| \le \rho < 1`,
so :math:`I + G D` is invertible with :math:`\|(I + GD)^{-1}\| \le 1/(1-\rho)` (Neumann series)
and :math:`|w_l| \le \|w\|_2 \le \rho/(1-\rho) \|Y_h\|_2`.  (b): entrywise
:math:`|(GD)^k| \le N^k`; :math:`\rho(N) < 1` makes :math:`\sum_k N^k = (I - N)^{-1}` converge,
hence :math:`(I + GD)^{-1} = \sum_k (-GD)^k` too and
:math:`|w| = |\sum_{k\ge1} (-1)^{k-1} (GD)^k Y_h| \le \sum_{k\ge1} N^k |Y_h| = N (I-N)^{-1}|Y_h|`.
:math:`\rho(N) < 1` is certified, not estimated: :math:`x = (I - N)^{-1}\mathbf 1` is computed and
:math:`x > 0`, :math:`N x < x` entrywise checked (Collatz-Wielandt: then
:math:`\rho(N) \le \max_l (Nx)_l / x_l < 1`).  A frequency where neither holds is not used.  ∎

Necessary conditions, and the relaxation
----------------------------------------
A combination is *feasible* when its refined error maxima are within the tolerance; the
refined maxima are never below the grid's (:meth:`LowRankEvaluator.refine`), so at every grid
frequency and channel :math:`e_h(f) \le \epsilon`, with :math:`t = \epsilon\, d_h(f)` (the
evaluator's ``denom``):

* ``complex``: :math:`|W_h - W_{e,h}| \le t`, so :math:`|W_{1,h} - W_{e,h}| \le t + |R_h|`;
* ``modulus``: :math:`|W_h| \le |W_{e,h}| + t`, so :math:`|W_{1,h}| \le |W_{e,h}| + t + |R_h|`.
  The other side, :math:`|W_h| \ge |W_{e,h}| - t`, keeps :math:`W_1` *outside* a disk, which
  is not convex; what it does give convexly is the triangle inequality
  :math:`|W_h| \le |X_h| + \sum_i |\delta_i| |a_{ih}| + |R_h|`, hence the *gain to recover*

  .. math::  \sum_i |\delta_i| \,(|a_{ih}| + b_{ih}) \;\ge\; |W_{e,h}| - t - |X_h|,

  informative where the expansion point itself has lost gain (the cheapest combination: every
  delay dropped), linear in :math:`\lambda` below for the same reason as the disks.

Both are :math:`|V_h| \le K_h + |R_h|` with :math:`V_h` affine in :math:`\delta`; for every unit
:math:`u`, :math:`\operatorname{Re}(\bar u V_h) \le |V_h|`, hence the half-plane
:math:`\operatorname{Re}(\bar u V_h) - \sum_i |\delta_i| b_{ih} \le K_h`.  Introduce
:math:`\lambda_{ic} \ge 0`, :math:`\sum_c \lambda_{ic} = 1`; at a 0/1 point
:math:`\delta_i = \sum_c \lambda_{ic} \delta_{ic}` and :math:`|\delta_i| = \sum_c \lambda_{ic}
|\delta_{ic}|`, so every half-plane is a linear inequality in :math:`\lambda` that *every
feasible combination satisfies*; so is each gain to recover.  Any set of them, at any
frequencies and directions, gives the LP :math:`\min \sum k_{ic} \lambda_{ic}` whose feasible
set contains every feasible combination: its optimum is a lower bound on the minimal added
states.  The rows are generated as cuts: start from the cheapest point, add the tangent at the
point of each disk it violates and the row of each gain to recover it falls short of, solve
again, until nothing is violated by more than ``1e-3 K`` (then the bound is within that of the
whole relaxation's) or the rounds or the time run out (every round's bound is valid on its
own).

Certificate and rounding
------------------------
The bound is not the solver's objective but a weak-duality value: for any multipliers
:math:`\mu \ge 0` of the rows :math:`A\lambda \le b` and any :math:`\lambda` of the product of
simplices with :math:`A\lambda \le b`,

.. math::  k \cdot \lambda \;\ge\; (k + A^T\mu)\cdot\lambda - \mu \cdot b
           \;\ge\; \sum_i \min_c (k + A^T\mu)_{ic} - \mu\cdot b =: B(\mu).

``B(mu)`` is evaluated with the solver's duals; they need not be exact for the bound to hold
(only to be tight).  Costs are integers, so every feasible combination costs at least
:math:`\lceil B - \eta \rceil` with :math:`\eta = 10^{-9}\max(1, |B|)`, which absorbs the
rounding of the sums that form :math:`B` (relative error ~ :math:`10^{-13}` for ~:math:`10^4`
terms).  The constraint data are the evaluator's floating-point numbers; the remainder
coefficients are inflated by :math:`10^{-6}` relative and every right-hand side by
:math:`10^{-8} K` against the rounding of the solves that formed them (a shifted point is used
only where its Woodbury step has reciprocal condition above :math:`10^{-6}`: relative errors
~ :math:`10^{-10}`), so the bound is as sound as the evaluator's own feasibility decisions.

Infeasible LP: then no combination meets the tolerance at all.  It is reported only when
certified: a phase-one LP (every row relaxed by :math:`s\,K`) has optimum :math:`s^* > 10^{-6}`
*and* its duals give a Farkas value :math:`\sum_i \min_c (A^T\mu)_{ic} - \mu\cdot b > 0` (no
point of the simplices meets :math:`A\lambda \le b`).  Otherwise the previous round's bound
stands.

Cost and time: the expansions are built in blocks of frequencies from the lowest up, each
point stopped after two blocks without a usable frequency (any subset of the grid gives valid
rows), and the cuts are capped in number; with a time limit the build stops between blocks and
the bound is that of the last LP solved in time.  The LP is solved by HiGHS
(:func:`scipy.optimize.linprog`).  Only the exact reference
(``reference=None``) is handled; for a problem scored against an approximated reference, or a
robust problem, :func:`relaxation_bound` returns None.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from .. import linalg
from .evaluate import LowRankEvaluator

__all__ = ["RelaxationBound", "relaxation_bound"]

#: what the bound is called in a selection's ``lower_bound_reason``.
NAME = "LP relaxation of the first-order gains"

#: remainder bounds are used only where the certified contraction is below this.
_CONTRACTION_MAX = 1.0 - 1e-6

#: the expansion points (:func:`_expansion`); every one's rows enter the one LP.
POINTS = ("cheapest", "exact", "centre")

#: reciprocal condition below which a shifted expansion point is not used at a frequency.
_CENTRE_RCOND = 1e-6

#: relative inflation of the remainder coefficients and of the right-hand sides (rounding).
_R_INFLATE, _RHS_SLACK = 1e-6, 1e-8

#: relative margin of the certified bound before it is rounded up (module docstring).
_ETA = 1e-9

#: a disk is cut when exceeded by more than this fraction of ``K`` (tangent cuts approach a disk
#: only asymptotically; every LP's bound is valid whatever is left uncut).
_VIOLATION = 1e-3

#: most rows added per round (the most violated disks first), and most entries of the dense
#: row matrix (rows x candidates: 5e6 float64 = 40 MB; HiGHS holds a sparse copy).
_ROWS_PER_ROUND, _MAX_ENTRIES = 400, 5_000_000

#: frequencies per block of an expansion's build, and empty blocks in a row that end it.
_FREQ_BLOCK, _EMPTY_BLOCKS = 48, 2

#: iterations of the enclosing-circle centre (Badoiu-Clarkson).
_CENTRE_STEPS = 24


@dataclass(frozen=True)
class RelaxationBound:
    """The relaxation's proven bound.

    Attributes
    ----------
    lower_bound : int
        Proven: no feasible combination costs fewer added states (``ceil`` of ``optimum``).
    infeasible : bool
        Proven: no combination meets the tolerance (then ``lower_bound`` is the largest cost
        plus one, and ``optimum`` is ``inf``).
    optimum : float
        The certified (dual) value of the last LP solved.
    frequencies : int
        Grid frequencies with a row in that LP.
    usable : int
        Grid frequencies where a remainder bound holds (the relaxation may use them).
    highest_hz : float
        The highest of them, Hz.
    grid : int
        Frequencies of the problem's grid.
    rows : int
        Inequality rows of that LP.
    rounds : int
        LPs solved.
    converged : bool
        The last LP's point satisfies every disk of every usable frequency (the bound is the
        whole relaxation's); False: cut short by the rounds or the time limit.
    elapsed : float
        Wall time, s.
    """

    lower_bound: int
    infeasible: bool
    optimum: float
    frequencies: int
    usable: int
    highest_hz: float
    grid: int
    rows: int
    rounds: int
    converged: bool
    elapsed: float

    @property
    def reason(self) -> str:
        """The proof in one phrase, for ``lower_bound_reason``."""
        where = f"{self.frequencies} of {self.grid} frequencies"
        if self.infeasible:
            return f"{NAME} infeasible ({where}): no combination meets the tolerance"
        return f"{NAME} ({where})"


# --- the first-order model at one expansion point ---------------------------------------------
@dataclass(frozen=True)
class _Expansion:
    """One expansion point's data on its usable frequencies ``fi`` (module docstring).

    ``d`` (ns, cmax, nf'): ``δ_ic``; ``a`` (ns, nf', nch); ``b`` (ns, nf', nch) >= 0;
    ``off`` (nf', nch): ``V`` at ``δ = 0``; ``K`` (nf', nch); ``need`` (nf', nch): the gain a
    feasible combination must recover, ``|W_e| - t - |X|`` (modulus metric; else -inf)."""

    fi: np.ndarray
    d: np.ndarray
    a: np.ndarray
    b: np.ndarray
    off: np.ndarray
    K: np.ndarray
    need: np.ndarray


def _enclosing_centre(tab: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """A centre of a small circle around each slot's candidate values, (ns, nf): the bounding
    box's centre, then Badoiu-Clarkson steps towards the farthest point."""
    re = np.where(valid[:, :, None], tab.real, np.nan)
    im = np.where(valid[:, :, None], tab.imag, np.nan)
    z = 0.5 * (np.nanmax(re, axis=1) + np.nanmin(re, axis=1)) \
        + 0.5j * (np.nanmax(im, axis=1) + np.nanmin(im, axis=1))
    for k in range(1, _CENTRE_STEPS + 1):
        dist = np.where(valid[:, :, None], np.abs(tab - z[:, None, :]), -1.0)
        far = np.take_along_axis(tab, dist.argmax(axis=1)[:, None, :], axis=1)[:, 0]
        z = z + (far - z) / (k + 1)
    return z


def _expansion(ev: LowRankEvaluator, membership: np.ndarray, valid: np.ndarray, tol: float,
               point: str, cheapest=None, idx=None) -> _Expansion | None:
    """The first-order model at ``point``: ``"exact"`` (the exact model), ``"centre"`` (each
    slot's enclosing-circle centre), ``"cheapest"`` (the combination ``cheapest``, one
    candidate index per slot: with ``none`` there, the delays-dropped model), on the grid
    frequencies ``idx`` (default all); None where no frequency is usable."""
    idx = np.arange(len(ev.f_hz)) if idx is None else np.asarray(idx, int)
    tab = np.where(valid[:, :, None], ev._dtab[..., idx], 0.0)       # (ns, cmax, nf')
    if point == "exact":
        X, P, G, Y = ev._Xo[idx], ev._Po[idx], ev._G[idx], ev._Y[idx]
        ok = np.ones(len(idx), bool)
    else:
        z = _enclosing_centre(tab, valid) if point == "centre" \
            else tab[np.arange(len(tab)), np.asarray(cheapest, int)]   # (ns, nf)
        sl = ev._slot_of_link
        d0 = np.zeros((len(idx), ev.n_links), complex)                 # (nf', L)
        d0[:, sl >= 0] = z[sl[sl >= 0]].T
        X, P, G, Y, rc = ev.shifted_reference(d0, idx)
        tab = np.where(valid[:, :, None], tab - z[:, None, :], 0.0)
        ok = (rc > _CENTRE_RCOND) & np.all(np.isfinite(X), axis=1)
    L = G.shape[1]
    dm = np.abs(tab).max(axis=1).T @ membership                        # (nf, L): m_l
    # (a): the 2-norm contraction
    with np.errstate(invalid="ignore", over="ignore"):
        rho = np.linalg.norm(np.nan_to_num(G * dm[:, None, :]), ord=2, axis=(1, 2))
        va = np.where((rho < _CONTRACTION_MAX)[:, None],
                      rho[:, None] / (1.0 - rho[:, None]) * np.linalg.norm(Y, axis=1), np.inf)
    # (b): the entrywise series, its contraction certified by x = (I - N)^-1 1 > 0, N x < x
    N = np.abs(G) * dm[:, None, :]
    IN = np.eye(L)[None] - N
    vb = np.full(Y.shape, np.inf)
    rhs = np.concatenate([np.ones(Y.shape[:2] + (1,)), np.abs(Y)], axis=2)
    with np.errstate(invalid="ignore", over="ignore", divide="ignore"):
        sol, _ = linalg.solve(IN, rhs, condition=False)
        x = sol[..., 0]
        q = np.max((N @ x[..., None])[..., 0] / x, axis=1)
        cert = np.all(x > 0, axis=1) & (q < _CONTRACTION_MAX) & np.isfinite(q)
        vb[cert] = N[cert] @ sol[cert, :, 1:]
    v = np.minimum(va[:, None, :], vb) * (1.0 + _R_INFLATE)            # (nf, L, nch)
    ok &= np.all(np.isfinite(v), axis=(1, 2)) & (np.isfinite(rho) | cert)
    keep = np.flatnonzero(ok)
    if not keep.size:
        return None
    P, Y, v, X = P[keep], Y[keep], v[keep], X[keep]
    fi = idx[keep]
    Yt, vt = np.swapaxes(Y, 1, 2), np.swapaxes(v, 1, 2)                 # (nf', nch, L)
    a = np.moveaxis((P * Yt) @ membership.T, 2, 0)                      # (ns, nf', nch)
    b = np.moveaxis((np.abs(P) * vt) @ membership.T, 2, 0)
    We, t = ev.We[fi], tol * ev.denom[fi]
    if ev.metric == "modulus":
        off, K = X, np.abs(We) + t
        need = np.abs(We) - t - np.abs(X) - _RHS_SLACK * (np.abs(We) + np.abs(X))
    else:
        off, K = X - We, t
        need = np.full(X.shape, -np.inf)
    return _Expansion(fi, tab[:, :, keep], a, b, off, K * (1.0 + _RHS_SLACK), need)


def _layout(problem, ev: LowRankEvaluator):
    """The problem's shape for the expansions: ``membership`` (n_slots, L), 1 where a link is
    in a slot (from the evaluator's ``_slot_of_link``; free links in none); ``valid``
    (n_slots, cmax), True for the real candidates of the padded Δ table; ``cheapest``, the
    cheapest candidate of each slot."""
    ns = len(problem.slots)
    membership = (np.arange(ns)[:, None] == ev._slot_of_link[None, :]).astype(float)
    valid = np.arange(ev._dtab.shape[1])[None, :] < \
        np.array([len(c) for c in problem.slot_candidates])[:, None]
    cheapest = [int(np.argmin(c)) for c in problem.costs]
    return membership, valid, cheapest


def _expansions(ev, membership, valid, tol, cheapest, left) -> list[_Expansion]:
    """Every point's expansion, built in blocks of frequencies from the lowest up while time
    is left (``left()``: seconds, or None); a point stops after :data:`_EMPTY_BLOCKS` blocks in
    a row without a usable frequency (the contraction fails above).  Any subset of the grid
    gives valid rows, so a cut-short build only weakens the bound."""
    order = np.argsort(ev.f_hz, kind="stable")
    blocks = [order[a:a + _FREQ_BLOCK] for a in range(0, len(order), _FREQ_BLOCK)]
    out = []
    for point in POINTS:
        parts, empty = [], 0
        for idx in blocks:
            if empty >= _EMPTY_BLOCKS or (left() is not None and left() <= 0):
                break
            e = _expansion(ev, membership, valid, tol, point, cheapest, idx)
            empty = 0 if e is not None else empty + 1
            if e is not None:
                parts.append(e)
        if parts:
            out.append(_Expansion(np.concatenate([e.fi for e in parts]),
                                  np.concatenate([e.d for e in parts], axis=2),
                                  *(np.concatenate([getattr(e, k) for e in parts],
                                                   axis=1 if k in ("a", "b") else 0)
                                    for k in ("a", "b", "off", "K", "need"))))
    return out


# --- the LP -------------------------------------------------------------------------------------
class _Relaxation:
    """The relaxation of one problem: its expansions, variables, and rows added so far."""

    def __init__(self, problem, expansions):
        self.ex = expansions
        self.nc = [len(c) for c in problem.slot_candidates]
        self.slot = np.repeat(np.arange(len(self.nc)), self.nc)        # variable -> slot
        self.cand = np.concatenate([np.arange(n) for n in self.nc])    # variable -> candidate
        self.cost = np.concatenate([np.asarray(c, float) for c in problem.costs])
        self.A: list[np.ndarray] = []
        self.b: list[float] = []
        self.k: list[float] = []                  # each row's K: its scale in phase one
        self.freqs: list[int] = []
        self.full = False                         # rows left out: the memory cap was reached

    def lam_of_row(self, row) -> np.ndarray:
        lam = np.zeros(len(self.cost))
        lam[np.cumsum([0] + self.nc[:-1]) + np.asarray(row, int)] = 1.0
        return lam

    def violations(self, lam):
        """Per expansion: ``V`` (nf', nch) at ``lam``, the relative excess of each disk and of
        each gain to recover (module docstring)."""
        out = []
        for e in self.ex:
            lt = np.zeros(e.d.shape[:2])
            lt[self.slot, self.cand] = lam
            s = np.einsum("ic,icf->if", lt, e.d)                        # δ_i
            sa = np.einsum("ic,icf->if", lt, np.abs(e.d))               # |δ_i| (a 0/1 point)
            V = e.off - np.einsum("if,ifh->fh", s, e.a)
            r = np.einsum("if,ifh->fh", sa, e.b)
            reach = np.einsum("if,ifh->fh", sa, np.abs(e.a)) + r
            out.append((V, (np.abs(V) - e.K - r) / e.K, (e.need - reach) / e.K))
        return out

    def add_cuts(self, lam) -> int:
        """Rows at the violated disks and gains to recover of ``lam`` (the most violated
        first): a disk's tangent at ``lam``'s point, a gain's triangle-inequality row."""
        viol = self.violations(lam)
        parts = []                                # (excess, expansion, f, h, is a disk)
        for k, (_, excess, short) in enumerate(viol):
            for disk, m in ((True, excess), (False, short)):
                f, h = np.nonzero(m > _VIOLATION)
                parts.append((m[f, h], np.full(len(f), k), f, h, np.full(len(f), disk)))
        score, ks, fs, hs, disks = (np.concatenate(c) for c in zip(*parts))
        order = np.argsort(-score, kind="stable")        # the most violated first
        room = max(0, _MAX_ENTRIES // max(1, len(self.cost)) - len(self.A))
        self.full = bool(len(order)) and room < min(len(order), _ROWS_PER_ROUND)
        for j in order[:min(_ROWS_PER_ROUND, room)]:
            k, f, h = int(ks[j]), int(fs[j]), int(hs[j])
            e, V = self.ex[k], viol[k][0][f, h] if disks[j] else None
            d = e.d[self.slot, self.cand, f]
            rem = np.abs(d) * e.b[self.slot, f, h]
            if V is None:
                # Σ_i |δ_i| (|a_i| + b_i) >= need
                self.A.append(-np.abs(d) * np.abs(e.a[self.slot, f, h]) - rem)
                self.b.append(-e.need[f, h])
            else:
                u = V / abs(V)
                # Re(conj u V(λ)) - r(λ) <= K, V = off - Σ_i δ_i a_i
                self.A.append(-np.real(np.conj(u) * d * e.a[self.slot, f, h]) - rem)
                self.b.append(e.K[f, h] - np.real(np.conj(u) * e.off[f, h]))
            self.k.append(e.K[f, h])
            self.freqs.append(e.fi[f])
        return min(len(order), _ROWS_PER_ROUND, room)

    def certified(self, mu, cost=True) -> float:
        """``B(mu) = sum_i min_c (k + A^T mu)_ic - mu b`` of the module docstring (without
        ``cost``: the Farkas value ``sum_i min_c (A^T mu)_ic - mu b``)."""
        A, b = np.array(self.A), np.array(self.b)
        g = (self.cost if cost else 0.0) + mu @ A
        low = np.full(len(self.nc), np.inf)
        np.minimum.at(low, self.slot, g)
        return float(low.sum() - mu @ b)

    def _eq(self):
        E = np.zeros((len(self.nc), len(self.cost)))
        E[self.slot, np.arange(len(self.cost))] = 1.0
        return E, np.ones(len(self.nc))

    def solve(self, seconds):
        E, one = self._eq()
        opts = {} if seconds is None else {"time_limit": max(float(seconds), 0.01)}
        from scipy.optimize import linprog    # only when a bound is computed: a fast start
        return linprog(self.cost, A_ub=np.array(self.A), b_ub=np.array(self.b), A_eq=E,
                       b_eq=one, bounds=(0.0, 1.0), method="highs", options=opts)

    def keep(self, n: int):
        """Drop the rows after the first ``n`` (added but not solved)."""
        del self.A[n:], self.b[n:], self.k[n:], self.freqs[n:]

    def infeasible(self, seconds) -> bool:
        """Certified infeasibility of the rows (module docstring): phase one and Farkas."""
        E, one = self._eq()
        A, b = np.array(self.A), np.array(self.b)
        n = len(self.cost)
        c = np.zeros(n + 1)
        c[-1] = 1.0
        opts = {} if seconds is None else {"time_limit": max(float(seconds), 0.01)}
        from scipy.optimize import linprog
        res = linprog(c, A_ub=np.column_stack([A, -np.array(self.k)]), b_ub=b,
                      A_eq=np.column_stack([E, np.zeros(len(one))]), b_eq=one,
                      bounds=[(0.0, 1.0)] * n + [(0.0, None)], method="highs", options=opts)
        if res.status != 0 or not res.fun > 1e-6:
            return False
        mu = np.maximum(-res.ineqlin.marginals, 0.0)
        farkas = self.certified(mu, cost=False)
        return bool(farkas > _ETA * max(1.0, float(mu @ np.abs(b))))


def relaxation_bound(problem, *, time_limit: float | None = None,
                     rounds: int = 40) -> RelaxationBound | None:
    """The proven lower bound of the LP relaxation of the first-order gains (module docstring).

    Parameters
    ----------
    problem : Problem
        A single-engine problem scored against the exact model.
    time_limit : float, optional
        Wall-time limit, s; the bound of the last LP finished in time is returned.
    rounds : int
        Most LPs solved (each adds the tangents of the disks the previous point violates).

    Returns
    -------
    RelaxationBound or None
        None when the relaxation does not apply (an approximated reference, not a
        :class:`LowRankEvaluator`, no usable frequency).

    Examples
    --------
    The gas generator at 1 % with the complex metric (by brute force, no combination of fewer
    than 10 added states meets it even on the grid):

    >>> from selector.selection import Problem
    >>> r = relaxation_bound(Problem(engine, spec.replace(tolerance=0.01, metric="complex")))
    >>> r.lower_bound, round(r.optimum, 2), r.infeasible
    (3, 2.49, False)
    """
    t0 = time.perf_counter()
    ev = getattr(problem, "evaluator", None)
    if not isinstance(ev, LowRankEvaluator) or ev.reference is not None:
        return None

    def left():
        return None if time_limit is None else time_limit - (time.perf_counter() - t0)

    membership, valid, cheapest = _layout(problem, ev)
    tol = problem.tolerance
    ex = _expansions(ev, membership, valid, tol, cheapest, left)
    grid = len(ev.f_hz)
    if not ex:
        if left() is None or left() > 0:
            return None                                 # no usable frequency
        # cut before any expansion was built (a busy machine, a tiny limit): the trivial bound
        trivial = int(sum(min(c) for c in problem.costs))
        return RelaxationBound(trivial, False, float(trivial), 0, 0, 0.0, grid, 0, 0, False,
                               time.perf_counter() - t0)
    fi = np.unique(np.concatenate([e.fi for e in ex]))
    usable, highest = len(fi), float(ev.f_hz[fi].max())
    lp = _Relaxation(problem, ex)
    trivial = float(sum(min(c) for c in problem.costs))
    lam = lp.lam_of_row(cheapest)
    best, done, n_rounds, converged, infeasible, rows = trivial, False, 0, False, False, 0
    freqs = 0
    while not done:
        if not lp.add_cuts(lam):
            converged = not lp.full
            break
        if n_rounds >= rounds or (left() is not None and left() <= 0):
            lp.keep(rows)
            break
        res = lp.solve(left())
        n_rounds += 1
        if res.status == 2:                                   # infeasible: certify it
            infeasible = lp.infeasible(left())
            if not infeasible:
                lp.keep(rows)
            done = True
        elif res.status != 0:                                 # time limit, numerical trouble
            lp.keep(rows)
            done = True
        else:
            mu = np.maximum(-res.ineqlin.marginals, 0.0)
            best = max(best, lp.certified(mu))
            rows = len(lp.A)
            freqs = len(np.unique(lp.freqs))
            lam = res.x
    if infeasible:
        top = int(sum(max(c) for c in problem.costs)) + 1
        return RelaxationBound(top, True, float("inf"), len(np.unique(lp.freqs)), usable,
                               highest, grid, len(lp.A), n_rounds, True,
                               time.perf_counter() - t0)
    bound = int(np.ceil(best - _ETA * max(1.0, abs(best))))
    return RelaxationBound(max(bound, 0), False, best, freqs, usable, highest, grid, rows,
                           n_rounds, converged, time.perf_counter() - t0)
