"""Linear-algebra kernels of the delay model: ``M(s)``, its derivatives and the one batched solve.

One concept, the characteristic matrix ``M(s)`` and its solves: every kernel that builds or
solves ``M`` lives here, so that there is one of each.

The characteristic matrix of the model ``D x' + B x + sum_l C[:, l] x_{j(l)}(t - tau_l) = E u``
(paper eqs. 4-7) with link factors ``f_l(s)`` -- the exact ``e^{-s tau_l}`` or a rational
``F_l(s tau_l)`` (paper eqs. 10-11) -- is

    M(s) = s D + B + C diag(f(s)) S,        S[l, j(l)] = 1.

Every part of the tool builds ``M`` with :func:`characteristic_matrix` (or its derivatives with
:func:`characteristic_derivatives`) and solves with :func:`solve`, so all of them agree to the
last bit and flag near-singular points with the same threshold :data:`RCOND_MIN`.  Pure
mathematics on arrays: nothing here knows an engine.

Memory is proportional to the work, not to points x ``N^2``: :func:`solve_characteristic`
builds and solves ``M`` in blocks of points sized to the memory budget (:func:`memory_budget`,
256 MB by default), and from :data:`SPARSE_MIN_N` variables on, when ``M`` is sparse (engine
models are: each equation touches a few variables), it factors each point with a sparse LU
(SuperLU, :func:`scipy.sparse.linalg.splu`) on the pattern of ``D``, ``B`` and ``C S``: the
same equilibration and the same solution as the dense path (to rounding).  Other kernels that
stream over points size their blocks with :func:`blocks`.
"""

from __future__ import annotations

import contextlib
import functools
import math
import os
import time
import warnings
from dataclasses import dataclass

import numpy as np
import scipy.linalg
import scipy.sparse
import scipy.sparse.linalg

from . import clock
from .errors import InputError

__all__ = ["RCOND_MIN", "physical_memory", "check_eig_time", "characteristic_matrix",
           "characteristic_derivatives", "solve", "solve_characteristic", "equilibrated_rcond",
           "Budget", "memory_budget", "budget", "blocks", "SPARSE_MIN_N", "SPARSE_DENSITY",
           "SparsePattern", "sparse_pattern", "splu", "lu_solve"]

#: Smallest acceptable reciprocal 1-norm condition number of an equilibrated ``M``: below it a
#: solve is untrustworthy (a characteristic root on or next to the point).
RCOND_MIN = 1e-12

#: From this size on, :func:`solve` factors each member once (LAPACK ``getrf``) and estimates
#: its condition number (``gecon``) instead of forming the inverse: a 3,000-variable model's
#: static gains in about a second instead of a minute.
LARGE_N = 256

#: From this size on :func:`solve_characteristic` uses the sparse LU when ``M``'s pattern holds
#: at most :data:`SPARSE_DENSITY` of its entries (below it the batched dense LU is faster).
SPARSE_MIN_N = 64
SPARSE_DENSITY = 0.05


@dataclass(frozen=True)
class Budget:
    """What the streamed kernels may use.

    Attributes
    ----------
    bytes : int
        Working memory of one block of points (default 256 MB, environment variable
        ``SELECTOR_MEMORY_MB``); the kernels size their blocks of points to it (at least one
        point a block).
    sparse : bool
        Use the sparse LU where ``M`` is sparse (default); False (``SELECTOR_SPARSE=0``): every
        block one dense batched solve (the baseline the benchmarks compare with).
    """

    bytes: int = 256 << 20
    sparse: bool = True

    def __post_init__(self):
        if not (isinstance(self.bytes, int) and self.bytes > 0):
            raise ValueError(f"memory budget must be a positive number of bytes, got {self.bytes!r}")


def _from_environment() -> Budget:
    """The default budget, or the one of ``SELECTOR_MEMORY_MB`` (MB) and ``SELECTOR_SPARSE``
    (``0``: never the sparse LU) when they are set."""
    mb, sparse = os.environ.get("SELECTOR_MEMORY_MB", ""), os.environ.get("SELECTOR_SPARSE", "")
    try:
        size = float(mb) if mb.strip() else 256.0
    except ValueError:
        size = float("nan")
    if not (math.isfinite(size) and size > 0):
        raise InputError(f"SELECTOR_MEMORY_MB must be a positive number of MB, got {mb!r}")
    if sparse.strip().lower() not in ("", "0", "1", "no", "yes", "false", "true"):
        raise InputError(f"SELECTOR_SPARSE must be 0 or 1, got {sparse!r}")
    return Budget(max(1, int(size * (1 << 20))),
                  sparse.strip().lower() not in ("0", "no", "false"))


_BUDGET: list[Budget] = []


def budget() -> Budget:
    """The memory budget in force (:func:`memory_budget`; the default from the environment,
    read once: ``SELECTOR_MEMORY_MB``, ``SELECTOR_SPARSE``)."""
    if not _BUDGET:
        _BUDGET.append(_from_environment())
    return _BUDGET[-1]


@contextlib.contextmanager
def memory_budget(mb: float | None = None, *, sparse: bool | None = None):
    """Run the enclosed code with another memory budget (MB) and/or sparse-LU choice.

    Examples
    --------
    >>> with memory_budget(64):
    ...     budget().bytes >> 20
    64
    >>> budget().bytes >> 20
    256
    """
    old = budget()
    new = Budget(old.bytes if mb is None else int(mb * (1 << 20)),
                 old.sparse if sparse is None else bool(sparse))
    _BUDGET.append(new)
    try:
        yield new
    finally:
        _BUDGET.pop()


def physical_memory() -> int | None:
    """Bytes of memory this process can have: the machine's, or its control group's limit where
    that is smaller (a container's); None where neither can be read.

    Examples
    --------
    >>> m = physical_memory()
    >>> m is None or m > 0
    True
    """
    try:
        total = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (AttributeError, ValueError, OSError):
        total = None
    try:
        with open("/sys/fs/cgroup/memory.max") as f:
            text = f.read().strip()
        if text.isdigit():
            total = int(text) if total is None else min(total, int(text))
    except OSError:
        pass
    return total if total and total > 0 else None


def blocks(n: int, bytes_per_point: float):
    """Slices of ``range(n)`` holding as many points as the memory budget allows.

    Examples
    --------
    >>> [(b.start, b.stop) for b in blocks(5, budget().bytes / 2)]
    [(0, 2), (2, 4), (4, 5)]
    """
    step = max(1, int(budget().bytes // max(1.0, float(bytes_per_point))))
    for a in range(0, n, step):
        yield slice(a, min(n, a + step))


#: Order from which a dense QZ is timed before it starts under a deadline (below it, a few
#: seconds at most on any machine this runs on).
QZ_TIMED_N = 400
_QZ_RATE: list = []


def check_eig_time(n: int) -> None:
    """Under a deadline (:mod:`selector.clock`), raise :class:`~selector.clock.TimeUp` before a
    dense eigenvalue computation (QZ) of order ``n`` that cannot end in the time left: LAPACK
    cannot be stopped halfway (a 3,000-variable model's small-gain test ran a minute past a
    30 s limit), so its time is estimated first, ``n^3`` times the seconds per ``n^3`` of a QZ
    of order 120 timed here (once a process, only when a deadline is in force and ``n >=``
    :data:`QZ_TIMED_N`; about 1.5 times the time of a generic pencil: on the safe side).
    Every dense eigenvalue computation of the exact verdict and the roots calls it first."""
    left = clock.remaining()
    if left is None or n < QZ_TIMED_N:
        return
    if not _QZ_RATE:
        rng = np.random.default_rng(0)
        m = 120
        A, E = rng.standard_normal((m, m)), np.eye(m) + 0.1 * rng.standard_normal((m, m))
        t = time.perf_counter()
        scipy.linalg.eigvals(A, E, homogeneous_eigvals=True)
        _QZ_RATE.append((time.perf_counter() - t) / m ** 3)
    if _QZ_RATE[0] * n ** 3 > left:
        raise clock.TimeUp(clock.phase() or "eigenvalues")


def finite_eigenvalues(E: np.ndarray, A: np.ndarray, *, singular: bool = False):
    """Finite eigenvalues of ``E x' = A x`` (generalized problem ``A v = lambda E v``).

    ``E`` and ``A`` are scaled to unit norm first; an eigenvalue is infinite when
    ``|beta| <= 1e-10 |alpha|`` in the scaled pencil.  With ``singular``, None for a singular
    pencil (``det(lambda E - A) == 0`` for every ``lambda``: a pair ``alpha = beta = 0``).

    Examples
    --------
    >>> finite_eigenvalues(np.diag([1.0, 0.0]), np.diag([-2.0, 1.0])).tolist()
    [(-2+0j)]
    >>> print(finite_eigenvalues(np.zeros((1, 1)), np.zeros((1, 1)), singular=True))
    None
    """
    nE, nA = np.linalg.norm(E), np.linalg.norm(A)
    if A.size == 0:
        return np.zeros(0, complex)
    if nE == 0:                              # no finite eigenvalue (singular only if A is too)
        return None if singular and nA == 0 else np.zeros(0, complex)
    nA = nA or 1.0
    check_eig_time(A.shape[0])
    alpha, beta = scipy.linalg.eigvals(A / nA, E / nE, homogeneous_eigvals=True)
    if singular and np.any((np.abs(alpha) <= 1e-13) & (np.abs(beta) <= 1e-13)):
        return None
    keep = np.abs(beta) > 1e-10 * np.abs(alpha)
    lam = alpha[keep] / beta[keep] * (nA / nE)
    # clean the conjugate symmetry of a real pencil
    return np.where(np.abs(lam.imag) <= 1e-12 * np.maximum(1.0, np.abs(lam)), lam.real + 0j, lam)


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


_NEGATIVE_ZERO = np.array(-0.0).view(np.int64)


def _scale(A, d, out=None, bounded: bool = False):
    """``A / d`` for real ``d > 0`` broadcast over ``A`` (into ``out``), bit for bit.

    numpy divides ``a + bj`` by ``d`` cast to ``d + 0j`` as ``((a + 0 b) / d, (b - 0 a) / d)``
    with ``1/d`` formed once: where no part of ``A`` is -0 or non-finite that is both parts
    times ``1/d``, which is 2x faster than the complex division (the equilibration's cost).
    ``bounded``: ``d`` is a max-abs of ``A`` along the broadcast axis, so ``A`` is finite where
    ``d`` is (not checked again).
    """
    A = np.asarray(A)
    if not (np.iscomplexobj(A) and A.dtype == complex and A.flags.c_contiguous and A.size):
        return np.divide(A, d, out=out)
    parts, d = A.view(float), np.asarray(d, float)
    if not (np.isfinite(d).all() and d.ndim and (bounded or np.isfinite(parts).all())) or \
            (parts.view(np.int64) == _NEGATIVE_ZERO).any():
        return np.divide(A, d, out=out)
    inv = 1.0 / d
    if inv.shape[-1] != 1:                      # one factor per column: for both of its parts
        inv = np.repeat(inv, 2, axis=-1)
    res = np.multiply(parts, inv, out=None if out is None else out.view(float))
    return res.view(complex) if out is None else out


def _max_abs(A, axis: int) -> np.ndarray:
    """``np.abs(A).max(axis, keepdims=True)`` by halving: elementwise maxima of two halves
    (overlapping by one when odd) until one is left.  A maximum is exact, so the same numbers
    (NaN kept), 2-4x faster than numpy's reduction along a short axis of a stack."""
    a = np.moveaxis(np.abs(A), axis, 0)
    if not len(a):
        return np.abs(A).max(axis=axis, keepdims=True)     # numpy's error for an empty axis
    while len(a) > 1:
        h = (len(a) + 1) // 2
        a = np.maximum(a[:h], a[len(a) - h:])
    return np.moveaxis(a, 0, axis)


def _equilibrate(M):
    """Max-abs row then column scaling: ``Ms = M / r / c`` (the rows of an engine model are in
    different units, which would inflate the condition number artificially)."""
    r = _max_abs(M, -1)
    r[r == 0] = 1.0
    Ms = _scale(M, r, bounded=True)
    c = _max_abs(Ms, -2)
    c[c == 0] = 1.0
    return _scale(Ms, c, out=Ms, bounded=True), r, c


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
        X, rcond = _solve_large(Ms, _scale(R, r), condition)
        return _scale(X, np.swapaxes(c, -1, -2), out=X), (rcond if condition else None)
    if not condition:
        X = _batched(Ms, _scale(R, r))
        return _scale(X, np.swapaxes(c, -1, -2), out=X), None
    n = M.shape[-1]
    Rr = np.broadcast_to(_scale(R, r), M.shape[:-1] + (k,))
    rhs = np.concatenate([Rr, np.broadcast_to(np.eye(n), M.shape)], axis=-1)
    sol = _batched(Ms, rhs)
    inv = sol[..., k:]
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
        rcond = 1.0 / (np.abs(Ms).sum(axis=-2).max(axis=-1) * np.abs(inv).sum(axis=-2).max(axis=-1))
    rcond = np.where(np.isfinite(rcond), rcond, 0.0)
    X = np.ascontiguousarray(sol[..., :k])
    return _scale(X, np.swapaxes(c, -1, -2), out=X), rcond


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


# --- streamed solve of the characteristic system -----------------------------------------------
class SparsePattern:
    """The union sparsity pattern of ``s D + B + C diag(f) S`` in CSC order, with the values
    of ``D`` and ``B`` and the map of the link factors onto it: ``data(s, f) = s d + b + f Cm``.

    Attributes
    ----------
    rows, cols, indptr : ndarray of int
        The pattern in CSC order (``rows``: the row indices, ``indptr``: column starts).
    d, b : ndarray (nnz,)
        ``D`` and ``B`` on the pattern.
    Cm : ndarray (L, nnz)
        ``C[:, l]`` placed on column ``j(l)``: ``C diag(f) S`` on the pattern is ``f @ Cm``.
    """

    def __init__(self, D, B, C, S):
        n = D.shape[0]
        CS = np.abs(C) @ np.abs(S)                            # where a link's term lands
        mask = (D != 0) | (B != 0) | (CS != 0)
        cols, rows = np.nonzero(mask.T)                       # CSC order: by column, then row
        self.n, self.nnz = n, rows.size
        self.rows, self.cols = rows, cols
        self.indptr = np.concatenate([[0], np.cumsum(np.bincount(cols, minlength=n))])
        self.d, self.b = D[rows, cols].astype(float), B[rows, cols].astype(float)
        # link l puts C[i, l] at (i, j(l)): the (nnz, L) map, dense in L (L is small)
        j = np.argmax(S != 0, axis=1) if S.size else np.zeros(0, int)
        self.Cm = (C[rows, :] * (cols[:, None] == j[None, :])).T.copy()     # (L, nnz)
        self.by_row = np.argsort(rows, kind="stable")
        counts = np.bincount(rows, minlength=n)
        self.row_ptr = np.concatenate([[0], np.cumsum(counts)])[:-1]
        self.empty_rows, self.empty_cols = counts == 0, np.diff(self.indptr) == 0

    @property
    def density(self) -> float:
        return self.nnz / max(1, self.n * self.n)

    def data(self, s, f, logw=None):
        """Entries of ``M`` at the points ``s`` (P,), factors ``f`` (P, L): (P, nnz); with
        ``logw`` (P, N), of ``s D W + B W + C diag(f) S`` (``D`` and ``B`` columns scaled)."""
        if logw is None:
            return s[:, None] * self.d + self.b + f @ self.Cm
        w = np.exp(logw[:, self.cols])
        return (s[:, None] * self.d + self.b) * w + f @ self.Cm

    def matrix(self, data):
        """One point's entries as a CSC matrix (real when they are)."""
        if np.iscomplexobj(data) and not data.imag.any():
            data = data.real                            # a strided view: SuperLU wants C order
        return scipy.sparse.csc_array((np.ascontiguousarray(data), self.rows, self.indptr),
                                      shape=(self.n, self.n))

    def _segmax(self, a, starts, empty):
        out = np.maximum.reduceat(a, starts, axis=-1) if a.shape[-1] else np.zeros(
            a.shape[:-1] + (self.n,))
        out[..., empty] = 0.0
        return out

    def equilibrate(self, data):
        """The max-abs row then column scaling of :func:`_equilibrate` on the entries."""
        a = np.abs(data)
        r = self._segmax(a[:, self.by_row], np.minimum(self.row_ptr, max(self.nnz - 1, 0)),
                         self.empty_rows)
        r[r == 0] = 1.0
        ms = data / r[:, self.rows]
        c = self._segmax(np.abs(ms), np.minimum(self.indptr[:-1], max(self.nnz - 1, 0)),
                         self.empty_cols)
        c[c == 0] = 1.0
        return ms / c[:, self.cols], r, c


def sparse_pattern(D, B, C, S) -> SparsePattern | None:
    """The :class:`SparsePattern` of ``M`` when the sparse LU is to be used (the budget allows
    it, ``N >=`` :data:`SPARSE_MIN_N`, density ``<=`` :data:`SPARSE_DENSITY`), else None."""
    if not budget().sparse or D.shape[0] < SPARSE_MIN_N:
        return None
    if np.count_nonzero(D) + np.count_nonzero(B) > 2 * SPARSE_DENSITY * D.size:
        return None
    pat = SparsePattern(np.asarray(D, float), np.asarray(B, float), np.asarray(C, float),
                        np.asarray(S, float))
    return pat if pat.density <= SPARSE_DENSITY else None


def splu(A):
    """SuperLU of a sparse matrix (the one ordering every sparse kernel uses); None when it
    is exactly singular."""
    try:
        return scipy.sparse.linalg.splu(A, permc_spec="MMD_AT_PLUS_A")
    except RuntimeError:
        return None


#: Right-hand sides per SuperLU solve: its solve with 64 or more columns at once is 1000x
#: slower than in chunks (measured, scipy 1.17: 500 columns 0.9 s, in chunks of 32 4 ms).
_RHS_CHUNK = 32


def lu_solve(lu, R, trans: str = "N"):
    """``A^-1 R`` (or ``A^-T``, ``A^-H``) from a SuperLU factorization, in chunks of columns."""
    R = np.asarray(R)

    def one(Rc):
        try:
            return lu.solve(Rc, trans=trans)
        except TypeError:               # a real factorization, complex right-hand sides
            return lu.solve(Rc.real.copy(), trans=trans) + 1j * lu.solve(Rc.imag.copy(),
                                                                          trans=trans)
    if R.ndim == 1 or R.shape[1] <= _RHS_CHUNK:
        return one(R)
    return np.concatenate([one(np.ascontiguousarray(R[:, a:a + _RHS_CHUNK]))
                           for a in range(0, R.shape[1], _RHS_CHUNK)], axis=1)


def _inverse_norm1(lu, n: int, dtype) -> float:
    """``||A^-1||_1`` estimated from the LU of ``A``: Hager's method with Higham's safeguard
    (LAPACK ``xLACON``, what ``gecon`` of the dense path uses), a few single-vector solves."""
    trans = "H" if np.issubdtype(dtype, np.complexfloating) else "T"
    x = np.full(n, 1.0 / n, dtype)
    est, last = 0.0, -1
    for it in range(5):
        y = lu.solve(x)
        new = float(np.abs(y).sum())
        if not np.isfinite(new):
            return np.inf
        if it and new <= est:
            break
        est = new
        a = np.abs(y)
        xi = np.where(a > 0, y / np.where(a > 0, a, 1.0), 1.0).astype(dtype)
        z = lu.solve(xi, trans=trans)
        j = int(np.argmax(np.abs(z)))
        if it and j == last:
            break
        x, last = np.zeros(n, dtype), j
        x[j] = 1.0
    alt = ((-1.0) ** np.arange(n) * (1.0 + np.arange(n) / max(n - 1, 1))).astype(dtype)
    return max(est, 2.0 * float(np.abs(lu.solve(alt)).sum()) / (3.0 * n))


def _sparse_point(pat: SparsePattern, ms, rhs, condition: bool):
    """One point: SuperLU of the equilibrated ``M`` (entries ``ms``), ``X`` and the reciprocal
    1-norm condition estimate (:func:`_inverse_norm1`); None and 0 when exactly singular."""
    A = pat.matrix(ms)
    lu = splu(A)
    if lu is None:                                            # exactly singular
        return None, 0.0
    x = lu_solve(lu, rhs)
    if not np.all(np.isfinite(x)):
        return None, 0.0
    if not condition:
        return x, 1.0
    with np.errstate(all="ignore"):
        norm = np.add.reduceat(np.abs(ms), pat.indptr[:-1]).max() if pat.nnz else 0.0
        rc = 1.0 / (norm * _inverse_norm1(lu, pat.n, A.dtype))
    return x, (float(rc) if np.isfinite(rc) else 0.0)


def solve_characteristic(s, D, B, C, S, factors, R, *, condition: bool = True, rows=None):
    """``X = M(s)^-1 R`` at many points, ``M(s) = s D + B + C diag(f) S``, streamed in blocks.

    The one solve of the characteristic system at many points (frequency grids, refinement
    points): each block of points is built and solved within the memory budget
    (:func:`memory_budget`), never the whole ``(points, N, N)`` stack.  A sparse ``M``
    (``N >=`` :data:`SPARSE_MIN_N`, pattern density ``<=`` :data:`SPARSE_DENSITY`) is factored
    point by point with SuperLU; a dense one block by block with :func:`solve`.  Both
    equilibrate rows and columns alike, so their solutions agree to rounding.

    Parameters
    ----------
    s : array_like of complex, shape (P,)
    D, B : ndarray, shape (N, N)
    C : ndarray, shape (N, L)
    S : ndarray, shape (L, N)
    factors : array_like of complex, shape (P, L)
    R : ndarray, shape (N, K)
    condition : bool
        Also return the reciprocal 1-norm condition number of each equilibrated ``M``
        (:func:`solve`; an estimate on the sparse path, like the large-``N`` dense one).
    rows : array_like of int, optional
        Keep only these rows of ``X`` (the output memory is then ``P x len(rows) x K``).

    Returns
    -------
    X : ndarray, shape (P, N or len(rows), K)
        NaN at exactly singular points.
    rcond : ndarray, shape (P,), or None

    Examples
    --------
    >>> import numpy as np
    >>> X, rc = solve_characteristic([1j], np.eye(1), np.eye(1), np.array([[0.5]]), np.eye(1),
    ...                              np.exp(-1j * 0.1)[None, None], np.ones((1, 1)))
    >>> print(f"{X[0, 0, 0]:.4f} {rc[0]:.6f}")        # 1 / (1 + 1j + 0.5 e^{-0.1j})
    0.4761-0.3021j 1.000000
    """
    s = np.atleast_1d(np.asarray(s, dtype=complex)).ravel()
    f = np.asarray(factors, dtype=complex).reshape(s.size, -1)
    D, B, C, S = (np.asarray(a, dtype=float) for a in (D, B, C, S))
    R = np.asarray(R)
    n, k = D.shape[0], R.shape[-1]
    keep = np.arange(n) if rows is None else np.asarray(rows, int)
    X = np.empty((s.size, keep.size, k), dtype=np.result_type(R, complex))
    rcond = np.zeros(s.size) if condition else None
    pat = sparse_pattern(D, B, C, S)
    if pat is not None:
        for blk in blocks(s.size, 16.0 * (6 * pat.nnz + 3 * n * max(k, 1))):
            clock.check()
            ms, r, c = pat.equilibrate(pat.data(s[blk], f[blk]))
            for i, p in enumerate(range(blk.start, blk.stop)):
                x, rc = _sparse_point(pat, ms[i], R / r[i][:, None], condition)
                X[p] = np.nan if x is None else (x / c[i][:, None])[keep]
                if condition:
                    rcond[p] = rc
        return X, rcond
    per_point = 16.0 * n * (n + k) * (8 if n < LARGE_N and condition else 5)
    for blk in blocks(s.size, per_point):
        clock.check()
        M = characteristic_matrix(s[blk], D, B, C, S, f[blk])
        x, rc = solve(M, R, condition=condition)
        X[blk] = x[:, keep]
        if condition:
            rcond[blk] = rc
    return X, rcond
