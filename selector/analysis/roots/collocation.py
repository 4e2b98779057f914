"""Candidate roots: Chebyshev collocation of the infinitesimal generator (as in TRACE-DDE / DDE-BIFTOOL).

Only the histories of the delayed variables are discretized, each on ``[-max tau of that
variable, 0]``; singular ``D`` (algebraic rows) makes the pencil singular at infinity and the
infinite eigenvalues are dropped.  The eigenvalues are candidates only: the driver refines each
by Newton on the exact ``det M`` and keeps those with a small backward error.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg

from ...linalg import check_eig_time
from ...model import Engine

__all__ = ["collocation_eigenvalues", "default_nodes", "required_nodes", "NODES_MAX", "NODES_CAP"]

#: Chebyshev degree per delayed variable of the first collocation (from the box radius).
NODES_CAP = 240
#: Largest degree of the refined collocation (twice the first one at most).
NODES_MAX = 480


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


def default_nodes(engine: Engine, radius: float) -> np.ndarray:
    """Collocation nodes per delayed variable: resolves ``e^{lambda theta}`` for ``|lambda| <= radius``.

    ``ceil(0.7 radius taubar_j) + 12``, clipped to ``[12, NODES_CAP]``.
    """
    return np.clip(required_nodes(engine, radius), 12, NODES_CAP).astype(int)


def required_nodes(engine: Engine, radius: float) -> np.ndarray:
    """Unclipped ``ceil(0.7 radius taubar_j) + 12`` per delayed variable ``j``."""
    J = np.unique(engine.link_variable_index)
    taus = np.array([engine.link_tau[engine.link_variable_index == j].max() for j in J])
    return np.ceil(0.7 * radius * taus) + 12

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

    Examples
    --------
    >>> from selector.model import Engine
    >>> e = Engine(name="x", variables=("x",), inputs=(), equations=("e",), D=[[1.0]],
    ...            B=[[0.0]], C=[[1.0]], E=np.zeros((1, 0)), links=[("x", "d")], delays={"d": 1.0})
    >>> lam = collocation_eigenvalues(e, 30)             # s + e^{-s} = 0: -0.3181 + 1.3372j
    >>> complex(np.round(lam[np.argmin(np.abs(lam - (-0.3 + 1.3j)))], 4))
    (-0.3181+1.3372j)
    """
    n = engine.n_variables
    J = np.unique(engine.link_variable_index)
    if J.size == 0 or not np.any(engine.link_tau > 0):
        check_eig_time(n)
        w = scipy.linalg.eigvals(-engine.B, engine.D, homogeneous_eigvals=True)
        return _finite(w)
    if nodes is None:
        nodes = default_nodes(engine, radius)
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
    check_eig_time(size)
    w = scipy.linalg.eigvals(A, E, homogeneous_eigvals=True)
    return _finite(w)


def _finite(w):
    alpha, beta = w
    keep = np.abs(beta) > 1e-10 * np.abs(alpha)
    return alpha[keep] / beta[keep]

