"""The exact delayed model integrated in time: the method of steps for the linear DDAE.

One concept, the method of steps for the exact DDAE (:func:`integrate`): the scheme, the
delayed values on its grid and the trajectory it yields.

The exact model is the linear delay differential-algebraic system (paper eqs. 4-6)

    D x'(t) + B x(t) + sum_l C[:, l] x_{j(l)}(t - tau_l) = E u(t),

in deviations from an equilibrium: zero history ``x(t) = 0`` for ``t < 0`` and a unit step of
one input, ``u = e_k`` for ``t > 0``.  It is integrated by the method of steps with a one-step,
L-stable, stiffly accurate, second-order scheme: the two-stage SDIRK of Alexander (1977),

    gamma = 1 - 1/sqrt(2),   c = (gamma, 1),   A = [[gamma, 0], [1 - gamma, gamma]],

applied to the DAE in the form ``D (X_i - x_n) = h sum_j a_ij F_j``,
``F = -B X - C Y + E u`` (``Y``: the delayed values at the stage time).  Both stages solve with
the same matrix ``D + h gamma B``: one LU for the whole run.  Since the method is stiffly
accurate (``x_{n+1} = X_2``) and ``A`` is invertible, the algebraic equations (rows in the left
null space of ``D``) hold exactly at every stage, so the scheme is second order for the
differential and the algebraic variables of an index-1 DDAE (Hairer & Wanner, *Solving ODEs II*,
sec. VI.1), and ``x_n`` enters only through ``D x_n``: no consistent start value is needed to
step.  The consistent value ``x(0+)`` (``D x`` continuous, the algebraic equations with the new
input; algebraic variables may jump at ``t = 0``) is still computed, as the first sample and as
the history the delays read.

Delayed values.  When every delay is an integer multiple of the step, ``tau_l = m_l h`` (the
default: :func:`exact_step_response` picks ``h`` as an integer fraction of the delays' common
divisor when there is a usable one), the delayed argument of stage ``i`` of step ``n`` is exactly
stage ``i`` of step ``n - m_l``: the stored stage value is used, with no interpolation.  Every
break point of the solution (``t = sum_l k_l tau_l``, where jumps and kinks propagate) is then a
grid point, each step integrates one smooth piece, and a jump is read from the correct side
(stage 2 of a step is the left limit at its end).  Otherwise the delayed value is the cubic
Lagrange interpolant through the four nearest stored stage values (times ``t_k`` and
``t_k + gamma h``), one-sided at ``t = 0``.  That is second order only for smooth enough
signals: :func:`discontinuity_orders` finds, from the structure, which variables can jump or
kink, and :func:`grid_links` the delays that must stay on the grid (a jump inside a step, e.g.
the chugging injector flow ``mu(0+) = v`` read as ``mu(t - tau)``, costs first order, with a
constant that depends on where it falls -- step halving then sees no clean order).  When not
all delays fit one grid within the work cap, those are kept on it; when even they cannot be,
the result says it is not reliable.  The example engines' delays are decimal (common divisor
0.1 ms), so all of them are on the grid by default.

Per step the work is matrix-vector only: in a block of ``b <= min_l m_l`` steps the delayed
values are all in the stored history, so their contribution is one batched product, and the
recursion ``x_{n+1} = Phi x_n + f_n`` (``Phi = M^-1 D ((1 - c) + c M^-1 D)``, ``c = (1 -
gamma)/gamma``) is a single small product per step, for every input at once.

Accuracy is estimated by step halving (Richardson): for a scheme of order ``p`` the error of
the finer solution is ``~ |y_h/2 - y_h| / (2^p - 1)`` (``p = 2``; the observed order, clipped to
``[1, 2]``, once three runs exist); :func:`exact_step_response` halves ``h`` until that, relative
to the response's range, is below the tolerance, or the work cap is reached (and then says so).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from fractions import Fraction

import numpy as np
import scipy.linalg

from ...arrays import frozen
from ...errors import InputError, NumericalError
from ...model import Engine

__all__ = ["GAMMA", "Trajectory", "commensurate_step", "discontinuity_orders", "grid_links",
           "plot_range_time", "integrate"]

#: Diagonal coefficient of the SDIRK scheme (Alexander 1977): L-stable, stiffly accurate, order 2.
GAMMA = 1.0 - math.sqrt(0.5)
_C = (1.0 - GAMMA) / GAMMA          # stage-2 weight of D (X1 - x_n), see _Stepper
_ALIGN_RTOL = 1e-6                  # tau/h closer than this to an integer: grid-aligned link


# --------------------------------------------------------------------------------------------
# results
# --------------------------------------------------------------------------------------------

@dataclass(frozen=True, eq=False)
class Trajectory:
    """Exact step responses from one run of the integrator, on the grid ``t_n = n h``.

    Attributes
    ----------
    t : ndarray, shape (n_t,)
    y : ndarray, shape (n_t, n_outputs, n_inputs)
        ``y[n, i, k]``: output ``outputs[i]`` at ``t[n]`` for a unit step of ``inputs[k]``.
        ``y[0]`` is the right limit ``x(0+)``; later samples are the left limits at the grid
        points (they differ only where an algebraic variable jumps, at break points).
    outputs, inputs : tuple of str
    h : float
        Step (s).
    aligned : bool
        Every delay is an integer multiple of ``h`` (no interpolation of the history).
    diverged_at : float or None
        Time at which the run stopped because the response left the plot range
        (see :func:`integrate`); ``None`` when it ran to the end.
    """

    t: np.ndarray
    y: np.ndarray
    outputs: tuple[str, ...]
    inputs: tuple[str, ...]
    h: float
    aligned: bool
    diverged_at: float | None = None

    def __post_init__(self):
        object.__setattr__(self, "t", frozen(self.t))
        object.__setattr__(self, "y", frozen(self.y))

    @property
    def steps(self) -> int:
        return self.t.size - 1


# --------------------------------------------------------------------------------------------
# the integrator
# --------------------------------------------------------------------------------------------
def commensurate_step(taus, max_denominator: int = 10 ** 7) -> float | None:
    """The largest step of which every delay is an integer multiple, or ``None``.

    Each delay is read as the nearest fraction with denominator at most ``max_denominator``
    (seconds); when that reproduces it to 1e-12 relative, the result is the greatest common
    divisor of the fractions.  Decimal delays (``0.0049``, ``0.011``) give ``1e-4``.

    Parameters
    ----------
    taus : array_like
        Delays (s), positive.
    max_denominator : int

    Returns
    -------
    float or None
        ``None`` for no delays or when a delay is not such a fraction.

    Examples
    --------
    >>> commensurate_step([0.0049, 0.011, 0.032, 0.0019, 0.0023])
    0.0001
    >>> commensurate_step([0.003])
    0.003
    """
    fr = []
    for tau in np.atleast_1d(np.asarray(taus, dtype=float)):
        f = Fraction(float(tau)).limit_denominator(max_denominator)
        if f <= 0 or abs(float(f) - tau) > 1e-12 * tau:
            return None
        fr.append(f)
    if not fr:
        return None
    g = fr[0]
    for f in fr[1:]:
        den = g.denominator * f.denominator // math.gcd(g.denominator, f.denominator)
        g = Fraction(math.gcd(int(g * den), int(f * den)), den)
    return float(g)


@dataclass(frozen=True)
class _SemiExplicit:
    """The index-1 DDAE split as ``x = P xi + G (E u - C y)``, ``xi' = W (E u - B x - C y)``.

    With ``D = U diag(sigma) V^T`` (rank ``r``) and ``xi = V1^T x``: the differential rows
    ``U1^T`` give ``sigma xi' = U1^T (E u - B x - C y)``; ``D x`` cannot jump, and the algebraic
    rows ``U2^T (B x + C y - E u) = 0`` determine ``x`` from ``xi`` through
    ``K = [V1^T; U2^T B]`` (invertible: index one).  Hence ``x(0+) = G E`` after a unit step from
    the zero equilibrium, and ``Delta x = G (E Delta u - C Delta y)`` at any jump.
    """

    P: np.ndarray          # (n, r)
    G: np.ndarray          # (n, n)
    W: np.ndarray          # (r, n)


def _semi_explicit(D, B) -> _SemiExplicit:
    n = D.shape[0]
    U, sig, Vt = np.linalg.svd(D)
    r = int(np.sum(sig > n * np.finfo(float).eps * (sig[0] if sig.size else 0.0)))
    K = np.vstack([Vt[:r], U[:, r:].T @ B])
    rs = np.abs(K).max(axis=1, keepdims=True)
    rs[rs == 0] = 1.0
    if 1.0 / np.linalg.cond(K / rs) < 1e-12:
        raise NumericalError("time domain: the algebraic equations do not determine the "
                             "algebraic variables (index > 1); the step integrator needs an "
                             "index-1 model")
    Kinv = np.linalg.solve(K / rs, np.diag(1.0 / rs[:, 0]))
    return _SemiExplicit(Kinv[:, :r], Kinv[:, r:] @ U[:, r:].T, (U[:, :r] / sig[:r]).T)


def _nonzero(A) -> np.ndarray:
    A = np.abs(A)
    return A > 1e-10 * A.max(initial=0.0) if A.size else A.astype(bool)


def discontinuity_orders(engine: Engine, inputs=None) -> np.ndarray:
    """The lowest derivative of each variable that can be discontinuous after a step of
    ``inputs`` (default all): 0 the variable jumps, 1 a kink, 2 its second derivative ...

    From the semi-explicit form ``x = P xi + G (E u - C y)``, ``xi' = W (E u - B x - C y)``
    (index one), ``y_l = x_{j(l)}(t - tau_l)``: a variable has the order of the lowest among
    what it depends on algebraically (the step ``u``: 0), a differential combination one more
    than the lowest on its right-hand side; the largest solution of these relations, by
    iteration from "smooth".  Orders are capped at 3 (smooth enough for the second-order
    scheme and cubic interpolation).

    Returns
    -------
    ndarray of int, shape (N,)

    Examples
    --------
    >>> from selector.model import load_engine
    >>> discontinuity_orders(load_engine("tests/data/chugging.yaml"))   # phi kinks, mu jumps
    array([1, 0])
    """
    ins, _ = _columns(engine, inputs, [])
    se = _semi_explicit(engine.D, engine.B)
    E = engine.E[:, [engine.inputs.index(i) for i in ins]]
    cap = 3
    x_xi, x_u, x_y = _nonzero(se.P), _nonzero(se.G @ E).any(axis=1), _nonzero(se.G @ engine.C)
    d_u, d_x, d_y = (_nonzero(se.W @ E).any(axis=1), _nonzero(se.W @ engine.B),
                     _nonzero(se.W @ engine.C))
    jl = engine.link_variable_index

    def lowest(mask, orders, fill):
        return np.where(mask, orders[None, :], fill).min(axis=1, initial=fill)

    o_x = np.full(engine.n_variables, cap)
    o_xi = np.full(se.P.shape[1], cap)
    while True:
        o_y = o_x[jl]
        new_x = np.minimum(np.minimum(lowest(x_xi, o_xi, cap), lowest(x_y, o_y, cap)),
                           np.where(x_u, 0, cap))
        new_xi = np.minimum(1 + np.minimum(np.minimum(lowest(d_x, new_x, cap),
                                                      lowest(d_y, o_y, cap)),
                                           np.where(d_u, 0, cap)), cap)
        if np.array_equal(new_x, o_x) and np.array_equal(new_xi, o_xi):
            return o_x
        o_x, o_xi = new_x, new_xi


def grid_links(engine: Engine, inputs=None) -> np.ndarray:
    """Links that must read the history on grid points for a clean second-order result.

    Off the grid, a link's break points (where its variable is discontinuous, of order ``o``:
    :func:`discontinuity_orders`) fall inside steps, and the cubic interpolant is wrong by
    ``O(h^o)`` next to them.  Into a differential equation that costs ``O(h^(o+1))``, into an
    algebraic one ``O(h^o)`` at those points; with a constant that depends on where the break
    point falls in its step, so that step halving sees no clean order.  A link must be on the
    grid when that is ``O(h^2)`` or worse: ``o <= 1``, or ``o = 2`` into an algebraic equation.

    Returns
    -------
    ndarray of bool, shape (L,)

    Examples
    --------
    >>> from selector.model import load_engine
    >>> grid_links(load_engine("tests/data/chugging.yaml"))     # mu(t - tau), mu jumps
    array([ True])
    >>> bool(grid_links(load_engine("engines/staged_combustion.yaml")).any())
    False
    """
    o_y = discontinuity_orders(engine, inputs)[engine.link_variable_index]
    algebraic = _nonzero(_semi_explicit(engine.D, engine.B).G @ engine.C).any(axis=0)
    return (o_y <= 1) | ((o_y == 2) & algebraic)


class _Stepper:
    """SDIRK2 for ``D x' + B x + C y = E u``, ``y_l = x_{j(l)}(t - tau_l)``, at a fixed step.

    History: node 0 holds ``x(0+)``; step ``k`` stores stage 1 (time ``(k + gamma) h``) at node
    ``1 + 2k`` and stage 2 (time ``(k + 1) h``, left limit) at node ``2 + 2k``; the last row is
    zero (history before ``t = 0`` and the left limit at ``0``).  Only the delayed variables are
    stored, per link.
    """

    def __init__(self, D, B, C, E, jl, tau, h):
        self.h = h = float(h)
        self.jl, self.tau = jl, tau
        self.x0 = _semi_explicit(D, B).G @ E            # x(0+): D x continuous, algebraic rows
        M = D + h * GAMMA * B
        r = np.abs(M).max(axis=1, keepdims=True)       # row equilibration: rows are in many units
        r[r == 0] = 1.0
        Ms = M / r
        if not np.all(np.isfinite(Ms)) or 1.0 / np.linalg.cond(Ms) < 1e-13:
            raise NumericalError(f"time domain: D + h gamma B is singular at h = {h:.3g} s "
                                 "(not an index-1 model, or an eigenvalue at -1/(h gamma))")
        lu = scipy.linalg.lu_factor(Ms, check_finite=False)
        solve = lambda R: scipy.linalg.lu_solve(lu, R / r, check_finite=False)
        self.P0 = solve(D)                              # M^-1 D
        self.Gc = h * GAMMA * solve(C)                  # h gamma M^-1 C
        self.Gu = h * GAMMA * solve(E)                  # h gamma M^-1 E: unit step, every input
        self.Phi = (1.0 - _C) * self.P0 + _C * (self.P0 @ self.P0)
        m = tau / h
        mr = np.rint(m)
        self.aligned_links = np.abs(m - mr) <= _ALIGN_RTOL * np.maximum(m, 1.0)
        self.m = mr.astype(int)
        if np.any(self.aligned_links & (self.m < 1)):
            raise InputError(f"time domain: step h = {h:.3g} s is longer than a delay")
        if np.any(~self.aligned_links & (m < 3.0)):
            raise InputError(f"time domain: step h = {h:.3g} s is too long for interpolating "
                             f"a delay of {tau[~self.aligned_links & (m < 3)].min():.3g} s "
                             "(need h <= tau/3)")
        # history node of stage i of step n - m_l: 2 (n - m_l) + i
        self._offsets = (np.array([[1], [2]]) - 2 * self.m[None, :])[None]
        self._lidx = np.arange(tau.size)
        self._unaligned = np.flatnonzero(~self.aligned_links)
        blocks = [self.m[self.aligned_links], np.floor(m[~self.aligned_links] - 1.5)]
        b = np.concatenate(blocks).astype(int)
        self.block = int(b.min()) if b.size else None

    @property
    def aligned(self) -> bool:
        return bool(np.all(self.aligned_links))

    def _delayed(self, H, n, zero, p_avail):
        """Delayed values of the links at both stages of the steps ``n``: ``(len(n), 2L, K)``,
        stage 1 then stage 2.

        Aligned links read the same stage of step ``n - m_l`` (zero before ``t = 0``, which is
        also the left limit at ``0``).  The others interpolate the four nearest history nodes
        (cubic Lagrange) when the delayed time is positive, starting at node 0 = ``x(0+)``.
        """
        L, h = self.tau.size, self.h
        idx = 2 * n[:, None, None] + self._offsets                        # (nb, 2, L)
        if n[0] < self.m.max():
            idx = np.where(n[:, None, None] >= self.m, idx, zero)         # before t = 0
        Y = H[idx, self._lidx]                                            # (nb, 2, L, K)
        for l in self._unaligned:
            for stage, c in enumerate((GAMMA, 1.0)):
                s = (n + c) * h - self.tau[l]
                Y[:, stage, l] = 0.0
                ok = s > 0
                if not ok.any():
                    continue
                so = s[ok]
                q = so / h
                kk = np.floor(q)
                p = (2 * kk + (q - kk >= GAMMA)).astype(int)      # last node with time <= s
                nodes = np.clip(p - 1, 0, p_avail - 3)[:, None] + np.arange(4)
                tn = _node_times(nodes, h)
                w = np.ones_like(tn)
                for a in range(4):                                  # Lagrange weights
                    for b in range(4):
                        if a != b:
                            w[:, a] *= (so - tn[:, b]) / (tn[:, a] - tn[:, b])
                Y[ok, stage, l] = np.einsum("nq,nqk->nk", w, H[nodes, l])
        return Y.reshape(n.size, 2 * L, -1)

    def run(self, n_steps, out_rows, diverge=None):
        """Integrate ``n_steps``; outputs ``x[out_rows]`` at every grid point, shape
        ``(n_t, len(out_rows), K)``, and the stop time (or None).

        ``diverge = (factor, scale, t_ref, watch)``: stop after the first block, past
        ``t_ref``, in which ``|y| > factor * max(scale, max_{t <= t_ref} |y|)`` for a watched
        (output, input) pair; a pair whose limit is 0 (no scale yet) is not judged.

        Per step: ``X1 = P0 x_n + Gu - Gc Y1``, ``x_{n+1} = Phi x_n + f_n`` with
        ``f_n = (I + c P0) Gu - c P0 Gc Y1 - Gc Y2``; in a block the ``f_n`` and the stored
        ``S X1`` are batched products, only ``Phi x_n`` is serial.
        """
        h, jl = self.h, self.jl
        N, K = self.Gu.shape
        L = jl.size
        P0, Gc, Gu, Phi = self.P0, self.Gc, self.Gu, self.Phi
        Fu = Gu + _C * (P0 @ Gu)
        A12 = np.hstack([_C * (P0 @ Gc), Gc])                    # (N, 2L) on [Y1; Y2]
        P0s, Gus, Gcs = P0[jl], Gu[jl], Gc[jl]
        H = np.zeros((2 * n_steps + 2, L, K))                     # history of the delayed vars
        zero = H.shape[0] - 1
        if L:
            H[0] = self.x0[jl]
        Y = np.zeros((n_steps + 1, len(out_rows), K))
        Y[0] = self.x0[out_rows]
        x = np.zeros((N, K))                 # only D x_n matters: D x(0+) = D x(0-) = 0
        b = self.block or n_steps
        ref = np.abs(Y[0]) if diverge else None
        stopped = None
        mm = np.matmul
        n0 = 0
        while n0 < n_steps:
            nb = min(b, n_steps - n0)
            n = np.arange(n0, n0 + nb)
            xs = np.empty((nb + 1, N, K))
            xs[0] = x
            if L:
                Yd = self._delayed(H, n, zero, 2 * n0)
                xs[1:] = Fu - A12 @ Yd
            else:
                xs[1:] = Fu
            for j in range(nb):                                     # the only serial part
                xs[j + 1] += mm(Phi, xs[j])
            x = xs[-1]
            if L:
                H[1 + 2 * n] = P0s @ xs[:-1] + Gus - Gcs @ Yd[:, :L]
                H[2 + 2 * n] = xs[1:, jl]
            Y[n0 + 1:n0 + nb + 1] = xs[1:, out_rows]
            if not np.all(np.isfinite(x)):
                raise NumericalError(f"time domain: the integration overflowed at "
                                     f"t = {(n0 + nb) * h:.4g} s")
            n0 += nb
            if diverge:
                factor, scale, t_ref, watch = diverge
                blk = np.abs(Y[n0 - nb + 1:n0 + 1])
                tb = np.arange(n0 - nb + 1, n0 + 1) * h
                early = tb <= t_ref
                if early.any():
                    ref = np.maximum(ref, blk[early].max(axis=0))
                limit = factor * np.maximum(scale, ref)
                over = (blk > limit) & (watch & (limit > 0)) & ~early[:, None, None]
                if over.any():
                    stopped = float(tb[np.flatnonzero(over.any(axis=(1, 2)))[0]])
                    Y = Y[:n0 + 1]
                    break
        return Y, stopped


def _node_times(nodes, h):
    """Times of history nodes: 0 -> 0, 1 + 2k -> (k + gamma) h, 2 + 2k -> (k + 1) h."""
    k = (nodes - 1) // 2
    return np.where(nodes == 0, 0.0, np.where(nodes % 2 == 1, (k + GAMMA) * h, (k + 1) * h))


def _columns(engine: Engine, inputs, outputs):
    ins = list(engine.inputs) if inputs is None else [inputs] if isinstance(inputs, str) \
        else list(inputs)
    outs = list(engine.variables) if outputs is None else [outputs] \
        if isinstance(outputs, str) else list(outputs)
    for i in ins:
        if i not in engine.inputs:
            raise InputError(f"engine '{engine.name}' has no input '{i}'")
    for o in outs:
        if o not in engine.variables:
            raise InputError(f"engine '{engine.name}' has no variable '{o}'")
    if not ins:
        raise InputError(f"engine '{engine.name}' has no inputs to step")
    return ins, outs


def _stepper(engine: Engine, ins, h) -> _Stepper:
    E = engine.E[:, [engine.inputs.index(i) for i in ins]]
    return _Stepper(engine.D, engine.B, engine.C, E, engine.link_variable_index,
                    engine.link_tau, h)


def _static_gain(engine: Engine, ins, outs) -> np.ndarray:
    """``|M(0)^-1 E|`` at the outputs, or zeros when ``M(0) = B + C S`` is singular."""
    M0 = engine.B + engine.C @ engine.S
    E = engine.E[:, [engine.inputs.index(i) for i in ins]]
    rs = np.abs(M0).max(axis=1, keepdims=True)
    rs[rs == 0] = 1.0
    if 1.0 / np.linalg.cond(M0 / rs) < 1e-12:
        return np.zeros((len(outs), len(ins)))
    X = np.linalg.solve(M0 / rs, E / rs)
    return np.abs(X[[engine.variables.index(o) for o in outs]])


def plot_range_time(engine: Engine, t_end: float) -> float:
    """Time up to which the peak of a response sets its plot range (see :func:`integrate`):
    ``min(max(T/10, 2 tau_max), T/2)`` -- late enough that the delayed paths have answered.

    Examples
    --------
    >>> from selector.model import load_engine
    >>> plot_range_time(load_engine("engines/staged_combustion.yaml"), 0.285)   # 2 x 32 ms
    0.064
    """
    taus = engine.link_tau
    return float(min(max(0.1 * t_end, 2.0 * (taus.max() if taus.size else 0.0)), 0.5 * t_end))


def integrate(engine: Engine, h: float, t_end: float, inputs=None, outputs=None, *,
              diverge_factor: float | None = None, watch=None) -> Trajectory:
    """Exact step responses of the delay model by the method of steps at a fixed step ``h``.

    Zero history (equilibrium), a unit step of each input at ``t = 0+`` (all inputs are run at
    once, as columns), the two-stage SDIRK scheme of the module docstring.

    Parameters
    ----------
    engine : Engine
    h : float
        Step (s).  Delays that are integer multiples of ``h`` read the stored history exactly;
        the others (need ``h <= tau/3``) by cubic interpolation.
    t_end : float
        End time (s); the grid is ``n h``, ``n = 0 .. ceil(t_end/h - 1e-9)``.
    inputs, outputs : sequence of str, optional
        Default all inputs, all variables.
    diverge_factor : float, optional
        Stop when a response leaves its plot range: ``|y| > diverge_factor * max(|W(0)|,
        max_{t <= t_r} |y|)`` at some ``t > t_r``, ``t_r`` from :func:`plot_range_time`
        (``T/10``, at least two of the longest delays), ``W(0) = M(0)^-1 E`` the static gain
        (0 when ``M(0)`` is singular).  The run then ends after that block (at most the
        shortest delay later) and ``diverged_at`` is the time of the first sample out of range.
        Default: never stop.
    watch : array of bool, shape (n_outputs, n_inputs), optional
        The (output, input) pairs judged for ``diverge_factor`` (default all).

    Returns
    -------
    Trajectory

    Raises
    ------
    InputError
        Bad ``h``/``t_end``, unknown names, ``h`` too long for a delay.
    NumericalError
        Not an index-1 model, or overflow.

    Examples
    --------
    >>> from selector.model import load_engine
    >>> eng = load_engine("tests/data/chugging.yaml")         # theta phi' + phi = mu(t - tau)
    >>> tr = integrate(eng, 1e-4, 0.006, inputs="v", outputs=["phi", "mu"])
    >>> tr.y[0, :, 0]                    # phi(0+) = 0, mu(0+) = v = 1: the injector flow jumps
    array([0., 1.])
    >>> bool(abs(tr.y[-1, 0, 0] - (1 - math.exp(-1.5))) < 1e-4)     # 1 - e^{-(t-tau)/theta}
    True
    """
    h, t_end = float(h), float(t_end)
    if not (math.isfinite(h) and h > 0):
        raise InputError(f"time domain: step h must be a positive number of seconds, got {h!r}")
    if not (math.isfinite(t_end) and t_end > 0):
        raise InputError(f"time domain: end time must be a positive number of seconds, "
                         f"got {t_end!r}")
    ins, outs = _columns(engine, inputs, outputs)
    n_steps = max(1, int(math.ceil(t_end / h - 1e-9)))
    st = _stepper(engine, ins, h)
    rows = [engine.variables.index(o) for o in outs]
    div = None
    if diverge_factor is not None:
        mask = np.ones((len(outs), len(ins)), bool) if watch is None else np.asarray(watch, bool)
        div = (float(diverge_factor), _static_gain(engine, ins, outs),
               plot_range_time(engine, t_end), mask)
    y, stopped = st.run(n_steps, rows, div)
    t = np.arange(y.shape[0]) * h
    return Trajectory(t, y, tuple(outs), tuple(ins), h, st.aligned, stopped)
