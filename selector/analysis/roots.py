"""Exact characteristic roots of the delay model: ``det M(s) = 0`` with a certified count.

The model (paper eqs. 4-6, see :mod:`selector.model`)

    D x'(t) + B x(t) + sum_l C[:, l] x_{j(l)}(t - tau_l) = 0

has the characteristic matrix ``M(s) = s D + B + C diag(e^{-s tau}) S``.  Its roots are found in
the box ``sigma_min <= Re s <= sigma_max``, ``|Im s| <= omega_top`` (``omega_top = 1.2 * 2 pi *
band * fmax``) in four steps:

1. *Candidates*: eigenvalues of a Chebyshev collocation of the infinitesimal generator (as in
   TRACE-DDE / DDE-BIFTOOL).  Only the histories of the delayed variables are discretized, each
   on ``[-max tau of that variable, 0]``; singular ``D`` (algebraic rows) makes the pencil
   singular-at-infinity and the infinite eigenvalues are dropped.
2. *Newton refinement* on the exact ``M(s)``: Newton on ``det M`` through
   ``t(s) = d log det M / ds = tr(M^-1 M')``, with the multiplicity estimate
   ``m = -t^2 / t'`` (modified Newton, quadratic also at multiple roots).  A candidate is a root
   only if its backward error ``sigma_min(M(s)) / (|s| |D| + |B| + sum_l |e^{-s tau_l}| |C_l|)``
   is below ``tol``: spurious discretization eigenvalues never pass.
3. *Dedupe and multiplicity*: copies are clustered (a double root is only found to ~sqrt(eps))
   and the multiplicity is checked by the argument principle on a small square around it.
4. *Certified count*: the winding number of ``det M`` along the box boundary, with the step
   controlled by ``|d arg det M / ds| <= |tr(M^-1 M')|`` (no fixed step): an interval is accepted
   only when ``h * max |t|`` at its ends is below ``pi/4`` and the phase increment agrees with the
   trapezoidal integral of ``Im(t ds)``.  Where the count and the found roots disagree, the
   collocation is refined and the box is subdivided and searched.

The right edge ``sigma_max`` is a proven bound on ``Re s`` of any root (see :func:`root_bound`)
for ODE-type and index-1 DDAE models; for models of higher index it falls back to the
candidates' spectrum plus a margin, and says so.

The count is certified in the sense of the step control above: it relies on ``|t|`` being
controlled by nearby zeros (true for the entire function ``det M`` away from clusters of roots
much tighter than the step), not on interval arithmetic.

Conjugate symmetry: ``M`` is real on the real axis, so roots come in conjugate pairs and only
``Im s >= 0`` is reported.  The box used for the count is symmetric, so a real root never lies
on its boundary; ``certified_count`` counts roots with ``|Im s| <= omega_top`` *including
conjugates* (a complex pair counts 2, a real root 1, each times its multiplicity).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.linalg
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import connected_components

from .. import linalg
from ..errors import InputError
from ..model import Engine

__all__ = ["RootSet", "NeutralInfo", "exact_roots", "newton_refine", "backward_error",
           "winding_number", "collocation_eigenvalues", "neutral_check", "root_bound",
           "characteristic_derivatives", "count_in_box"]

_EPS = np.finfo(float).eps


# --------------------------------------------------------------------------------------------
# M(s), M'(s), M''(s), t = tr(M^-1 M'), t'
# --------------------------------------------------------------------------------------------
def characteristic_derivatives(engine: Engine, s) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``M(s)``, ``M'(s)`` and ``M''(s)`` for an array of ``s``; each shape ``(..., N, N)``.

    ``M' = D - C diag(tau e^{-s tau}) S`` and ``M'' = C diag(tau^2 e^{-s tau}) S``
    (:func:`selector.linalg.characteristic_derivatives`).
    """
    return linalg.characteristic_derivatives(s, engine.D, engine.B, engine.C, engine.S,
                                             engine.link_tau)


def _solve_batch(M, R):
    """``M^-1 R`` batched (:func:`selector.linalg.solve`); singular members give NaN."""
    return linalg.solve(M, R, condition=False)[0]


def _t_terms(engine: Engine, s) -> tuple[np.ndarray, np.ndarray]:
    """``t = tr(M^-1 M')`` (= (log det M)') and its derivative ``t' = tr(M^-1 M'') - tr((M^-1 M')^2)``."""
    if engine.n_variables >= _FAST_MIN_N and engine.n_links:
        fast = _LowRank(engine)
        if fast.ok:
            return fast(s, second=True)[1:]
    M, M1, M2 = characteristic_derivatives(engine, s)
    n = M.shape[-1]
    X = _solve_batch(M, np.concatenate([M1, M2], axis=-1))
    X1, X2 = X[..., :n], X[..., n:]
    t = np.trace(X1, axis1=-2, axis2=-1)
    tp = np.trace(X2, axis1=-2, axis2=-1) - np.einsum("...ij,...ji->...", X1, X1)
    return t, tp


def _scale_norms(engine: Engine):
    nD = np.linalg.norm(engine.D)
    nB = np.linalg.norm(engine.B)
    nC = np.linalg.norm(engine.C, axis=0)            # |C_l S_l|_F = |C[:, l]|
    return nD, nB, nC


def backward_error(engine: Engine, s) -> np.ndarray:
    """Relative backward error ``sigma_min(M(s)) / (|s||D| + |B| + sum_l |e^{-s tau_l}||C_l|)``.

    Zero at a root; the smallest relative perturbation of the coefficient matrices that makes
    ``s`` an exact root.  Frobenius norms.
    """
    s = np.asarray(s, dtype=complex)
    M = engine.characteristic_matrix(s)
    smin = np.linalg.svd(M, compute_uv=False)[..., -1]
    nD, nB, nC = _scale_norms(engine)
    scale = np.abs(s) * nD + nB + np.abs(np.exp(-s[..., None] * engine.link_tau)) @ nC
    return smin / np.where(scale > 0, scale, 1.0)


def newton_refine(engine: Engine, s0, *, tol: float = 1e-9, maxiter: int = 40):
    """Newton refinement of root estimates on the exact ``det M(s)`` (vectorized over ``s0``).

    The step is ``m / t`` with ``t = tr(M^-1 M')`` and ``m`` the rounded multiplicity estimate
    ``-t^2/t'`` (plain Newton at simple roots, modified Newton at multiple ones).

    Returns
    -------
    roots : ndarray of complex
    converged : ndarray of bool
        Backward error below ``tol`` (see :func:`backward_error`).
    residual : ndarray of float
        The backward error.
    """
    s = np.array(s0, dtype=complex).ravel()
    active = np.isfinite(s)
    prev = np.full(s.shape, np.inf)
    for _ in range(maxiter):
        idx = np.flatnonzero(active)
        if idx.size == 0:
            break
        with np.errstate(all="ignore"):
            t, tp = _t_terms(engine, s[idx])
            m_est = -t * t / tp
            m = np.where(np.isfinite(m_est) & (np.abs(m_est - 1) > 0.3),
                         np.clip(np.round(m_est.real), 1, 8), 1.0)
            step = m / t
        bad = ~np.isfinite(step)                   # exactly singular M: already at a root
        step[bad] = 0.0
        size = np.abs(step)
        # damp wild jumps (far from any root the Newton map can throw far away)
        lim = 0.5 * np.maximum(1.0, np.abs(s[idx]))
        step = np.where(size > lim, step * lim / np.maximum(size, 1e-300), step)
        s[idx] -= step
        small = size <= 4 * _EPS * np.maximum(1.0, np.abs(s[idx]))
        stalled = (size >= prev[idx]) & (size < 1e-5 * np.maximum(1.0, np.abs(s[idx])))
        prev[idx] = size
        active[idx[bad | small | stalled]] = False
    res = np.full(s.shape, np.inf)
    fin = np.isfinite(s)
    if fin.any():
        res[fin] = backward_error(engine, s[fin])
    return s, res < tol, res


# --------------------------------------------------------------------------------------------
# Argument principle with step control
# --------------------------------------------------------------------------------------------
class _LowRank:
    """Fast ``arg det M`` and ``t = (log det M)'`` for many ``s``: ``M = P(s) + C Phi(s) S``.

    With the complex QZ form ``B = Q T_B Z^H``, ``D = Q T_D Z^H`` of the delay-free pencil
    ``P(s) = s D + B`` (triangular ``T(s) = s T_D + T_B``),

        det M = det P det K,   K = I_L + Phi G,   G = S P^-1 C = (S Z) T^-1 (Q^H C),
        t = sum_i T_D,ii / T_ii(s) + tr(K^-1 K'),   K' = Phi' G - Phi (S Z) T^-1 T_D T^-1 (Q^H C),

    so each point costs two batched back-substitutions, ``O(N^2 L)`` instead of ``O(N^3)``.
    """

    def __init__(self, engine: Engine):
        AA, BB, Q, Z = scipy.linalg.qz(engine.B.astype(complex), engine.D.astype(complex),
                                       output="complex")
        self.aa, self.bb = np.diag(AA).copy(), np.diag(BB).copy()
        scale = np.abs(AA).max() + np.abs(BB).max()
        # a singular pencil (common null vector of D and B) has no such factorization
        self.ok = bool(np.all(np.abs(self.aa) + np.abs(self.bb) > 1e-12 * max(scale, 1e-300)))
        self.AA, self.BB = AA, BB
        self.Ct = Q.conj().T @ engine.C                     # (N, L)
        self.St = engine.S @ Z                              # (L, N)
        self.tau = engine.link_tau

    def _backsolve(self, s, R):
        """``T(s)^-1 R`` for ``T(s) = s T_D + T_B`` upper triangular; ``s`` (P,), ``R`` (N, P, L).

        Layout (N, P, L) keeps each row contiguous; the sums are elementwise (einsum), not tiny
        batched GEMMs, which oversubscribe BLAS threads on a busy machine.
        """
        n = self.aa.size
        Y = np.empty_like(R)
        diag = s[None, :] * self.bb[:, None] + self.aa[:, None]                # (N, P)
        for i in range(n - 1, -1, -1):
            row = s[None, :] * self.BB[i, i + 1:, None] + self.AA[i, i + 1:, None]   # (k, P)
            Y[i] = (R[i] - np.einsum("kp,kpl->pl", row, Y[i + 1:])) / diag[i][:, None]
        return Y, diag

    def __call__(self, s, second: bool = False):
        """``(arg det M, t)``, or ``(arg det M, t, t')`` with ``second``."""
        s = np.asarray(s, dtype=complex).ravel()
        P, (n, L) = s.size, self.Ct.shape
        R = np.broadcast_to(self.Ct[:, None, :], (n, P, L)).astype(complex)
        flat = lambda X: X.reshape(n, P * L)
        proj = lambda X: (self.St @ flat(X)).reshape(L, P, L).transpose(1, 0, 2)   # (P, L, L)
        with np.errstate(all="ignore"):
            Y, diag = self._backsolve(s, R)                       # T^-1 C~
            W, _ = self._backsolve(s, (self.BB @ flat(Y)).reshape(n, P, L))   # T^-1 T_D T^-1 C~
            G, G1 = proj(Y), -proj(W)
            ph = np.exp(-s[:, None] * self.tau)[:, :, None]                       # (P, L, 1)
            tau = self.tau[:, None]
            K = np.eye(L) + ph * G
            K1 = -tau * ph * G + ph * G1
            sign, _ = np.linalg.slogdet(K)
            X1 = _solve_batch(K, K1)
            phase = np.angle(diag).sum(axis=0) + np.angle(sign)
            r = self.bb[:, None] / diag
            t = r.sum(axis=0) + np.trace(X1, axis1=-2, axis2=-1)
            if not second:
                return phase, t
            V, _ = self._backsolve(s, (self.BB @ flat(W)).reshape(n, P, L))
            G2 = 2 * proj(V)
            K2 = tau ** 2 * ph * G - 2 * tau * ph * G1 + ph * G2
            X2 = _solve_batch(K, K2)
            tp = (-(r ** 2).sum(axis=0) + np.trace(X2, axis1=-2, axis2=-1)
                  - np.einsum("pij,pji->p", X1, X1))
        return phase, t, tp


_FAST_MIN_N = 16


def _phase_and_t(engine: Engine, s, fast=None):
    """``arg det M(s)`` (up to a constant) and ``t = tr(M^-1 M')`` at the points ``s``."""
    if fast is None and engine.n_variables >= _FAST_MIN_N and engine.n_links:
        fast = _LowRank(engine)
    if fast is not None and fast is not False and fast.ok:
        return fast(s)
    M, M1, _ = characteristic_derivatives(engine, s)
    sign, _ = np.linalg.slogdet(M)
    with np.errstate(all="ignore"):
        t = np.trace(_solve_batch(M, M1), axis1=-2, axis2=-1)
    return np.angle(sign), t


def winding_number(engine: Engine, vertices, *, max_rounds: int = 60,
                   max_points: int = 200_000, dphi: float = np.pi / 4, fast=None):
    """Winding number of ``det M(s)`` along a closed polygon (counter-clockwise).

    Step control: an interval ``[a, b]`` is accepted when ``|b - a| max(|t(a)|, |t(b)|) <= dphi``
    (``t = tr(M^-1 M')`` bounds ``|d arg det M / ds|``) and the phase increment of ``det M``
    agrees to 0.2 rad with the trapezoidal ``Im int t ds``; otherwise it is bisected.  All
    failing intervals are bisected together (vectorized).

    ``fast``: ``None`` chooses the low-rank evaluator (:class:`_LowRank`) for ``N >= 16``;
    ``False`` forces dense LU; a ``_LowRank`` instance is reused.

    Returns
    -------
    count : int or None
        ``None`` when the refinement did not settle (a root on or extremely near the contour).
    raw : float
        The accumulated phase over 2 pi (should be close to an integer).
    n_points : int
    """
    v = np.asarray(vertices, dtype=complex)
    v = np.r_[v, v[:1]]
    per_edge = 16
    u = np.linspace(0.0, 1.0, per_edge, endpoint=False)
    pts = (v[:-1, None] + (v[1:] - v[:-1])[:, None] * u).ravel()
    pts = np.r_[pts, v[:1]]
    if fast is None and engine.n_variables >= _FAST_MIN_N and engine.n_links:
        fast = _LowRank(engine)
    phi, t = _phase_and_t(engine, pts, fast)
    for _ in range(max_rounds):
        h = pts[1:] - pts[:-1]
        ta, tb = t[:-1], t[1:]
        with np.errstate(all="ignore"):
            bound = np.abs(h) * np.maximum(np.abs(ta), np.abs(tb))
            trap = np.imag(0.5 * (ta + tb) * h)
        dp = np.angle(np.exp(1j * (phi[1:] - phi[:-1])))
        ok = (bound <= dphi) & (np.abs(dp - trap) <= 0.2) & np.isfinite(bound)
        if ok.all():
            raw = dp.sum() / (2 * np.pi)
            count = int(np.round(raw))
            return (count if abs(raw - count) < 0.05 else None), raw, pts.size
        if pts.size > max_points:
            break
        bad = np.flatnonzero(~ok)
        mid = 0.5 * (pts[bad] + pts[bad + 1])
        pm, tm = _phase_and_t(engine, mid, fast)
        pts = np.insert(pts, bad + 1, mid)
        phi = np.insert(phi, bad + 1, pm)
        t = np.insert(t, bad + 1, tm)
    dp = np.angle(np.exp(1j * np.diff(phi)))
    return None, dp.sum() / (2 * np.pi), pts.size


def _box_vertices(box):
    x0, x1, y0, y1 = box
    return np.array([x0 + 1j * y0, x1 + 1j * y0, x1 + 1j * y1, x0 + 1j * y1])


def count_in_box(engine: Engine, box) -> int | None:
    """Roots (with multiplicity) in ``box = (re_min, re_max, im_min, im_max)`` by the argument principle."""
    return winding_number(engine, _box_vertices(box))[0]


# --------------------------------------------------------------------------------------------
# Chebyshev collocation of the infinitesimal generator
# --------------------------------------------------------------------------------------------
def _cheb(N):
    """Chebyshev points ``x_k = cos(pi k / N)`` and differentiation matrix (Trefethen)."""
    k = np.arange(N + 1)
    x = np.cos(np.pi * k / N)
    c = np.where((k == 0) | (k == N), 2.0, 1.0) * (-1.0) ** k
    dX = x[:, None] - x[None, :]
    Dm = np.outer(c, 1 / c) / (dX + np.eye(N + 1))
    Dm -= np.diag(Dm.sum(axis=1))
    return x, Dm


def _bary_weights(x, xs):
    """Lagrange interpolation row at ``xs`` on Chebyshev points ``x`` (barycentric)."""
    N = x.size - 1
    w = (-1.0) ** np.arange(N + 1)
    w[0] *= 0.5
    w[-1] *= 0.5
    d = xs - x
    hit = np.isclose(d, 0.0, atol=1e-14)
    if hit.any():
        row = np.zeros(N + 1)
        row[np.argmax(hit)] = 1.0
        return row
    q = w / d
    return q / q.sum()


def _default_nodes(engine: Engine, radius: float) -> np.ndarray:
    """Collocation nodes per delayed variable: resolves ``e^{lambda theta}`` for ``|lambda| <= radius``."""
    J = np.unique(engine.link_variable_index)
    taus = np.array([engine.link_tau[engine.link_variable_index == j].max() for j in J])
    return np.clip(np.ceil(0.7 * radius * taus) + 12, 12, 240).astype(int)


def collocation_eigenvalues(engine: Engine, nodes=None, *, radius: float = 100.0) -> np.ndarray:
    """Finite eigenvalues of the Chebyshev collocation of the generator (paper model, eq. 4).

    The state is ``x(0)`` (all variables) plus the history of each delayed variable ``j`` at
    Chebyshev nodes on ``[-taubar_j, 0]`` (``taubar_j``: its largest delay).  The pencil is

        lambda D x0 = -B x0 - sum_l C_l (interpolated x_{j(l)}(-tau_l)),
        lambda phi_j(theta_k) = (Cheb. derivative of phi_j)(theta_k),   k >= 1,

    with ``phi_j(0) = x0_j``.  Infinite eigenvalues (singular ``D``) are dropped.

    Parameters
    ----------
    nodes : int or array of int, optional
        Chebyshev degree per delayed variable; by default from ``radius`` (rad/s).
    """
    n = engine.n_variables
    J = np.unique(engine.link_variable_index)
    if J.size == 0 or not np.any(engine.link_tau > 0):
        w = scipy.linalg.eigvals(-engine.B, engine.D, homogeneous_eigvals=True)
        return _finite(w)
    if nodes is None:
        nodes = _default_nodes(engine, radius)
    nodes = np.broadcast_to(np.asarray(nodes, dtype=int), J.shape)
    offsets = n + np.r_[0, np.cumsum(nodes)]
    size = offsets[-1]
    A = np.zeros((size, size))
    E = np.zeros((size, size))
    E[:n, :n] = engine.D
    E[n:, n:] = np.eye(size - n)
    A[:n, :n] = -engine.B
    grids = {}
    for q, j in enumerate(J):
        N = nodes[q]
        taubar = engine.link_tau[engine.link_variable_index == j].max()
        x, Dm = _cheb(N)
        cols = np.r_[j, offsets[q] + np.arange(N)]            # node 0 is x0_j itself
        rows = offsets[q] + np.arange(N)
        A[np.ix_(rows, cols)] = (2.0 / taubar) * Dm[1:, :]
        grids[j] = (x, taubar, cols)
    for l, (j, tau) in enumerate(zip(engine.link_variable_index, engine.link_tau)):
        x, taubar, cols = grids[j]
        row = _bary_weights(x, 1.0 + 2.0 * (-tau) / taubar)
        A[:n, cols] -= np.outer(engine.C[:, l], row)
    w = scipy.linalg.eigvals(A, E, homogeneous_eigvals=True)
    return _finite(w)


def _finite(w):
    alpha, beta = w
    keep = np.abs(beta) > 1e-10 * np.abs(alpha)
    return alpha[keep] / beta[keep]


# --------------------------------------------------------------------------------------------
# DDAE / neutral check and the root bound
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class NeutralInfo:
    """Delay-difference part of a DDAE (delayed terms reaching algebraic equations).

    With ``D = U diag(Sigma_r, 0) V^T``, the algebraic block of ``U^T M(s) V`` is
    ``B22 + sum_l C22_l e^{-s tau_l} = B22 (I - sum_l H_l e^{-s tau_l})``: the difference
    operator ``y2(t) = sum_k H_k y2(t - tau_k)`` (``H_k`` summed over links of equal delay).
    The model is *neutral* when ``sup rho > 0`` (a nilpotent difference operator, e.g. a transport
    chain ``RT_e = RT(t - tau')``, gives no root chains and is retarded in effect); its spectrum then has infinite chains of
    roots along vertical lines.  It is *strongly stable* (Hale) when
    ``sup_theta rho(sum_k H_k e^{j theta_k}) < 1``.

    Attributes
    ----------
    n_algebraic : int
        ``N - rank D``.
    index_one : bool
        ``B22`` invertible (otherwise no check is possible: higher-index DAE).
    neutral : bool
    radius : float
        ``sup_theta rho(sum_k H_k e^{j theta_k})`` (grid + local search; 0 when not neutral).
    radius_bound : float
        ``rho(sum_k |H_k|)``, a proven upper bound of ``radius``.
    strongly_stable : bool or None
    message : str
    """

    n_algebraic: int
    index_one: bool
    neutral: bool
    radius: float
    radius_bound: float
    strongly_stable: bool | None
    message: str


@dataclass(frozen=True)
class _Blocks:
    r: int
    sig_r: float
    B: np.ndarray          # U^T B V
    C: np.ndarray          # (L, N, N): U^T C_l S_l V
    tau: np.ndarray


def _blocks(engine: Engine) -> _Blocks:
    U, sig, Vt = np.linalg.svd(engine.D)
    r = int(np.sum(sig > 1e-12 * max(sig[0] if sig.size else 0.0, 1e-300)))
    V = Vt.T
    Bt = U.T @ engine.B @ V
    S = engine.S
    Ct = np.einsum("ni,nl,lj->lij", U, engine.C, S @ V)
    return _Blocks(r, float(sig[r - 1]) if r else 0.0, Bt, Ct, engine.link_tau)


def neutral_check(engine: Engine) -> NeutralInfo:
    """Extract the delay-difference operator of a DDAE and decide neutrality and strong stability."""
    n = engine.n_variables
    b = _blocks(engine)
    na = n - b.r
    if na == 0:
        return NeutralInfo(0, True, False, 0.0, 0.0, True, "ODE type (D invertible): retarded")
    B22 = b.B[b.r:, b.r:]
    C22 = b.C[:, b.r:, b.r:]
    if np.linalg.cond(B22) > 1e12:
        return NeutralInfo(na, False, False, np.nan, np.nan, None,
                           f"{na} algebraic equation(s) with a singular algebraic block "
                           "(index > 1): neutral check not possible")
    H = -np.linalg.solve(B22, C22)                                        # (L, na, na)
    taus, inv = np.unique(np.round(b.tau, 12), return_inverse=True)
    Hk = np.zeros((taus.size, na, na))
    np.add.at(Hk, inv, H)
    big = np.linalg.norm(Hk, axis=(1, 2)) > 1e-12 * (1 + np.linalg.norm(B22))
    Hk = Hk[big]
    if Hk.shape[0] == 0:
        return NeutralInfo(na, True, False, 0.0, 0.0, True,
                           f"{na} algebraic equation(s), no delayed algebraic coupling: retarded DDAE")
    bound = float(np.max(np.abs(np.linalg.eigvals(np.abs(Hk).sum(axis=0)))))
    radius = _sup_radius(Hk) if bound > 1e-12 else 0.0
    if radius <= 1e-9:
        return NeutralInfo(na, True, False, radius, bound, True,
                           f"{na} algebraic equation(s) carry delays, but the difference operator "
                           "is nilpotent (sup rho = 0): retarded type, no root chains")
    strong = bool(radius < 1.0)
    msg = (f"neutral: {na} algebraic equation(s) carry delays; difference operator "
           f"sup rho = {radius:.4g} (bound {bound:.4g}): "
           + ("strongly stable" if strong else "NOT strongly stable (stability is fragile in the delays)")
           + "; the spectrum has infinite root chains")
    return NeutralInfo(na, True, True, radius, bound, strong, msg)


def _sup_radius(Hk: np.ndarray) -> float:
    """``sup_theta rho(sum_k H_k e^{j theta_k})``: grid / random samples, then local search."""
    K = Hk.shape[0]
    rho = lambda th: np.max(np.abs(np.linalg.eigvals(
        np.einsum("pk,kij->pij", np.exp(1j * np.c_[np.zeros(len(th)), th]), Hk))), axis=-1)
    if K == 1:
        return float(np.max(np.abs(np.linalg.eigvals(Hk[0]))))
    if 64 ** (K - 1) <= 20_000:
        g = np.linspace(0, 2 * np.pi, 64, endpoint=False)
        th = np.stack(np.meshgrid(*([g] * (K - 1)), indexing="ij"), -1).reshape(-1, K - 1)
    else:
        th = np.random.default_rng(0).uniform(0, 2 * np.pi, (20_000, K - 1))
    vals = rho(th)
    best = th[np.argsort(vals)[-3:]]
    from scipy.optimize import minimize
    out = vals.max()
    for x0 in best:
        r = minimize(lambda x: -rho(x[None, :])[0], x0, method="Nelder-Mead",
                     options={"xatol": 1e-6, "fatol": 1e-12})
        out = max(out, -r.fun)
    return float(out)


def root_bound(engine: Engine, sigma: float = 0.0) -> float | None:
    """``R(sigma)``: every root with ``Re s >= sigma`` has ``|s| <= R(sigma)``; ``None`` if unknown.

    In the coordinates of :class:`NeutralInfo`, ``M(s) y = 0`` gives
    ``|s| sigma_r |y1| <= (b11 + b12 g b21) |y1|`` with ``b_ij = |B_ij| + sum_l |C_ij,l| e^{-sigma tau_l}``
    and ``g = |B22^-1| |(I - H_sigma)^-1|``, ``H_sigma = sum_l |B22^-1 C22_l| e^{-sigma tau_l}``
    (entrywise absolute values; needs ``rho(H_sigma) < 1``).
    """
    b = _blocks(engine)
    if b.r == 0:
        return None
    r = b.r
    ex = np.exp(-sigma * b.tau)
    nrm = lambda X: np.linalg.norm(X, 2) if X.size else 0.0
    def blk(i0, i1, j0, j1):
        return nrm(b.B[i0:i1, j0:j1]) + sum(nrm(c[i0:i1, j0:j1]) * e for c, e in zip(b.C, ex))
    n = b.B.shape[0]
    b11 = blk(0, r, 0, r)
    if r == n:
        return b11 / b.sig_r
    B22 = b.B[r:, r:]
    if np.linalg.cond(B22) > 1e12:
        return None
    B22i = np.linalg.inv(B22)
    # |(I - sum H_l e^{-s tau_l})^-1| <= (I - H_sigma)^-1 entrywise (Neumann series) when
    # rho(H_sigma) < 1, H_sigma = sum_l |B22^-1 C22_l| e^{-sigma tau_l}; nilpotent H -> rho = 0
    Hs = sum(np.abs(B22i @ c[r:, r:]) * e for c, e in zip(b.C, ex))
    if np.max(np.abs(np.linalg.eigvals(Hs))) >= 1.0 - 1e-9:
        return None
    g = nrm(B22i) * nrm(np.linalg.inv(np.eye(n - r) - Hs))
    return (b11 + blk(0, r, r, n) * g * blk(r, n, 0, r)) / b.sig_r


def _sigma_max(engine: Engine) -> float | None:
    """Smallest convenient ``sigma`` with ``sigma > R(sigma)``: no root has ``Re s > sigma``."""
    sigma = 0.0
    for _ in range(60):
        R = root_bound(engine, sigma)
        if R is None:                       # neutral with q(sigma) >= 1: move right
            sigma = 2 * sigma + 1.0
            continue
        if sigma > R:
            return sigma
        sigma = 1.001 * R + 1e-6            # R decreases with sigma: this step suffices
    return None


# --------------------------------------------------------------------------------------------
# Clustering, multiplicity
# --------------------------------------------------------------------------------------------
def _cluster(roots: np.ndarray, rtol: float = 1e-6):
    """Group near-equal roots (Im >= 0 folded); returns centers and copy counts."""
    if roots.size == 0:
        return roots, np.zeros(0, int)
    z = np.where(roots.imag < 0, roots.conj(), roots)
    scale = np.maximum(1.0, np.abs(z))
    d = np.abs(z[:, None] - z[None, :])
    adj = csr_matrix(d <= rtol * np.maximum(scale[:, None], scale[None, :]))
    nc, lab = connected_components(adj, directed=False)
    centers = np.array([z[lab == c].mean() for c in range(nc)])
    sizes = np.bincount(lab, minlength=nc)
    real = np.abs(centers.imag) <= rtol * np.maximum(1.0, np.abs(centers))
    centers = np.where(real, centers.real + 0j, centers)
    return centers, sizes


def _multiplicities(engine: Engine, centers: np.ndarray) -> tuple[np.ndarray, list[str]]:
    """Multiplicity of each root: estimate ``-t^2/t'`` near it, confirmed by a small winding square."""
    notes = []
    if centers.size == 0:
        return np.zeros(0, int), notes
    allz = np.r_[centers, centers[centers.imag > 0].conj()]
    scale = np.maximum(1.0, np.abs(centers))
    dist = np.abs(centers[:, None] - allz[None, :])
    dist[np.arange(centers.size), np.arange(centers.size)] = np.inf
    nearest = dist.min(axis=1)
    w = np.minimum(1e-4 * scale, 0.3 * nearest)
    cplx = centers.imag > 0
    w = np.where(cplx, np.minimum(w, 0.5 * centers.imag), w)
    with np.errstate(all="ignore"):
        t, tp = _t_terms(engine, centers + w * np.exp(0.7j))
        m_est = -t * t / tp
    m = np.where(np.isfinite(m_est), np.clip(np.round(m_est.real), 1, 16), 1).astype(int)
    for i in np.flatnonzero(m != 1):
        c, hw = centers[i], w[i]
        cnt = count_in_box(engine, (c.real - hw, c.real + hw, c.imag - hw, c.imag + hw))
        if cnt is not None and cnt >= 1:
            m[i] = cnt
        else:
            notes.append(f"multiplicity of root {c:.6g} not confirmed by winding (estimate {m[i]})")
    return m, notes


# --------------------------------------------------------------------------------------------
# The driver
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class RootSet:
    """Exact characteristic roots in a box, with the certified count.

    Attributes
    ----------
    roots : ndarray of complex
        Distinct roots with ``Im s >= 0`` in the box, sorted by ``Im`` then ``Re``.
    multiplicities : ndarray of int
    residuals : ndarray of float
        Backward errors (:func:`backward_error`) of the roots.
    box : tuple of float
        ``(sigma_min, sigma_max, omega_top)`` (rad/s) of the counted box
        ``sigma_min <= Re s <= sigma_max``, ``|Im s| <= omega_top``.
    certified_count : int or None
        Argument-principle count in the box, conjugates included (``None``: did not settle).
    count_matches : bool
        ``certified_count == sum(multiplicity * (2 if Im > 0 else 1))``.
    sigma_max_proven : bool
        The right edge is a proven root bound (:func:`root_bound`).
    neutral : NeutralInfo
    stable : bool
        No root with ``Re s >= 0`` (certified by a count in the right half-plane box when
        ``stability_certified``).
    stability_certified : bool
    fmax, band : float
        The band is ``0 <= f <= band * fmax`` (Hz); the box top is 1.2 times that.
    n_nodes : int
        Total Chebyshev degree used.
    warnings : tuple of str
    """

    roots: np.ndarray
    multiplicities: np.ndarray
    residuals: np.ndarray
    box: tuple[float, float, float]
    certified_count: int | None
    count_matches: bool
    sigma_max_proven: bool
    neutral: NeutralInfo
    stable: bool
    stability_certified: bool
    fmax: float
    band: float
    n_nodes: int
    warnings: tuple[str, ...] = field(default=())

    @property
    def f_hz(self) -> np.ndarray:
        """Frequencies of the roots, Hz: ``Im s / 2 pi``."""
        return self.roots.imag / (2 * np.pi)

    @property
    def decrement(self) -> np.ndarray:
        """``delta = -Re s / f`` (NaN for real roots)."""
        f = self.f_hz
        with np.errstate(all="ignore"):
            return np.where(f > 0, -self.roots.real / np.where(f > 0, f, 1.0), np.nan)

    @property
    def in_band(self) -> np.ndarray:
        """Mask of the roots with ``0 <= Im s <= 2 pi band fmax``."""
        return self.roots.imag <= 2 * np.pi * self.band * self.fmax * (1 + 1e-12)

    def expected_count(self) -> int:
        """Roots found, counted like ``certified_count`` (conjugates and multiplicities)."""
        return int(np.sum(self.multiplicities * np.where(self.roots.imag > 0, 2, 1)))


def _inside(z, box):
    x0, x1, y0, y1 = box
    return (z.real >= x0) & (z.real <= x1) & (z.imag >= y0) & (z.imag <= y1)


def _full(roots, mult):
    """Conjugate-closed list with multiplicities (for counting in arbitrary boxes)."""
    c = roots.imag > 0
    return np.r_[roots, roots[c].conj()], np.r_[mult, mult[c]]


def exact_roots(engine: Engine, fmax: float, sigma_min: float | None = None, band: float = 1.0,
                *, decrement_max: float = 20.0, nodes=None, tol: float = 1e-9,
                max_depth: int = 4) -> RootSet:
    """All roots of ``det M(s) = 0`` in the box, to near machine precision, with a certified count.

    Parameters
    ----------
    engine : Engine
    fmax : float
        Band top (Hz).  The box is ``|Im s| <= 1.2 * 2 pi * band * fmax``.
    sigma_min : float, optional
        Left edge of the box (1/s).  Default ``-decrement_max * band * fmax``: every mode of the band
        with decrement ``delta <= decrement_max`` (``lambda = -delta f + j 2 pi f``) is inside.
    band : float
        Widening factor of the band (``--band``).
    decrement_max : float
        See ``sigma_min``.
    nodes : int or array, optional
        Chebyshev degree per delayed variable (default from the box size).
    tol : float
        Backward-error threshold for accepting a root.
    max_depth : int
        Subdivision depth of the search where the count exceeds the roots found.

    Returns
    -------
    RootSet
    """
    if not (np.isfinite(fmax) and fmax > 0):
        raise InputError(f"spectrum: fmax must be a positive number of Hz, got {fmax!r}")
    if not (np.isfinite(band) and band > 0):
        raise InputError(f"spectrum: the band factor must be a positive number, got {band!r}")
    warnings: list[str] = []
    omega_top = 1.2 * 2 * np.pi * band * fmax
    if sigma_min is None:
        sigma_min = -decrement_max * band * fmax
    sigma_min = float(sigma_min)
    neutral = neutral_check(engine)
    if neutral.neutral and not neutral.strongly_stable:
        warnings.append(neutral.message)
    proven = _sigma_max(engine)
    radius = max(omega_top, abs(sigma_min))
    if nodes is None:
        nodes = _default_nodes(engine, radius) if engine.n_links else 0
    nodes = np.atleast_1d(np.asarray(nodes, dtype=int))

    def candidates(nodes):
        lam = collocation_eigenvalues(engine, nodes, radius=radius)
        lam = np.where(lam.imag < 0, lam.conj(), lam)
        span = max(omega_top, 1.0)
        keep = (lam.real >= sigma_min - 0.2 * span) & (lam.imag <= 1.2 * omega_top)
        if proven is not None:
            keep &= lam.real <= proven + 0.2 * span
        return lam[keep]

    cand = candidates(nodes)
    if proven is not None:
        sigma_max = proven
    else:
        top = cand.real.max() if cand.size else 0.0
        sigma_max = max(top, 0.0) + max(1.0, 0.1 * omega_top)
        warnings.append("right edge of the box is not a proven root bound "
                        f"(sigma_max = {sigma_max:.4g} from the discretized spectrum)")
    box = [sigma_min, sigma_max, -omega_top, omega_top]

    finder = _Finder(engine, tol)
    finder.add(cand)
    # keep the box edges away from roots: move an edge outwards if a root sits near it
    span = max(omega_top, abs(sigma_min), 1.0)
    for _ in range(10):
        c, _ = _cluster(finder.found)
        near_top = np.abs(c.imag - box[3]) < 1e-3 * span
        near_left = np.abs(c.real - box[0]) < 1e-3 * span
        if not (near_top.any() or near_left.any()):
            break
        if near_top.any():
            box[3] += 3e-3 * span
            box[2] = -box[3]
        if near_left.any():
            box[0] -= 3e-3 * span

    c, m, notes = finder.known(box)
    count, raw, _ = winding_number(engine, _box_vertices(box))
    if count is None or count != _total(c, m):
        # 1) finer collocation
        nodes = np.minimum(2 * nodes, 480)
        finder.add(candidates(nodes))
        c, m, notes = finder.known(box)
        if count is None:                  # a root too close to the contour: nudge the box
            box[0] -= 1.7e-3 * span
            box[3] += 2.3e-3 * span
            box[2] = -box[3]
            count, raw, _ = winding_number(engine, _box_vertices(box))
        # 2) subdivision search
        if count is not None and count > _total(c, m):
            _search(finder, tuple(box), max_depth)
            c, m, notes = finder.known(box)
    warnings.extend(notes)
    matches = count is not None and count == _total(c, m)
    if count is None:
        warnings.append(f"argument-principle count did not settle (phase/2pi = {raw:.3f})")
    elif not matches:
        warnings.append(f"certified count {count} != {_total(c, m)} roots found in the box")

    order = np.lexsort((c.real, c.imag))
    c, m = c[order], m[order]
    res = backward_error(engine, c) if c.size else np.zeros(0)

    stable, certified = _stability(engine, c, box, proven, neutral, warnings)
    return RootSet(c, m, res, (box[0], box[1], box[3]), count, bool(matches),
                   proven is not None, neutral, stable, certified, float(fmax), float(band),
                   int(nodes.sum()) if nodes.size else 0, tuple(warnings))


def _total(c, m) -> int:
    return int(np.sum(m * np.where(c.imag > 0, 2, 1)))


class _Finder:
    """Accumulates Newton-refined roots (all copies); clusters them on demand."""

    def __init__(self, engine, tol):
        self.engine, self.tol = engine, tol
        self.found = np.zeros(0, complex)

    def add(self, z):
        if np.size(z):
            r, ok, _ = newton_refine(self.engine, z, tol=self.tol)
            self.found = np.r_[self.found, r[ok]]

    def known(self, box):
        """Distinct roots (Im >= 0) inside ``box``, multiplicities, notes."""
        c, _ = _cluster(self.found)
        b = (box[0], box[1], 0.0, box[3])
        c = c[_inside(c, b)]
        m, notes = _multiplicities(self.engine, c)
        return c, m, notes


def _search(finder: _Finder, box, depth):
    """Subdivide ``box`` where the winding count exceeds the roots found; Newton from a grid inside."""
    engine = finder.engine
    big = (box[0], box[1], 0.0, box[3])
    stack = [(box, depth)]
    while stack:
        b, d = stack.pop()
        cnt = count_in_box(engine, b)
        cf, mf = _full(*finder.known(big)[:2])
        have = int(mf[_inside(cf, b)].sum())
        if cnt is None or cnt <= have:
            continue
        x0, x1, y0, y1 = b
        gx, gy = np.meshgrid(np.linspace(x0, x1, 7)[1:-1], np.linspace(y0, y1, 7)[1:-1])
        finder.add((gx + 1j * gy).ravel())
        cf, mf = _full(*finder.known(big)[:2])
        if int(mf[_inside(cf, b)].sum()) >= cnt or d == 0:
            continue
        # split along lines kept away from the known roots
        xs = _split(x0, x1, cf.real)
        ys = _split(y0, y1, cf.imag)
        for bx in ((x0, xs), (xs, x1)):
            for by in ((y0, ys), (ys, y1)):
                stack.append(((bx[0], bx[1], by[0], by[1]), d - 1))


def _split(a, b, coords):
    best, score = None, -1.0
    for f in (0.5, 0.46, 0.54, 0.41, 0.59, 0.37, 0.63):
        x = a + f * (b - a)
        sc = np.min(np.abs(coords - x)) if coords.size else np.inf
        if sc > score:
            best, score = x, sc
        if sc > 0.02 * (b - a):
            break
    return best


def _stability(engine, c, box, proven, neutral, warnings):
    """Exact stability: no root with ``Re s >= 0``; certified by a count in the RHP box."""
    unstable = bool(np.any(c.real >= 0))
    if unstable:
        return False, True
    R0 = root_bound(engine, 0.0)
    if R0 is None or proven is None:
        warnings.append("exact stability not certified (no proven bound on right-half-plane roots)")
        return True, False
    scale = max(1.0, box[3])
    eps = 1e-9 * scale
    cnt = count_in_box(engine, (-eps, proven, -(R0 + 1.0), R0 + 1.0))
    if cnt is None:
        warnings.append("right-half-plane count did not settle: a root on the imaginary axis?")
        return False, False
    if cnt > 0:
        warnings.append(f"{cnt} root(s) with Re s >= 0 outside the search box")
        return False, True
    return True, True
