"""Robust Newton refinement of characteristic roots on the exact ``det M(s)``.

Newton on ``det M`` is ``s <- s - m / t(s)`` with ``t = tr(M^-1 M') = (log det M)'`` and ``m``
the multiplicity of the root it approaches.  Four safeguards make it robust:

1. *Plain steps* (``m = 1``) unless a multiplicity is proven.  A simple root gives quadratic
   convergence; a root of multiplicity ``m`` gives linear convergence with the step ratio
   ``|d_{k+1}/d_k| -> (m-1)/m``.  When two successive ratios agree on an integer ``m >= 2``, the
   argument principle on a small square around the predicted root ``s - m/t`` must count exactly
   ``m`` roots (:func:`.counting.count_in_box`) before the modified step ``m/t`` is taken.  The
   estimate ``-t^2/t'`` alone is never used: away from a root it is meaningless (on the
   staged-combustion engine, the first step from -304.84 lands at -326.8, 13 from the simple root
   -313.81, where it reads 3.3; rounded to 3, the modified step jumps back to -305.5 and the
   iteration cycles between -305.6 and -323.5).
2. *Balanced steps*: Newton runs on ``det M(s) e^{b s}`` (same roots), ``b`` the largest delays
   of the columns the delayed terms dominate (:class:`_Balance`, held fixed during a step), so the
   step is ``m / (t + b)``.  Far left ``det M`` grows like ``e^{-b s}``: plain Newton on it
   crawls right by ``1/b`` per step past the nearest root; the balanced function is
   polynomial-like there.
3. *Damped steps*: a step ``d`` is accepted when the balanced ``|det M e^{b s}|`` decreases by the
   Armijo factor ``1 - alpha/4`` at ``s - alpha d`` (``d`` is a descent direction of the modulus
   of an analytic function); otherwise ``alpha`` is halved (up to 8 times).  Steps are also capped
   at ``|d| <= max(1, |s|)/2``.
4. *Fallback*: a modified step that fails the line search reverts the point to plain Newton.

A point converges when its backward error is below ``tol`` *and* its last step is below
``1e-6 max(1, |s|)`` (far left, where the delayed columns dominate the scale, a small backward
error alone does not make a root).  Evaluation is overflow-free (:mod:`.characteristic`); a
point whose ``M`` is not finite stops and is reported as not converged.
"""

from __future__ import annotations

import numpy as np

from ... import linalg
from ...model import Engine
from .characteristic import FAST_MIN_N, backward_error, fast_evaluator, log_det_and_t
from .counting import count_in_box

__all__ = ["newton_refine"]

_EPS = np.finfo(float).eps
_LOWRANK_MIN_N = 4 * FAST_MIN_N
#: log of the factor by which the delayed terms must dominate a column to be balanced.
_DOMINANCE = 3.0


def newton_refine(engine: Engine, s0, *, tol: float = 1e-9, maxiter: int = 60):
    """Newton refinement of root estimates on the exact ``det M(s)`` (vectorized over ``s0``).

    Plain, damped Newton steps ``1/t``; a modified step ``m/t`` only for a multiplicity ``m``
    proven by the argument principle (module docstring).

    Parameters
    ----------
    engine : Engine
    s0 : array_like of complex
        Starting points.
    tol : float
        Backward-error threshold (:func:`.characteristic.backward_error`) for convergence.
    maxiter : int

    Returns
    -------
    roots : ndarray of complex
    converged : ndarray of bool
        Backward error below ``tol`` and the last Newton step below ``1e-6 max(1, |s|)``.
    residual : ndarray of float
        The backward error (``inf`` for points that left the finite range).

    Examples
    --------
    >>> from selector.model import Engine
    >>> e = Engine(name="x", variables=("x",), inputs=(), equations=("e",), D=[[1.0]],
    ...            B=[[0.0]], C=[[1.0]], E=np.zeros((1, 0)), links=[("x", "d")], delays={"d": 1.0})
    >>> r, ok, res = newton_refine(e, [-0.3 + 1.3j])          # s + e^{-s} = 0 (Lambert W)
    >>> bool(ok[0]), round(float(r[0].real), 9), round(float(r[0].imag), 9)
    (True, -0.318131505, 1.337235701)
    """
    s = np.array(s0, dtype=complex).ravel()
    N = engine.n_variables
    parts = list(linalg.blocks(s.size, 64.0 * N * N))      # within the memory budget
    if len(parts) > 1:
        out = [newton_refine(engine, s[b], tol=tol, maxiter=maxiter) for b in parts]
        return tuple(np.concatenate(x) for x in zip(*out))
    n = s.size
    # dense LU is faster for the few points Newton has; the low-rank evaluator for large models
    fast = (fast_evaluator(engine) or False) if engine.n_variables >= _LOWRANK_MIN_N else False
    ev = lambda z: log_det_and_t(engine, z, fast)                       # noqa: E731
    balance = _Balance(engine)
    active = np.isfinite(s)
    phi = np.full(n, np.nan)
    t = np.full(n, np.nan, dtype=complex)
    if active.any():
        phi[active], t[active] = ev(s[active])
    m = np.ones(n)
    prev = np.full(n, np.inf)               # last full-step size
    ratio = np.full(n, np.nan)              # last contraction ratio of full plain steps
    tried = np.zeros(n, dtype=int)          # multiplicity already tried (not proven)
    for _ in range(maxiter):
        idx = np.flatnonzero(active)
        if idx.size == 0:
            break
        si = s[idx]
        scale = np.maximum(1.0, np.abs(si))
        a = balance(si)
        with np.errstate(all="ignore"):
            step = m[idx] / (t[idx] + a)
            merit = phi[idx] + si.real * a
        at_root = ~np.isfinite(step) & np.isinf(phi[idx])    # exactly singular M: a root
        lost = ~np.isfinite(step) & ~at_root
        step[~np.isfinite(step)] = 0.0
        size = np.abs(step)
        lim = 0.5 * scale
        capped = size > lim
        step = np.where(capped, step * lim / np.maximum(size, 1e-300), step)
        done = (size <= 4 * _EPS * scale) | at_root | lost
        # Armijo line search on log|det M|, skipped near convergence (the merit is noise there)
        alpha = np.ones(idx.size)
        search = ~done & (size > 1e-10 * scale)
        trial = si - step
        pt = np.full(idx.size, np.nan)
        tt = np.full(idx.size, np.nan, dtype=complex)
        go = ~done
        if go.any():
            pt[go], tt[go] = ev(trial[go])
        with np.errstate(invalid="ignore"):
            fail = search & ~(pt + trial.real * a <= merit + np.log1p(-alpha / 4))
        for _k in range(8):
            if not fail.any():
                break
            alpha[fail] *= 0.5
            trial[fail] = si[fail] - alpha[fail] * step[fail]
            pt[fail], tt[fail] = ev(trial[fail])
            with np.errstate(invalid="ignore"):
                fail = search & ~(pt + trial.real * a <= merit + np.log1p(-alpha / 4))
        # a proven modified step that the line search rejects: back to plain Newton
        revert = fail & (m[idx] > 1)
        m[idx[revert]] = 1.0
        # a step that leaves the finite range stops the point
        gone = go & ~np.isfinite(pt) & ~np.isneginf(pt)
        move = go & ~gone & ~revert
        s[idx[move]] = trial[move]
        phi[idx[move]] = pt[move]
        t[idx[move]] = tt[move]
        # contraction ratio of full plain steps: linear convergence reveals a multiple root
        full = move & (alpha == 1.0) & ~capped & (m[idx] == 1.0)
        with np.errstate(all="ignore"):
            q = np.where(full, size / prev[idx], np.nan)
        suspect = (full & (q > 0.45) & (q < 0.95) & (np.abs(q - ratio[idx]) < 0.05)
                   & (size < 1e-3 * scale))
        ratio[idx] = np.where(full, q, np.nan)
        stalled = (size >= prev[idx]) & (size < 1e-5 * scale)
        prev[idx] = np.where(move, size, prev[idx])
        for k in np.flatnonzero(suspect):
            i = idx[k]
            mc = int(np.round(1.0 / (1.0 - q[k])))
            if mc < 2 or abs(1.0 / (1.0 - q[k]) - mc) > 0.25 or tried[i] == mc:
                continue
            tried[i] = mc
            if _proven(engine, s[i], t[i], mc, fast):
                m[i] = mc
                ratio[i] = np.nan
        active[idx[done | gone | stalled]] = False
    res = backward_error(engine, s)
    # converged: a small backward error *and* a vanishing Newton step (far left, where the
    # delayed columns dominate the scale, a small backward error alone is not a root)
    with np.errstate(all="ignore"):
        last = np.abs(m / (t + balance(s)))
    # (t not finite: M exactly singular in the LU, i.e. at a root, or not finite, then res = inf)
    settled = (last <= 1e-6 * np.maximum(1.0, np.abs(s))) | np.isneginf(phi) | np.isnan(last)
    return s, (res < tol) & settled, res


class _Balance:
    """Exponent ``a(s) = sum of taubar_j`` over the columns ``j`` of ``M(s)`` its delayed terms
    dominate: ``|e^{-s taubar_j}| |C_j| > |s| |D_j| + |B_j|``.

    Newton is run on ``det M(s) e^{a s}`` (same roots; ``a`` is held fixed during a step): its
    log-derivative is ``t + a``.  Far left ``det M ~ e^{-a s}`` and plain Newton on it crawls by
    ``1/a`` per step towards the right whatever root is near; the balanced function is
    polynomial-like there and Newton heads for the nearest root.
    """

    def __init__(self, engine: Engine):
        N = engine.n_variables
        self.taubar = np.zeros(N)
        nC = np.zeros(N)
        if engine.n_links:
            j = engine.link_variable_index
            np.maximum.at(self.taubar, j, engine.link_tau)
            np.add.at(nC, j, np.linalg.norm(engine.C, axis=0))
        with np.errstate(divide="ignore"):
            self.logC = np.log(nC)
        self.nD = np.linalg.norm(engine.D, axis=0)
        self.nB = np.linalg.norm(engine.B, axis=0)

    def __call__(self, s) -> np.ndarray:
        s = np.asarray(s, dtype=complex)
        with np.errstate(divide="ignore", over="ignore", invalid="ignore"):
            rest = np.log(np.abs(s)[..., None] * self.nD + self.nB)
            dom = ((self.taubar > 0)
                   & (-s.real[..., None] * self.taubar + self.logC > rest + _DOMINANCE))
        return dom.astype(float) @ self.taubar


def _proven(engine: Engine, s: complex, t: complex, m: int, fast) -> bool:
    """The square of half-width ``1.5 m/|t|`` around ``s - m/t`` holds exactly ``m`` roots."""
    if not np.isfinite(t) or t == 0:
        return False
    c = s - m / t
    h = max(1.5 * m / abs(t), 1e-9 * max(1.0, abs(c)))
    box = (c.real - h, c.real + h, c.imag - h, c.imag + h)
    return count_in_box(engine, box, fast=fast) == m
