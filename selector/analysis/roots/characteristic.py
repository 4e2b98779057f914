"""``M(s)``, ``t(s) = (log det M)'`` and ``log |det M|`` without overflow, dense or low-rank.

``M(s) = s D + B + C diag(e^{-s tau}) S`` (paper eqs. 4-6) has entries ``e^{-s tau_l}`` that
overflow for ``Re s tau_l < -709`` and swamp the other terms long before.  Every function here
evaluates the *column-scaled* matrix ``M(s) W(s)``, ``W = diag(w_j)``,

    log w_j(s) = min(0, Re(s) taubar_j + SCALE_FROM),

``taubar_j`` the largest delay of the links on variable ``j`` (``w_j = 1`` for undelayed
variables).  Then every delayed entry has modulus ``<= e^{SCALE_FROM}`` and nothing overflows.
The scaling is exact for what the root finder needs: ``W`` is positive diagonal, so
``arg det(M W) = arg det M`` (the argument principle is unchanged), ``det M = 0`` iff
``det(M W) = 0``, ``t = tr(M^-1 M') = tr((M W)^-1 (M' W))``, and
``log|det M| = log|det(M W)| - sum_j log w_j``.  In the range ``|Re s| taubar <= SCALE_FROM``
(every box of an ordinary engine study) ``W = I`` and the values are the unscaled ones.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg
import scipy.sparse
import scipy.sparse.csgraph

from ... import clock, linalg
from ...model import Engine

__all__ = ["SCALE_FROM", "characteristic_derivatives", "scaled_derivatives", "backward_error",
           "log_det_and_t", "t_terms", "phase_and_t", "LowRank", "SparseLU", "fast_evaluator",
           "FAST_MIN_N"]

#: ``|Re s| tau`` above which the delayed columns (links: rows of ``K``) are scaled down.
SCALE_FROM = 30.0

#: Smallest model size for which the low-rank evaluator (:class:`LowRank`) is used.
FAST_MIN_N = 16


def characteristic_derivatives(engine: Engine, s) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Unscaled ``M(s)``, ``M'(s)`` and ``M''(s)`` for an array of ``s``; each ``(..., N, N)``.

    ``M' = D - C diag(tau e^{-s tau}) S`` and ``M'' = C diag(tau^2 e^{-s tau}) S``
    (:func:`selector.linalg.characteristic_derivatives`).  Overflows for ``Re s tau < -709``:
    the root finder uses :func:`scaled_derivatives`.

    Examples
    --------
    >>> from selector.model import Engine
    >>> e = Engine(name="x", variables=("x",), inputs=(), equations=("e",), D=[[1.0]],
    ...            B=[[0.0]], C=[[1.0]], E=np.zeros((1, 0)), links=[("x", "d")], delays={"d": 1.0})
    >>> M, M1, M2 = characteristic_derivatives(e, np.array([0.0]))
    >>> float(M[0, 0, 0].real), float(M1[0, 0, 0].real), float(M2[0, 0, 0].real)
    (1.0, 0.0, 1.0)
    """
    return linalg.characteristic_derivatives(s, engine.D, engine.B, engine.C, engine.S,
                                             engine.link_tau)


def _taubar(engine: Engine) -> np.ndarray:
    """Largest delay of the links on each variable (0 for undelayed ones), shape (N,)."""
    tb = np.zeros(engine.n_variables)
    if engine.n_links:
        np.maximum.at(tb, engine.link_variable_index, engine.link_tau)
    return tb


def _log_w(engine: Engine, s: np.ndarray) -> np.ndarray:
    """``log w_j(s) = min(0, Re(s) taubar_j + SCALE_FROM)`` (0 for undelayed variables), (..., N)."""
    tb = _taubar(engine)
    lw = np.minimum(0.0, s.real[..., None] * tb + SCALE_FROM)
    return np.where(tb > 0, lw, 0.0)


def scaled_derivatives(engine: Engine, s, order: int = 2):
    """Column-scaled ``M W``, ``M' W`` (and ``M'' W`` for ``order=2``) and ``log w``.

    Returns
    -------
    tuple
        ``(MW, M1W[, M2W], logw)``; matrices ``(..., N, N)``, ``logw`` ``(..., N)``.

    Examples
    --------
    >>> from selector.model import Engine
    >>> e = Engine(name="x", variables=("x",), inputs=(), equations=("e",), D=[[1.0]],
    ...            B=[[0.0]], C=[[1.0]], E=np.zeros((1, 0)), links=[("x", "d")], delays={"d": 1.0})
    >>> MW, M1W, logw = scaled_derivatives(e, np.array([-1000.0 + 0j]), order=1)
    >>> bool(np.isfinite(MW).all()), float(logw[0, 0])
    (True, -970.0)
    """
    s = np.asarray(s, dtype=complex)
    lw = _log_w(engine, s)                                       # (..., N)
    w = np.exp(lw)
    tau = engine.link_tau
    ph = np.exp(-s[..., None] * tau + lw[..., engine.link_variable_index])   # (..., L), |.| bounded
    Dw = engine.D * w[..., None, :]
    Bw = engine.B * w[..., None, :]
    M = linalg.characteristic_matrix(s, Dw, Bw, engine.C, engine.S, ph)
    M1 = Dw - (engine.C * (tau * ph)[..., None, :]) @ engine.S
    if order == 1:
        return M, M1, lw
    M2 = (engine.C * (tau ** 2 * ph)[..., None, :]) @ engine.S
    return M, M1, M2, lw


def _solve(M, R):
    """``M^-1 R`` batched (:func:`selector.linalg.solve`); singular members give NaN."""
    with np.errstate(all="ignore"):
        return linalg.solve(M, R, condition=False)[0]


def backward_error(engine: Engine, s) -> np.ndarray:
    """Relative backward error of ``s`` as a root: ``sigma_min(MW) / (|s||DW| + |BW| + sum_l |e^{-s tau_l} w_j(l)||C_l|)``.

    Zero at a root: the smallest relative perturbation of the (column-scaled) coefficient
    matrices that makes ``s`` an exact root; Frobenius norms.  ``W = I`` (the unscaled measure)
    for ``|Re s| taubar <= SCALE_FROM``.  Non-finite points, or an SVD that does not converge,
    give ``inf``.

    Examples
    --------
    >>> from selector.model import Engine
    >>> e = Engine(name="x", variables=("x",), inputs=(), equations=("e",), D=[[1.0]],
    ...            B=[[1.0]], C=[[0.0]], E=np.zeros((1, 0)), links=[("x", "d")], delays={"d": 1.0})
    >>> float(backward_error(e, np.array([-1.0]))[0])
    0.0
    """
    s = np.atleast_1d(np.asarray(s, dtype=complex))
    out = np.full(s.shape, np.inf)
    fin = np.isfinite(s)
    if not fin.any():
        return out
    z = s[fin]
    # points in blocks within the memory budget: M and M' (and the SVD's copy) per point
    n = engine.n_variables
    out[fin] = np.concatenate([_backward_error(engine, z[b]) for b in
                               linalg.blocks(z.size, 64.0 * n * n)])
    return out


def _backward_error(engine: Engine, z: np.ndarray) -> np.ndarray:
    """:func:`backward_error` of finite points ``z``, all at once."""
    M, _, lw = scaled_derivatives(engine, z, order=1)
    ok = np.isfinite(M).all(axis=(-2, -1))
    w2 = np.exp(2 * lw)
    nD = np.sqrt(w2 @ (engine.D ** 2).sum(axis=0))
    nB = np.sqrt(w2 @ (engine.B ** 2).sum(axis=0))
    nC = np.linalg.norm(engine.C, axis=0)
    ph = np.abs(np.exp(-z[:, None] * engine.link_tau + lw[:, engine.link_variable_index]))
    scale = np.abs(z) * nD + nB + ph @ nC
    smin = np.full(z.shape, np.inf)
    if ok.any():
        try:
            smin[ok] = np.linalg.svd(M[ok], compute_uv=False)[..., -1]
        except np.linalg.LinAlgError:
            for i in np.flatnonzero(ok):
                try:
                    smin[i] = np.linalg.svd(M[i], compute_uv=False)[-1]
                except np.linalg.LinAlgError:
                    pass
    with np.errstate(all="ignore"):
        res = smin / np.where(scale > 0, scale, 1.0)
    return np.where(np.isfinite(res), res, np.inf)


def log_det_and_t(engine: Engine, s, fast=None) -> tuple[np.ndarray, np.ndarray]:
    """``log |det M(s)|`` (up to an additive constant) and ``t = tr(M^-1 M')`` at the points ``s``.

    Exactly singular points give ``-inf`` and NaN.  ``fast``: see :func:`phase_and_t`.
    """
    s = np.asarray(s, dtype=complex).ravel()
    fast = _fast(engine, fast)
    if fast is not None:
        _, t, logabs = fast(s, logabs=True)
        return logabs, t
    M, M1, lw = scaled_derivatives(engine, s, order=1)
    with np.errstate(all="ignore"):
        _, logabs = np.linalg.slogdet(M)
        t = np.trace(_solve(M, M1), axis1=-2, axis2=-1)
    return logabs - lw.sum(axis=-1), t


def t_terms(engine: Engine, s) -> tuple[np.ndarray, np.ndarray]:
    """``t = tr(M^-1 M')`` (= (log det M)') and ``t' = tr(M^-1 M'') - tr((M^-1 M')^2)``."""
    s = np.asarray(s, dtype=complex).ravel()
    fast = _fast(engine, None)
    if fast is not None:
        return fast(s, second=True)[1:3]
    M, M1, M2, _ = scaled_derivatives(engine, s)
    n = M.shape[-1]
    X = _solve(M, np.concatenate([M1, M2], axis=-1))
    X1, X2 = X[..., :n], X[..., n:]
    t = np.trace(X1, axis1=-2, axis2=-1)
    tp = np.trace(X2, axis1=-2, axis2=-1) - np.einsum("...ij,...ji->...", X1, X1)
    return t, tp


def fast_evaluator(engine: Engine):
    """The evaluator of ``arg det M``, ``t`` ... for many points: :class:`SparseLU` where ``M``
    is sparse (:func:`selector.linalg.sparse_pattern`), else :class:`LowRank` for
    ``N >=`` :data:`FAST_MIN_N` with links; None (dense LU) otherwise or when it does not apply."""
    if engine.n_variables < FAST_MIN_N or not engine.n_links:
        return None
    pat = linalg.sparse_pattern(engine.D, engine.B, engine.C, engine.S)
    fast = SparseLU(engine, pat) if pat is not None else LowRank(engine)
    return fast if fast.ok else None


def _fast(engine: Engine, fast):
    """The fast evaluator to use (None: dense LU)."""
    if fast is False:
        return None
    if fast is None:
        return fast_evaluator(engine)
    return fast if fast.ok else None


def phase_and_t(engine: Engine, s, fast=None) -> tuple[np.ndarray, np.ndarray]:
    """``arg det M(s)`` (up to a constant) and ``t = tr(M^-1 M')`` at the points ``s``.

    ``fast``: ``None`` chooses the low-rank evaluator (:class:`LowRank`) for ``N >= 16``;
    ``False`` forces dense LU; a ``LowRank`` instance is reused.
    """
    s = np.asarray(s, dtype=complex).ravel()
    fast = _fast(engine, fast)
    if fast is not None:
        return fast(s)
    M, M1, _ = scaled_derivatives(engine, s, order=1)
    with np.errstate(all="ignore"):
        sign, _ = np.linalg.slogdet(M)
        t = np.trace(_solve(M, M1), axis1=-2, axis2=-1)
    return np.angle(sign), t


#: Rows per block of the low-rank back-substitution (:meth:`LowRank._backsolve`).
_BLOCK_ROWS = 16


class LowRank:
    """Fast ``arg det M``, ``log|det M|`` and ``t = (log det M)'`` for many ``s``: ``M = P(s) + C Phi(s) S``.

    With the complex QZ form ``B = Q T_B Z^H``, ``D = Q T_D Z^H`` of the delay-free pencil
    ``P(s) = s D + B`` (triangular ``T(s) = s T_D + T_B``),

        det M = det P det K,   K = I_L + Phi G,   G = S P^-1 C = (S Z) T^-1 (Q^H C),
        t = sum_i T_D,ii / T_ii(s) + tr(K^-1 K'),   K' = Phi' G - Phi (S Z) T^-1 T_D T^-1 (Q^H C),

    so each point costs two batched back-substitutions, ``O(N^2 L)`` instead of ``O(N^3)``.
    The rows of ``K`` are scaled by ``d_l = min(1, e^{Re(s) tau_l + SCALE_FROM})`` (no overflow
    of ``Phi``); ``t`` and ``arg det`` are unchanged, ``log|det K|`` is corrected by ``-sum log d``.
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
        n, P, L = R.shape
        Y = np.array(R, dtype=complex)          # overwritten bottom-up: R - (solved rows' terms)
        diag = s[None, :] * self.bb[:, None] + self.aa[:, None]                # (N, P)
        # blocks of rows from the bottom: inside a block row by row (few terms), then the
        # rows above take the block's terms in two matrix products, s T_D[:, b] Y_b + T_B[:, b]
        # Y_b (the sums over the block as GEMMs, not row-by-row einsums)
        for hi in range(n, 0, -_BLOCK_ROWS):
            lo = max(0, hi - _BLOCK_ROWS)
            T = s * self.BB[lo:hi, lo:hi, None] + self.AA[lo:hi, lo:hi, None]     # T(s) block
            for i in range(hi - 1, lo - 1, -1):
                if i + 1 < hi:
                    Y[i] -= np.einsum("kp,kpl->pl", T[i - lo, i + 1 - lo:], Y[i + 1:hi])
                Y[i] /= diag[i][:, None]
            if lo:
                Yb = Y[lo:hi].reshape(hi - lo, P * L)
                Y[:lo] -= (self.AA[:lo, lo:hi] @ Yb).reshape(lo, P, L) \
                    + s[None, :, None] * (self.BB[:lo, lo:hi] @ Yb).reshape(lo, P, L)
        return Y, diag

    def __call__(self, s, second: bool = False, logabs: bool = False):
        """``(arg det M, t)``, with ``second`` also ``t'``, with ``logabs`` also ``log|det M|``."""
        s = np.asarray(s, dtype=complex).ravel()
        P, (n, L) = s.size, self.Ct.shape
        R = np.broadcast_to(self.Ct[:, None, :], (n, P, L)).astype(complex)
        flat = lambda X: X.reshape(n, P * L)
        proj = lambda X: (self.St @ flat(X)).reshape(L, P, L).transpose(1, 0, 2)   # (P, L, L)
        with np.errstate(all="ignore"):
            Y, diag = self._backsolve(s, R)                       # T^-1 C~
            W, _ = self._backsolve(s, (self.BB @ flat(Y)).reshape(n, P, L))   # T^-1 T_D T^-1 C~
            G, G1 = proj(Y), -proj(W)
            G2 = None
            if second:
                V, _ = self._backsolve(s, (self.BB @ flat(W)).reshape(n, P, L))
                G2 = 2 * proj(V)
        return _det_terms(s, diag.T, self.bb, self.tau, G, G1, G2, logabs)


def _det_terms(s, diag, bb, tau, G, G1, G2, logabs):
    """``arg det M``, ``t`` [, ``t'``] [, ``log|det M|``] from the delay-free pencil's factors
    ``diag = s b_i + a_i`` (P, N) and ``G = S P^-1 C`` with its first two derivatives
    (P, L, L) at the points ``s`` (P,): ``det M = det P det K``, ``K = I + Phi G`` (rows of
    ``K`` scaled by ``d_l``, module docstring of :class:`LowRank`).  One implementation for
    :class:`LowRank` and :class:`SparseLU`."""
    L = tau.size
    with np.errstate(all="ignore"):
        logd = np.minimum(0.0, s.real[:, None] * tau + SCALE_FROM)       # (P, L)
        ph = np.exp(-s[:, None] * tau + logd)[:, :, None]                # d_l e^{-s tau_l}
        tau = tau[:, None]
        K = np.exp(logd)[:, :, None] * np.eye(L) + ph * G
        K1 = -tau * ph * G + ph * G1
        sign, lab = np.linalg.slogdet(K)
        X1 = _solve(K, K1)
        phase = np.angle(diag).sum(axis=1) + np.angle(sign)
        r = bb[None, :] / diag
        t = r.sum(axis=1) + np.trace(X1, axis1=-2, axis2=-1)
        out = [phase, t]
        if G2 is not None:
            K2 = tau ** 2 * ph * G - 2 * tau * ph * G1 + ph * G2
            X2 = _solve(K, K2)
            tp = (-(r ** 2).sum(axis=1) + np.trace(X2, axis1=-2, axis2=-1)
                  - np.einsum("pij,pji->p", X1, X1))
            out.append(tp)
        if logabs:
            out.append(np.log(np.abs(diag)).sum(axis=1) + lab - logd.sum(axis=1))
    return tuple(out)


class SparseLU:
    """:class:`LowRank`'s values (``arg det M``, ``t``, ``t'``, ``log|det M|``) for a sparse
    model: the same ``det M = det P det K``, with ``G = S P^-1 C`` and its derivatives
    ``G' = -S P^-1 D P^-1 C``, ``G'' = 2 S P^-1 D P^-1 D P^-1 C`` from one sparse LU of the
    delay-free ``P(s) = s D + B`` per point (SuperLU, solves with ``L`` columns) instead of
    the dense QZ form's back-substitutions, and ``det P = c prod_i (s b_i + a_i)`` from the
    pencil's homogeneous eigenvalues ``(a_i, b_i)`` (one real QZ, no vectors; infinite ones
    have ``b_i = 0``).  Cost per point ``O(nnz(LU) L)`` instead of ``O(N^2 L)``; nothing is
    stacked over more points than the memory budget holds.
    """

    def __init__(self, engine: Engine, pattern=None):
        L = engine.n_links
        linalg.check_eig_time(engine.n_variables)
        ab = scipy.linalg.eigvals(engine.B, engine.D, homogeneous_eigvals=True)
        self.aa, self.bb = ab[0], ab[1]
        scale = np.abs(engine.B).max() + np.abs(engine.D).max()
        self.ok = bool(np.all(np.abs(self.aa) + np.abs(self.bb) > 1e-12 * max(scale, 1e-300)))
        self.pat = linalg.SparsePattern(engine.D, engine.B, np.zeros((engine.n_variables, 0)),
                                        np.zeros((0, engine.n_variables)))
        self.D = scipy.sparse.csr_array(engine.D)
        self.C = engine.C.astype(complex)
        self.j = engine.link_variable_index
        self.tau = engine.link_tau
        self.L = L

    def __call__(self, s, second: bool = False, logabs: bool = False):
        """``(arg det M, t)``, with ``second`` also ``t'``, with ``logabs`` also ``log|det M|``."""
        s = np.asarray(s, dtype=complex).ravel()
        P, L, n = s.size, self.L, self.pat.n
        G = np.full((P, L, L), np.nan, complex)
        G1, G2 = np.full_like(G, np.nan), (np.full_like(G, np.nan) if second else None)
        no = np.zeros((1, 0), complex)
        for blk in linalg.blocks(P, 16.0 * (self.pat.nnz + 4 * n * L)):
            data = self.pat.data(s[blk], np.broadcast_to(no, (blk.stop - blk.start, 0)))
            for i, p in enumerate(range(blk.start, blk.stop)):
                clock.check()
                if not np.isfinite(s[p]):
                    continue
                lu = linalg.splu(self.pat.matrix(data[i]))
                if lu is None:
                    continue
                with np.errstate(all="ignore"):
                    Y = linalg.lu_solve(lu, self.C)                     # P^-1 C
                    W = linalg.lu_solve(lu, self.D @ Y)                 # P^-1 D P^-1 C
                    G[p], G1[p] = Y[self.j], -W[self.j]
                    if second:
                        G2[p] = 2 * linalg.lu_solve(lu, self.D @ W)[self.j]
        with np.errstate(all="ignore"):
            diag = s[:, None] * self.bb[None, :] + self.aa[None, :]
        return _det_terms(s, diag, self.bb, self.tau, G, G1, G2, logabs)
