"""The delay-difference (neutral) part of a DDAE and a proven bound on right-half-plane roots.

With ``D = U diag(Sigma_r, 0) V^T`` the algebraic block of ``U^T M(s) V`` is
``B22 + sum_l C22_l e^{-s tau_l}``; its difference operator decides whether the model is of
neutral type (infinite root chains along vertical lines) and, for index-1 models, gives the
bound ``R(sigma)`` on ``|s|`` of every root with ``Re s >= sigma`` (:func:`root_bound`) from which
the right edge of the search box is proven (:func:`sigma_max`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ...model import Engine

__all__ = ["NeutralInfo", "neutral_check", "root_bound", "sigma_max"]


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
    """Extract the delay-difference operator of a DDAE and decide neutrality and strong stability.

    Examples
    --------
    >>> from selector.model import Engine
    >>> e = Engine(name="x", variables=("x", "y"), inputs=(), equations=("a", "b"),
    ...            D=[[1, 0], [0, 0]], B=[[1, -1], [-1, 1]], C=[[0.0], [-0.5]],
    ...            E=np.zeros((2, 0)), links=[("y", "d")], delays={"d": 1.0})
    >>> info = neutral_check(e)              # 0 = -y + 0.5 y(t - 1) + x: neutral, rho = 0.5
    >>> info.neutral, round(info.radius, 6), info.strongly_stable
    (True, 0.5, True)
    """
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

    Examples
    --------
    >>> from selector.model import Engine
    >>> e = Engine(name="x", variables=("x",), inputs=(), equations=("e",), D=[[1.0]],
    ...            B=[[0.0]], C=[[1.0]], E=np.zeros((1, 0)), links=[("x", "d")], delays={"d": 1.0})
    >>> float(root_bound(e, 0.0))            # s + e^{-s} = 0, Re s >= 0: |s| <= |e^{-s}| <= 1
    1.0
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
    Hs = sum((np.abs(B22i @ c[r:, r:]) * e for c, e in zip(b.C, ex)), np.zeros((n - r, n - r)))
    if np.max(np.abs(np.linalg.eigvals(Hs))) >= 1.0 - 1e-9:
        return None
    g = nrm(B22i) * nrm(np.linalg.inv(np.eye(n - r) - Hs))
    return (b11 + blk(0, r, r, n) * g * blk(r, n, 0, r)) / b.sig_r


def sigma_max(engine: Engine) -> float | None:
    """Smallest convenient ``sigma`` with ``sigma > R(sigma)``: no root has ``Re s > sigma``.

    Examples
    --------
    >>> from selector.model import Engine
    >>> e = Engine(name="x", variables=("x",), inputs=(), equations=("e",), D=[[1.0]],
    ...            B=[[0.0]], C=[[1.0]], E=np.zeros((1, 0)), links=[("x", "d")], delays={"d": 1.0})
    >>> bool(sigma_max(e) > root_bound(e, sigma_max(e)))
    True
    """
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


