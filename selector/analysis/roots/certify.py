"""Certificates for the stability verdict: a delay-independent small-gain test and the
verification of a right-half-plane root.

Delay-independent stability (sufficient).  Write ``M(s) = (sD + B)(I + (sD + B)^{-1} C F(s) S)``
with ``F(s) = diag(e^{-s tau_l})`` and ``G(s) = S (sD + B)^{-1} C`` (links x links).  On the
closed right half-plane ``|e^{-s tau}| <= 1``, so ``||F(s)|| <= 1``.  If

1. every finite root of the delay-free pencil ``det(sD + B)`` has ``Re s < 0`` (``G`` is analytic
   on ``Re s >= 0``), and
2. ``sup_omega ||G(j omega)||_2 < 1`` (then ``G`` is bounded at infinity, i.e. proper, and by the
   maximum principle for the subharmonic ``||G(s)||_2`` on the half-plane
   (Phragmen-Lindelof), ``||G(s)|| < 1`` on all of ``Re s >= 0``),

then ``||F(s) G(s)|| < 1``, ``I + F G`` is invertible and ``det M(s) != 0`` on ``Re s >= 0``
for *every* set of delays: the model is stable, whatever the delays.  This decides models whose
roots crowd the imaginary axis (a long delay, or a fast lag), where an argument-principle count
along the axis cannot settle.  Condition 2 is checked without a frequency grid: ``gamma`` is a
singular value of ``G(j omega)`` exactly when ``j omega`` is an eigenvalue of the (descriptor)
Hamiltonian pencil

    lambda diag(D, D^T) - [[-B, C C^T / gamma], [-S^T S / gamma, B^T]]

(the classical bounded-real test, Boyd-Balakrishnan-Kabamba 1989, in descriptor form), so with
no eigenvalue of that pencil on the imaginary axis at ``gamma = 1 - margin`` and
``||G(0)|| < gamma``, ``||G(j omega)|| < gamma`` for every ``omega``.

Root verification.  A root ``z`` found by Newton with ``Re z > 0`` is *verified* when the
argument principle counts at least one root in a small box around it that lies wholly in
``Re s > 0`` (:func:`verified_rhp_root`): a certificate of instability independent of the
solver that found it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ...linalg import finite_eigenvalues
from ...model import Engine
from .counting import count_in_box

__all__ = ["SmallGain", "delay_independent", "verified_rhp_root", "on_axis", "AXIS_RTOL"]

#: Relative distance from the imaginary axis within which a root or eigenvalue is "on the axis":
#: ``|Re z| <= AXIS_RTOL * max(1, |z|)`` leaves the verdict not decided (marginal).
AXIS_RTOL = 1e-8

#: Margin of the small-gain test: ``sup ||G(j omega)|| < 1 - GAIN_MARGIN`` is what is proven.
GAIN_MARGIN = 1e-6


def on_axis(z) -> np.ndarray:
    """Mask of the values within :data:`AXIS_RTOL` of the imaginary axis.

    Examples
    --------
    >>> on_axis(np.array([1e-12 + 1j, -0.5 + 2j])).tolist()
    [True, False]
    """
    z = np.asarray(z, dtype=complex)
    return np.abs(z.real) <= AXIS_RTOL * np.maximum(1.0, np.abs(z))


@dataclass(frozen=True)
class SmallGain:
    """Outcome of :func:`delay_independent`.

    Attributes
    ----------
    proven : bool
        The model is proven stable for every set of delays.
    peak : float
        ``||G(j omega)||_2`` at the largest value the test saw (``||G(0)||``, or NaN).
    reason : str
        What was proven, or why the test does not apply (one phrase).
    """

    proven: bool
    peak: float
    reason: str


def delay_independent(engine: Engine) -> SmallGain:
    """The small-gain test of the module docstring: stable for every set of delays?

    Examples
    --------
    >>> from selector.model import Engine
    >>> def lag(k):                   # theta p' + p = g(t - tau), g = -k p: |theta s + 1| >= 1
    ...     return Engine(name="x", variables=("p", "g"), inputs=(), equations=("c", "i"),
    ...                   D=[[0.002, 0.0], [0.0, 0.0]], B=[[1.0, 0.0], [k, 1.0]],
    ...                   C=[[-1.0], [0.0]], E=np.zeros((2, 0)), links=[("g", "tau")],
    ...                   delays={"tau": 1e4})
    >>> r = delay_independent(lag(0.8))
    >>> r.proven, round(r.peak, 6)
    (True, 0.8)
    >>> delay_independent(lag(1.2)).proven            # |G(0)| = 1.2: the test does not apply
    False
    """
    if engine.n_links == 0:
        return SmallGain(False, float("nan"), "no delays")
    D, B, C, S = (np.asarray(x, float) for x in (engine.D, engine.B, engine.C, engine.S))
    lam = finite_eigenvalues(D, -B, singular=True)
    if lam is None:
        return SmallGain(False, float("nan"), "the delay-free pencil sD + B is singular")
    if lam.size and np.max(lam.real) >= -AXIS_RTOL * max(1.0, float(np.max(np.abs(lam)))):
        return SmallGain(False, float("nan"), "the delay-free model is not stable")
    try:
        G0 = S @ np.linalg.solve(B, C)
    except np.linalg.LinAlgError:
        return SmallGain(False, float("nan"), "sD + B is singular at s = 0")
    peak = float(np.linalg.norm(G0, 2)) if G0.size else 0.0
    gamma = 1.0 - GAIN_MARGIN
    if not peak < gamma:
        return SmallGain(False, peak, f"the loop gain through the delays is {peak:.4g} >= 1 "
                         "at s = 0")
    n = D.shape[0]
    H = np.block([[-B, C @ C.T / gamma], [-(S.T @ S) / gamma, B.T]])
    EH = np.block([[D, np.zeros((n, n))], [np.zeros((n, n)), D.T]])
    mu = finite_eigenvalues(EH, H, singular=True)
    if mu is None:
        return SmallGain(False, peak, "the bounded-real pencil is singular")
    # eigenvalues come in pairs (mu, -conj(mu)); an imaginary one has a rounding-size real part
    if mu.size and np.any(np.abs(mu.real) <= 1e-7 * np.maximum(1.0, np.abs(mu))):
        return SmallGain(False, peak, "the loop gain through the delays reaches 1 at some "
                         "frequency")
    return SmallGain(True, peak, "delay-independent: the delay-free model has no root in Re s >= 0 "
                     "and the loop gain through "
                     f"the delays is below 1 at every frequency ({peak:.3g} at s = 0)")


def verified_rhp_root(engine: Engine, z: complex) -> bool:
    """An argument-principle count finds a root in a small box around ``z`` wholly in ``Re s > 0``.

    Examples
    --------
    >>> from selector.model import Engine
    >>> e = Engine(name="x", variables=("x",), inputs=(), equations=("e",), D=[[1.0]],
    ...            B=[[-0.5]], C=[[0.2]], E=np.zeros((1, 0)), links=[("x", "d")],
    ...            delays={"d": 1.0})
    >>> import scipy.optimize
    >>> z = scipy.optimize.brentq(lambda s: s - 0.5 + 0.2 * np.exp(-s), 0.0, 1.0)
    >>> verified_rhp_root(e, complex(z)), verified_rhp_root(e, complex(z + 0.1))
    (True, False)
    """
    z = complex(z)
    if z.real <= 0 or on_axis(z):
        return False
    h = min(0.5 * z.real, 1e-3 * max(1.0, abs(z)))
    box = (z.real - h, z.real + h, z.imag - h, z.imag + h)
    cnt = count_in_box(engine, box)
    return cnt is not None and cnt >= 1
