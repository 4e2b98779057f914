"""Linear-algebra kernels of the delay model: ``M(s)``, its derivatives and the one batched solve.

The characteristic matrix of the model ``D x' + B x + sum_l C[:, l] x_{j(l)}(t - tau_l) = E u``
(paper eqs. 4-7) with link factors ``f_l(s)`` -- the exact ``e^{-s tau_l}`` or a rational
``F_l(s tau_l)`` (paper eqs. 10-11) -- is

    M(s) = s D + B + C diag(f(s)) S,        S[l, j(l)] = 1.

Every part of the tool builds ``M`` with :func:`characteristic_matrix` (or its derivatives with
:func:`characteristic_derivatives`) and solves with :func:`solve`, so all of them agree to the
last bit and flag near-singular points with the same threshold :data:`RCOND_MIN`.  Pure
mathematics on arrays: nothing here knows an engine.
"""

from __future__ import annotations

import functools
import warnings

import numpy as np
import scipy.linalg

__all__ = ["RCOND_MIN", "characteristic_matrix", "characteristic_derivatives", "solve",
           "equilibrated_rcond"]

#: Smallest acceptable reciprocal 1-norm condition number of an equilibrated ``M``: below it a
#: solve is untrustworthy (a characteristic root on or next to the point).
RCOND_MIN = 1e-12

#: From this size on, :func:`solve` factors each member once (LAPACK ``getrf``) and estimates
#: its condition number (``gecon``) instead of forming the inverse: a 3,000-variable model's
#: static gains in about a second instead of a minute.
LARGE_N = 256


def _right_times(X, S):
    """``X @ S`` for a stack ``X`` (..., N, L) as ONE 2-D product: the batched form is a Python-
    level loop of small GEMMs that a multi-threaded BLAS runs 100x slower (20 delays: 12.5 s
    instead of 0.1 s)."""
    if X.shape[-1] == 0:                    # no links: reshape(-1, 0) is ambiguous
        return np.zeros(X.shape[:-1] + (S.shape[-1],), np.result_type(X, S))
    return (X.reshape(-1, X.shape[-1]) @ S).reshape(X.shape[:-1] + (S.shape[-1],))


def characteristic_matrix(s, D, B, C, S, factors) -> np.ndarray:
    """``M(s) = s D + B + C diag(f) S`` for a stack of points.

    Parameters
    ----------
    s : array_like of complex, shape (...)
    D, B : ndarray, shape (N, N)
    C : ndarray, shape (N, L)
    S : ndarray, shape (L, N)
        Link selection matrix.
    factors : array_like of complex, shape (..., L)
        Link factors ``f_l(s)`` at each point.

    Returns
    -------
    ndarray, shape (..., N, N)

    Examples
    --------
    >>> import numpy as np
    >>> D, B, C, S = np.eye(1), np.eye(1), np.array([[0.5]]), np.eye(1)
    >>> z = characteristic_matrix([1j], D, B, C, S, np.exp(-1j * 0.1)[None, None])[0, 0, 0]
    >>> print(f"{z:.4f}")
    1.4975+0.9501j
    """
    s = np.asarray(s, dtype=complex)
    f = np.asarray(factors, dtype=complex)
    delayed = _right_times(C * f[..., None, :], S)
    return s[..., None, None] * D + B + delayed


def characteristic_derivatives(s, D, B, C, S, tau):
    """Exact ``M(s)``, ``M'(s)`` and ``M''(s)`` (all factors ``e^{-s tau_l}``); each (..., N, N).

    ``M' = D - C diag(tau e^{-s tau}) S`` and ``M'' = C diag(tau^2 e^{-s tau}) S``.

    Examples
    --------
    >>> import numpy as np
    >>> M, M1, M2 = characteristic_derivatives([0.0], np.eye(1), np.zeros((1, 1)),
    ...                                        np.eye(1), np.eye(1), np.array([2.0]))
    >>> float(M[0, 0, 0].real), float(M1[0, 0, 0].real), float(M2[0, 0, 0].real)
    (1.0, -1.0, 4.0)
    """
    s = np.asarray(s, dtype=complex)
    tau = np.asarray(tau, dtype=float)
    phase = np.exp(-s[..., None] * tau)                                   # (..., L)
    M = characteristic_matrix(s, D, B, C, S, phase)
    M1 = D - _right_times(C * (tau * phase)[..., None, :], S)
    M2 = _right_times(C * (tau ** 2 * phase)[..., None, :], S)
    return M, M1, M2


def _equilibrate(M):
    """Max-abs row then column scaling: ``Ms = M / r / c`` (the rows of an engine model are in
    different units, which would inflate the condition number artificially)."""
    r = np.abs(M).max(axis=-1, keepdims=True)
    r[r == 0] = 1.0
    Ms = M / r
    c = np.abs(Ms).max(axis=-2, keepdims=True)
    c[c == 0] = 1.0
    return Ms / c, r, c


def _batched(Ms, rhs):
    """``np.linalg.solve`` over a stack; exactly singular members give NaN instead of raising."""
    try:
        return np.linalg.solve(Ms, rhs)
    except np.linalg.LinAlgError:
        out = np.full(np.broadcast_shapes(Ms.shape[:-2], rhs.shape[:-2]) + rhs.shape[-2:],
                      np.nan, dtype=np.result_type(Ms, rhs))
        Mb = np.broadcast_to(Ms, out.shape[:-2] + Ms.shape[-2:])
        Rb = np.broadcast_to(rhs, out.shape)
        for i in np.ndindex(out.shape[:-2]):
            try:
                out[i] = np.linalg.solve(Mb[i], Rb[i])
            except np.linalg.LinAlgError:
                pass
        return out


@functools.lru_cache(maxsize=None)
def _gecon(dtype):
    """LAPACK's condition estimator for ``dtype`` (looked up once, not per member)."""
    return scipy.linalg.get_lapack_funcs(("gecon",), dtype=dtype)[0]


def _solve_large(Ms, R, condition: bool):
    """:func:`solve` member by member for large ``N``: one LU each, the 1-norm condition number
    estimated by LAPACK ``gecon`` (Hager-Higham; within a small factor of the exact value the
    batched path computes), real arithmetic where a member is real (``s = 0``)."""
    batch = np.broadcast_shapes(Ms.shape[:-2], R.shape[:-2])
    n, k = Ms.shape[-1], R.shape[-1]
    X = np.full(batch + (n, k), np.nan, dtype=np.result_type(Ms, R))
    rcond = np.zeros(batch)
    Mb, Rb = np.broadcast_to(Ms, batch + (n, n)), np.broadcast_to(R, batch + (n, k))
    for i in np.ndindex(batch):
        A = Mb[i]
        if np.iscomplexobj(A) and not A.imag.any():
            A = A.real                          # 4x cheaper, the same numbers
        if not np.isfinite(A).all():
            continue
        with warnings.catch_warnings():         # an exactly singular member: NaN, rcond 0
            warnings.simplefilter("ignore", scipy.linalg.LinAlgWarning)
            lu, piv = scipy.linalg.lu_factor(A, check_finite=False)
        if not np.all(np.diag(lu)):
            continue
        X[i] = scipy.linalg.lu_solve((lu, piv), Rb[i], check_finite=False)
        if condition:
            rc, info = _gecon(lu.dtype)(lu, np.abs(A).sum(axis=0).max(), norm="1")
            rcond[i] = rc if info == 0 and np.isfinite(rc) else 0.0
    return X, rcond


def solve(M, R, *, condition: bool = True):
    """``X = M^-1 R`` for a stack of matrices, rows and columns equilibrated.

    Parameters
    ----------
    M : ndarray, shape (..., N, N)
    R : ndarray, shape (..., N, K)
    condition : bool
        Also return the reciprocal 1-norm condition number of each equilibrated ``M``, from its
        inverse computed in the same batched LU (one factorization for both).

    Returns
    -------
    X : ndarray, shape (..., N, K)
        NaN for exactly singular members.
    rcond : ndarray, shape (...), or None
        ``1 / (||Ms||_1 ||Ms^-1||_1)``, 0 for singular members; None unless ``condition``.
        Compare with :data:`RCOND_MIN`.  From ``N >=`` :data:`LARGE_N` on, LAPACK's estimate
        of the same number (one LU per member, no inverse).

    Examples
    --------
    >>> import numpy as np
    >>> X, rc = solve(np.array([[[2.0, 0.0], [0.0, 1e-3]]]), np.ones((1, 2, 1)))
    >>> X[0, :, 0].tolist(), float(rc[0])
    ([0.5, 1000.0], 1.0)
    """
    M = np.asarray(M)
    Ms, r, c = _equilibrate(M)
    R = np.asarray(R)
    k = R.shape[-1]
    if M.shape[-1] >= LARGE_N:
        X, rcond = _solve_large(Ms, R / r, condition)
        return X / np.swapaxes(c, -1, -2), (rcond if condition else None)
    if not condition:
        return _batched(Ms, R / r) / np.swapaxes(c, -1, -2), None
    n = M.shape[-1]
    Rr = np.broadcast_to(R / r, M.shape[:-1] + (k,))
    rhs = np.concatenate([Rr, np.broadcast_to(np.eye(n), M.shape)], axis=-1)
    sol = _batched(Ms, rhs)
    inv = sol[..., k:]
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
        rcond = 1.0 / (np.abs(Ms).sum(axis=-2).max(axis=-1) * np.abs(inv).sum(axis=-2).max(axis=-1))
    rcond = np.where(np.isfinite(rcond), rcond, 0.0)
    return sol[..., :k] / np.swapaxes(c, -1, -2), rcond


def equilibrated_rcond(M) -> np.ndarray:
    """Reciprocal 1-norm condition number of equilibrated ``M`` (stack or single matrix),
    the measure :func:`solve` uses.

    Examples
    --------
    >>> import numpy as np
    >>> print(f"{float(equilibrated_rcond(np.array([[1.0, 1.0], [1.0, 1.0 + 1e-14]]))):.2g}")
    2.5e-15
    """
    M = np.asarray(M, dtype=float if np.isrealobj(M) else complex)
    if M.size == 0:
        return np.ones(M.shape[:-2])
    _, rc = solve(M, np.zeros(M.shape[:-1] + (0,), dtype=M.dtype))
    return rc
