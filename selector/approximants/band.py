"""Band-optimal approximants ``Bm,n``: rational replacements of a delay fitted on its own band.

Padé (paper eq. 15) and Paynter (eqs. 16-17) approximants are exact at ``z = 0`` and lose
accuracy as ``omega tau`` grows.  A delay only has to be right on ``x = omega tau in [0, x_max]``,
``x_max = (omega tau)max = 2 pi fmax tau`` (paper §4 step 1), so a rational function fitted on
that band reaches the same error with fewer states.  ``Bm,n@x_max`` is

    F(z) = B(z) / A(z),   B(z) = 1 + b1 z + ... + bm z^m,   A(z) = 1 + a1 z + ... + an z^n,

with ``F(0) = 1`` (static gain of the delay kept exactly), ``A`` Hurwitz (checked by its roots),
and

* ``m < n`` (low-pass): ``max_{x in [0, x_max]} |F(jx) - exp(-jx)|`` minimized;
* ``m = n`` (all-pass): ``B(z) = A(-z)``, so ``|F(jx)| = 1`` exactly, and the phase error
  ``dphi(x) = arg F(jx) + x = x - 2 arg A(jx)`` (unwrapped) is minimized in max norm.

Method
------
Every step is a convex problem (LP for the all-pass phase, SOCP for the complex error) built
once with cvxpy parameters and solved by Clarabel.  The variable is the coefficient update in
the scaled variable ``w = z / x_max`` (the band becomes ``w in [0, 1]``, which keeps the
monomial basis well conditioned up to order ~10), with columns equilibrated at the start.

1. *Starts*: the Padé and (where it exists, ``m = 0`` or ``m = n``) Paynter approximant of the
   same order (paper eqs. 15-17), and the fit one order lower times a fast section
   (:func:`_raised_start`), so that raising the order never makes the fit worse.
2. *Weighted equation error* (Sanathanan & Koerner 1963, the Lawson-type reweighting of the
   linearized problem by the previous denominator): for ``m < n``
   ``min max |B(jx) - exp(-jx) A(jx)| / |A_prev(jx)|``; for the all-pass form
   ``min max |Im(exp(-jx/2) A(jx))| / |A_prev(jx)|`` subject to ``Re(exp(-jx/2) A(jx)) >= 0``
   (the linearized condition ``arg A(jx) = x/2``: at the fixed point the residual is
   ``sin(dphi/2)``, the constraint keeps the branch ``|dphi| < pi``).  Fixed-point iterations;
   an iterate whose denominator is not Hurwitz is rejected.
3. *Trust-region linearized minimax* (Madsen 1975, "An algorithm for minimax solution of
   overdetermined systems of non-linear equations"): the true error is linearized at the
   current iterate, ``e + (dB - F dA)/A`` or ``dphi - 2 Im(dA/A)``, minimized in max norm within
   a box ``|du| <= r``; the step is accepted when the true error decreases, ``r`` adapts to the
   ratio of actual to predicted decrease, and steps whose denominator is not Hurwitz (or loses
   degree) are rejected and ``r`` shrunk.  This converges to a local minimax point (a Chebyshev
   stationary point), from the best Hurwitz candidate of steps 1-2.

All candidates are compared by their TRUE error on a fine grid, with the coefficients converted
back to ascending powers of ``z``; the best one is returned, so a fit is never worse on the band
than the Padé/Paynter start it came from.  Global optimality is not guaranteed (the problem is
non-convex); in practice both starts reach the same point.  Fits are deterministic and cached
in memory (``functools.lru_cache``) and, when the environment variable ``SELECTOR_CACHE_DIR``
is set, on disk (``joblib.Memory``).

When the band is far wider than the order can follow, the low-pass optimum degenerates towards
``F ~ 0`` (error ~ 1) and the all-pass optimum towards a pole at ``z -> 0``; such fits are
returned as computed (their large error says so), never silently replaced.

References
----------
C. K. Sanathanan, J. Koerner, "Transfer function synthesis as a ratio of two complex
polynomials", IEEE Trans. Autom. Control 8 (1963) 56-58.
C. L. Lawson, "Contributions to the theory of linear least maximum approximation", PhD thesis,
UCLA 1961 (iteratively reweighted minimax).
K. Madsen, "An algorithm for minimax solution of overdetermined systems of non-linear
equations", J. Inst. Maths Applics 16 (1975) 321-328.
T. Q. Nguyen, T. I. Laakso, R. D. Koilpillai, "Eigenfilter approach for the design of allpass
filters approximating a given phase response", IEEE Trans. Signal Process. 42 (1994) 2257-2263
(all-pass phase fitting through ``Im(exp(-j phi/2) A) = 0``).
"""

from __future__ import annotations

import functools
import math
import os
import threading
import warnings
from dataclasses import dataclass
from fractions import Fraction

import numpy as np

from ..errors import InputError, NumericalError
from .core import rational

__all__ = ["BandFit", "BandRow", "band_optimal", "fit_band", "band_label", "round_band",
           "band_errors", "compare_band", "compare_orders", "MAX_ORDER", "fit_weighted", "band_optimal_weighted",
           "normalize_weights", "weights_tag", "WEIGHT_POINTS"]

#: Highest denominator degree accepted (tested up to 6; 7-10 work, the error saturates).
MAX_ORDER = 10
#: Significant digits of the band kept in the fit and shown in the name (``B2,2@10.05``).
BAND_DIGITS = 4

_P = np.polynomial.polynomial
_SK_ITERS = 8          # weighted equation-error iterations per start
_TR_ITERS = 40         # trust-region iterations
_STALL = 1e-4          # relative decrease over 6 accepted steps that counts as converged
_HURWITZ_MARGIN = 1e-7  # roots must satisfy Re < -margin*|root| (robust to rounding)
#: Smallest damping ratio -Re(p)/|p| of a fitted pole (unless a start already has less).
#: Below it the minimax buys phase with near-resonances (2 pi jumps of the phase) and adds
#: lightly damped parasitic modes to the engine model.
MIN_DAMPING = 0.05


# ----------------------------------------------------------------------------- names, band

def round_band(band: float, what: str = "band-optimal approximant") -> float:
    """The band ``(omega tau)max`` rounded to :data:`BAND_DIGITS` significant digits.

    The rounded value is the band a ``Bm,n`` is fitted on and the one its name shows, so two
    delays whose bands agree to 4 digits share one fit (relative change at most 5e-4).
    """
    try:
        band = float(band)
    except (TypeError, ValueError):
        raise InputError(f"{what}: band {band!r} is not a number") from None
    if not math.isfinite(band) or band <= 0:
        raise InputError(f"{what}: band (omega*tau)max must be a positive finite number, "
                         f"got {band!r}")
    return float(f"{band:.{BAND_DIGITS}g}")


def band_label(band: float) -> str:
    """Text of the rounded band as shown in names: ``10.05``, ``3.456``, ``12``."""
    return np.format_float_positional(round_band(band), trim="-")


def _check_orders(m, n):
    if not (isinstance(m, (int, np.integer)) and isinstance(n, (int, np.integer))):
        raise InputError(f"band-optimal approximant B{m},{n}: orders must be integers")
    if not 0 <= m <= n or not 1 <= n <= MAX_ORDER:
        raise InputError(f"band-optimal approximant B{m},{n}: need 0 <= m <= n and "
                         f"1 <= n <= {MAX_ORDER}")


# ----------------------------------------------------------------------------- starts

def _pade(m, n):
    """Padé ``Pm,n`` of exp(-z), paper eq. (15), ascending coefficients (exact rationals).

    ``m!(m+n-k)!/((m+n)! k!(m-k)!) = C(m, k) / (k! C(m+n, k))``.
    """
    def coef(d, k):
        return float(Fraction(math.comb(d, k), math.factorial(k) * math.comb(m + n, k)))
    num = np.array([(-1) ** k * coef(m, k) for k in range(m + 1)])
    den = np.array([coef(n, k) for k in range(n + 1)])
    return num, den


def _paynter_parts(n):
    """Truncated Paynter products of ch z and z sh z/z (paper eq. 12) giving degree n."""
    kc, ks = (n // 2, n // 2 - 1) if n % 2 == 0 else ((n - 1) // 2, (n - 1) // 2)
    ch = np.array([1.0])
    for i in range(1, kc + 1):
        ch = _P.polymul(ch, [1.0, 0.0, 4.0 / ((2 * i - 1) ** 2 * np.pi ** 2)])
    sh = np.array([0.0, 1.0])
    for i in range(1, ks + 1):
        sh = _P.polymul(sh, [1.0, 0.0, 1.0 / (i ** 2 * np.pi ** 2)])
    return ch, sh


def _paynter(m, n):
    """Paynter ``Pi0,n`` (eq. 16) or ``Pin,n`` (eq. 17); None for other m."""
    ch, sh = _paynter_parts(n)
    if m == 0:
        return np.array([1.0]), _P.polyadd(ch, sh)
    if m == n:   # e^{-z/2} / e^{z/2} with the products evaluated at z/2
        ch = ch * 0.5 ** np.arange(ch.size)
        sh = sh * 0.5 ** np.arange(sh.size)
        den = _P.polyadd(ch, sh)
        return _P.polysub(ch, sh) / den[0], den / den[0]
    return None


def _starts(m, n):
    """Hurwitz Padé/Paynter starts of the same degrees (P0,n, i.e. T0,n, is not for n >= 5)."""
    out = [(f"P{m},{n}", *_pade(m, n))]
    pay = _paynter(m, n)
    if pay is not None and n > 1:          # Pi0,1 = P0,1 and Pi1,1 = P1,1
        out.append((f"Pi{m},{n}", *pay))
    return [s for s in out if _damping(s[2]) > 0]


# ----------------------------------------------------------------------------- errors

@dataclass(frozen=True)
class BandErrors:
    """Max errors of ``F(jx)`` against ``exp(-jx)`` on ``x in [0, band]``.

    Attributes
    ----------
    amplitude : float
        ``max | |F(jx)| - 1 |``.
    phase : float
        ``max |arg F(jx) + x|`` in radians, phase unwrapped from ``x = 0``.
    absolute : float
        ``max |F(jx) - exp(-jx)|``.
    """

    amplitude: float
    phase: float
    absolute: float

    @property
    def phase_deg(self) -> float:
        return math.degrees(self.phase)


def _fine_grid(band):
    return np.linspace(0.0, band, max(4001, int(400 * band) + 1))


def _factor_phase(x, roots):
    """Continuous ``sum_k arg(1 - jx/r_k)`` over the roots, shape of ``x``.

    Each factor is 1 at ``x = 0`` and, written as ``(jx - r)/(-r)`` for Re r < 0 or
    ``(r - jx)/r`` for Re r > 0, has a numerator in one open half-plane, so its ``arctan2``
    never wraps: the phase is unwrapped exactly, independently of the grid spacing.
    """
    r = np.asarray(roots, complex).reshape(1, -1)
    if r.size == 0:
        return np.zeros_like(x)
    xs = x.reshape(-1, 1)
    sgn = np.where(r.real > 0, 1.0, -1.0)              # factor (sgn*(r - jx)) / (sgn*r)
    top = sgn * (r - 1j * xs)
    return np.sum(np.angle(top) - np.angle(sgn * r), axis=1)


def band_errors(num, den, band: float, x=None) -> BandErrors:
    """Amplitude, phase and complex errors of ``num/den`` (ascending in z) on ``[0, band]``.

    ``num[0] / den[0]`` must be 1 (``F(0) = 1``).  The phase is unwrapped exactly from the
    roots (:func:`_factor_phase`).  Vectorized over a fine uniform grid (at least 4001 points,
    400 per unit of ``x``) unless ``x`` is given.
    """
    x = _fine_grid(band) if x is None else np.asarray(x, float)
    num, den = np.trim_zeros(np.asarray(num, float), "b"), np.trim_zeros(np.asarray(den, float), "b")
    F = _P.polyval(1j * x, num) / _P.polyval(1j * x, den)
    phase = (_factor_phase(x, np.roots(num[::-1])) - _factor_phase(x, np.roots(den[::-1]))
             + x)
    return BandErrors(amplitude=float(np.max(np.abs(np.abs(F) - 1))),
                      phase=float(np.max(np.abs(phase))),
                      absolute=float(np.max(np.abs(F - np.exp(-1j * x)))))


def _objective(num, den, band, allpass, x=None, wt=None):
    """Max of the fitted error on the band, times the weight ``wt`` (on ``x``) if given."""
    if wt is None:
        e = band_errors(num, den, band, x)
        return e.phase if allpass else e.absolute
    num, den = np.trim_zeros(np.asarray(num, float), "b"), np.trim_zeros(np.asarray(den, float), "b")
    if allpass:
        err = (_factor_phase(x, np.roots(num[::-1])) - _factor_phase(x, np.roots(den[::-1])) + x)
    else:
        err = _P.polyval(1j * x, num) / _P.polyval(1j * x, den) - np.exp(-1j * x)
    return float(np.max(wt * np.abs(err)))


# ----------------------------------------------------------------------------- weights

#: Samples of a weight ``w(x)`` on ``x = band * linspace(0, 1, WEIGHT_POINTS)`` (fit_weighted).
WEIGHT_POINTS = 65
#: Significant digits the weight samples are rounded to (identity, hash and cache key).
WEIGHT_DIGITS = 3


def normalize_weights(weights, what="weighted band-optimal approximant") -> tuple:
    """Weight samples as a hashable tuple: positive, finite, max 1, :data:`WEIGHT_DIGITS` digits.

    Only the shape of ``w`` matters to the minimax fit (scaling ``w`` scales the error), so the
    samples are divided by their maximum; rounding makes the fit (and its name) reproducible
    from weights computed with rounding noise.
    """
    w = np.asarray(weights, float).ravel()
    if w.size != WEIGHT_POINTS or not np.all(np.isfinite(w)) or not np.all(w > 0):
        raise InputError(f"{what}: weights must be {WEIGHT_POINTS} positive finite samples "
                         f"on [0, band]")
    w = w / w.max()
    return tuple(float(f"{v:.{WEIGHT_DIGITS}g}") for v in w)


def weights_tag(weights) -> str:
    """Short deterministic hash (6 hex digits) of normalized weights, shown in names."""
    import hashlib
    text = ",".join(repr(v) for v in weights)
    return hashlib.sha1(text.encode()).hexdigest()[:6]


def _weight_on(weights, x, band):
    """Weight samples (on the fixed grid of ``[0, band]``) interpolated linearly at ``x``."""
    nodes = np.linspace(0.0, band, len(weights))
    return np.interp(x, nodes, np.asarray(weights, float))


# ----------------------------------------------------------------------------- convex steps

class _Step:
    """One compiled, parametrized convex problem: minimize ``max_i |c_i + M_i u|``.

    Real residuals (LP, all-pass, with optional linear constraints ``G u >= h``) or complex
    ones as pairs (SOCP), and the box ``|u| <= r``.  Compiled once per shape (cvxpy DPP),
    re-solved with new parameter values; the lock makes concurrent fits in threads safe.
    Clarabel is never warm-started (``warm_start=False``): an updated solver carries state
    from the previous problem and the fit would depend on the history of the process.
    """

    _cache: dict = {}
    _lock = threading.Lock()

    def __init__(self, complex_: bool, K: int, p: int):
        import cvxpy as cp
        self.cp = cp
        self.u = cp.Variable(p)
        self.t = cp.Variable()
        self.r = cp.Parameter(nonneg=True)
        self.Mr, self.cr = cp.Parameter((K, p)), cp.Parameter(K)
        er = self.cr + self.Mr @ self.u
        cons = [cp.abs(self.u) <= self.r]
        if complex_:
            self.Mi, self.ci = cp.Parameter((K, p)), cp.Parameter(K)
            ei = self.ci + self.Mi @ self.u
            cons.append(cp.SOC(self.t * np.ones(K), cp.vstack([er, ei]), axis=0))
        else:       # the all-pass branch constraint of the reweighted step lives here
            self.G, self.h = cp.Parameter((K, p)), cp.Parameter(K)
            cons += [er <= self.t, -er <= self.t, self.G @ self.u >= self.h]
        self.problem = cp.Problem(cp.Minimize(self.t), cons)

    @classmethod
    def get(cls, complex_, K, p):
        key = (complex_, K, p)
        if key not in cls._cache:
            cls._cache[key] = cls(complex_, K, p)
        return cls._cache[key]

    def solve(self, M, c, radius, G=None, h=None):
        """Return (u, predicted max residual) or None when the solver fails."""
        K, p = M.shape
        with self._lock:
            self.Mr.value, self.cr.value = np.ascontiguousarray(M.real), c.real
            if np.iscomplexobj(M):
                self.Mi.value, self.ci.value = np.ascontiguousarray(M.imag), c.imag
            else:
                self.G.value = np.zeros((K, p)) if G is None else G
                self.h.value = -np.ones(K) if h is None else h
            self.r.value = radius
            try:
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")
                    self.problem.solve(solver=self.cp.CLARABEL, warm_start=False)
            except self.cp.SolverError:
                return None
            if self.problem.status not in ("optimal", "optimal_inaccurate") or self.u.value is None:
                return None
            return self.u.value.copy(), float(self.t.value)


def _damping(alpha):
    """Smallest damping ratio ``-Re(p)/|p|`` of the roots of ``alpha`` (ascending); -inf when
    the degree drops (leading coefficient negligible)."""
    if abs(alpha[-1]) <= 1e-12 * np.max(np.abs(alpha)):
        return -np.inf
    r = np.roots(alpha[::-1])
    return float(np.min(-r.real / np.abs(r)))


def _hurwitz(alpha, margin=_HURWITZ_MARGIN):
    """Denominator (ascending) of full degree with every root in Re < -margin*|root|."""
    return _damping(alpha) > margin


class _Fitter:
    """Scaled-variable fit on ``w = z / band in [0, 1]`` for one (m, n, band)."""

    def __init__(self, m, n, band, weights=None):
        self.m, self.n, self.band = m, n, band
        self.allpass = m == n
        # grid: ~12 points per coefficient plus 8 per radian (>= 25 per ripple of the error,
        # so the continuous maximum exceeds the grid one by < 0.5 %; the reported error is
        # the fine-grid one), a multiple of 64 so that few problem shapes get compiled
        self.K = 64 * math.ceil((12 * (m + n + 1) + 8 * band) / 64)
        self.w = np.linspace(0.0, 1.0, self.K)
        self.x = band * self.w
        self.V = (1j * self.w[:, None]) ** np.arange(n + 1)   # monomials in jw
        self.target = np.exp(-1j * self.x)
        self.p = n if self.allpass else m + n
        self.scale_b = band ** np.arange(m + 1)
        self.scale_a = band ** np.arange(n + 1)
        # frequency weight of the error (1, or the engine sensitivity, see fit_weighted)
        self.wt = np.ones(self.K) if weights is None else _weight_on(weights, self.x, band)

    # coefficients: theta = (beta_1..beta_m, alpha_1..alpha_n) scaled; all-pass: alpha only
    def unpack(self, theta):
        alpha = np.r_[1.0, theta[self.p - self.n:]]
        if self.allpass:
            return alpha * (-1.0) ** np.arange(self.n + 1), alpha
        return np.r_[1.0, theta[:self.m]], alpha

    def pack(self, num, den):
        alpha = den * self.scale_a
        return alpha[1:].copy() if self.allpass else np.r_[(num * self.scale_b)[1:], alpha[1:]]

    def to_z(self, theta):
        beta, alpha = self.unpack(theta)
        return beta / self.scale_b, alpha / self.scale_a

    def residual(self, theta):
        """True error on the grid, denominator values, F values."""
        beta, alpha = self.unpack(theta)
        A = self.V @ alpha
        if self.allpass:
            return self.wt * (self.x - 2 * _factor_phase(self.w, np.roots(alpha[::-1]))), A, None
        F = (self.V[:, :self.m + 1] @ beta) / A
        return self.wt * (F - self.target), A, F

    def jacobian(self, A, F):
        """d residual / d theta of the true error at the current iterate."""
        if self.allpass:
            return -2 * self.wt[:, None] * np.imag(self.V[:, 1:] / A[:, None])
        return self.wt[:, None] * np.hstack([self.V[:, 1:self.m + 1] / A[:, None],
                                             -(F / A)[:, None] * self.V[:, 1:]])

    # -- stage 2: weighted equation error (Sanathanan-Koerner / all-pass phase condition)
    def reweighted(self, theta, D):
        out = []
        E = np.max(np.abs(self.residual(theta)[0]))
        for _ in range(_SK_ITERS):
            beta, alpha = self.unpack(theta)
            A = self.V @ alpha
            W = self.wt / np.abs(A)
            if self.allpass:
                rot = np.exp(-0.5j * self.x)
                g = rot * A
                J = np.imag(rot[:, None] * self.V[:, 1:]) * W[:, None]
                c = g.imag * W
                G = np.real(rot[:, None] * self.V[:, 1:]) * W[:, None]
                step = _Step.get(False, self.K, self.p).solve(J * D, c, 1e6, G * D, -g.real * W)
            else:
                eq = self.V[:, :self.m + 1] @ beta - self.target * A
                J = np.hstack([self.V[:, 1:self.m + 1], -self.target[:, None] * self.V[:, 1:]])
                step = _Step.get(True, self.K, self.p).solve(J * D * W[:, None], eq * W, 1e6)
            if step is None:
                break
            new = theta + D * step[0]
            if not _hurwitz(self.unpack(new)[1], self.min_damping):
                break
            E_new = np.max(np.abs(self.residual(new)[0]))
            out.append(new)
            if E_new > (1 - 1e-3) * E:      # the fixed point is reached (or it drifts away)
                break
            theta, E = new, E_new
        return out

    # -- stage 3: trust-region linearized minimax (Madsen)
    def trust_region(self, theta, D):
        e, A, F = self.residual(theta)
        E = np.max(np.abs(e))
        radius, hist, its = 0.5, [E], 0
        step_prob = _Step.get(not self.allpass, self.K, self.p)
        for its in range(1, _TR_ITERS + 1):
            res = step_prob.solve(self.jacobian(A, F) * D, e, radius)
            if res is None:
                radius /= 4
                if radius < 1e-10:
                    break
                continue
            u, predicted = res
            pred = E - predicted
            if pred <= 1e-10 * E:
                break
            new = theta + D * u
            rho = -1.0
            if _hurwitz(self.unpack(new)[1], self.min_damping):
                en, An, Fn = self.residual(new)
                En = np.max(np.abs(en))
                rho = (E - En) / pred
            if rho > 1e-3:
                theta, e, A, F, E = new, en, An, Fn, En
                hist.append(E)
                if len(hist) > 6 and hist[-7] - E <= _STALL * hist[-7]:
                    break
            radius = radius / 4 if rho < 0.25 else radius * 2 if rho > 0.75 else radius
            if radius < 1e-10:
                break
        return theta, its

    def run(self, extra=()):
        starts = _starts(self.m, self.n)
        self.min_damping = min([MIN_DAMPING] + [0.5 * _damping(den) for _, _, den in starts])
        raised = _raised_start(self.m, self.n, self.band)
        if raised and not _hurwitz(raised[2] * self.scale_a, self.min_damping):
            raised = None       # the lower fit's degree dropped or its poles are marginal
        # candidates: (name of start, theta); D from the first start's Jacobian columns
        cands = []
        D = None
        for name, num, den in starts + ([raised] if raised else []) + list(extra):
            theta = self.pack(num, den)
            if D is None:
                e, A, F = self.residual(theta)
                D = 1.0 / np.maximum(np.max(np.abs(self.jacobian(A, F)), axis=0), 1e-300)
            cands.append((name, theta))
            cands += [(name, t) for t in self.reweighted(theta, D)]
        grid_err = [np.max(np.abs(self.residual(t)[0])) for _, t in cands]
        name, theta0 = cands[int(np.argmin(grid_err))]
        theta, its = self.trust_region(theta0, D)
        return starts, cands + [(name, theta)], its


@dataclass(frozen=True, eq=False)
class BandFit:
    """A fitted band-optimal rational function (pure coefficients, see module docstring).

    Attributes
    ----------
    m, n : int
        Numerator and denominator degrees; ``m == n`` is the all-pass form.
    band : float
        The band ``(omega tau)max`` it is fitted on (already rounded, :func:`round_band`).
    num, den : ndarray
        Ascending coefficients in ``z = s tau``, ``num[0] = den[0] = 1``.
    error : float
        Max on the band of the fitted objective: phase error in rad (all-pass) or
        ``|F(jx) - exp(-jx)|`` (``m < n``), on the fine verification grid; for a weighted
        fit, the max of ``w(x)`` times that error (``w`` normalized to max 1).
    start, start_error : str, float
        The best Padé/Paynter start of the same order and its error (same objective, grid).
    iterations : int
        Trust-region iterations used.
    weights : tuple of float or None
        Normalized weight samples of a weighted fit (:func:`fit_weighted`), else None.
    """

    m: int
    n: int
    band: float
    num: np.ndarray
    den: np.ndarray
    error: float
    start: str
    start_error: float
    iterations: int
    weights: tuple | None = None

    @property
    def allpass(self) -> bool:
        return self.m == self.n

    @property
    def name(self) -> str:
        if self.weights is not None:
            return f"Bw{self.m},{self.n}@{band_label(self.band)}#{weights_tag(self.weights)}"
        return f"B{self.m},{self.n}@{band_label(self.band)}"

    @property
    def poles(self) -> np.ndarray:
        """Roots of ``den`` in z (multiply by 1/tau for s)."""
        return np.roots(self.den[::-1])

    def errors(self) -> BandErrors:
        return band_errors(self.num, self.den, self.band)


def _raised_start(m, n, band):
    """Start from the fit one order lower on the same band times a fast section.

    ``B(m, n-1) / (1 + c z)`` (low-pass) or ``B(n-1, n-1) (1 - c z)/(1 + c z)`` (all-pass),
    with the pole ``-1/c`` far above the band so the added error is about the lower fit's:
    order ``n`` then never does markedly worse than order ``n - 1``, also where the Padé start
    is unstable (``P0,n``, n >= 5) and the Paynter one is poor.
    """
    if n < 2:
        return None
    low = fit_band(min(m, n - 1), n - 1, band)
    c = 0.01 * min(max(low.error, 1e-6), 1.0) / (band * (2 if m == n else 1))
    den = _P.polymul(low.den, [1.0, c])
    num = _P.polymul(low.num, [1.0, -c]) if m == n else np.array(low.num)
    return (f"{low.name}*fast", num, den)


def _fit(m, n, band, weights=None) -> BandFit:
    fitter = _Fitter(m, n, band, weights)
    x = _fine_grid(band)
    wt = None if weights is None else _weight_on(weights, x, band)
    # the weighted fit also starts from the uniform one (so it is never worse than it)
    extra = () if weights is None else [(u.name, np.array(u.num), np.array(u.den))
                                        for u in [fit_band(m, n, band)]]
    starts, cands, its = fitter.run(extra)
    allpass = m == n
    # true error of every candidate with coefficients converted back to z
    scored = []
    for name, theta in cands:
        num, den = fitter.to_z(theta)
        if not _hurwitz(den):
            continue
        scored.append((_objective(num, den, band, allpass, x, wt), name, num, den))
    # the starts with their exact coefficients (no round trip through the scaled basis)
    start_scores = [(_objective(num, den, band, allpass, x, wt), name, num.copy(), den.copy())
                    for name, num, den in list(starts) + list(extra)]
    start_error, start_name = min(start_scores, key=lambda s: s[0])[:2]
    err, _, num, den = min(start_scores + scored, key=lambda s: s[0])
    if not (err <= start_error) or not _hurwitz(den):       # invariants of the method
        raise NumericalError(f"band-optimal fit B{m},{n}@{band_label(band)}: the result is "
                             f"worse than its Padé/Paynter start or not Hurwitz")
    num.setflags(write=False)
    den.setflags(write=False)
    return BandFit(m=m, n=n, band=band, num=num, den=den, error=float(err),
                   start=start_name, start_error=float(start_error), iterations=int(its),
                   weights=weights)


def _disk_cached(func):
    path = os.environ.get("SELECTOR_CACHE_DIR")
    if not path:
        return func
    import joblib
    return joblib.Memory(path, verbose=0).cache(func)


_fit_disk = _disk_cached(_fit)


@functools.lru_cache(maxsize=1024)
def _fit_cached(m, n, band, weights=None) -> BandFit:
    return _fit_disk(m, n, band) if weights is None else _fit_disk(m, n, band, weights)


def fit_band(m: int, n: int, band: float) -> BandFit:
    """Fit ``Bm,n`` on ``x in [0, band]`` (band rounded by :func:`round_band`); cached.

    Parameters
    ----------
    m, n : int
        Degrees, ``0 <= m <= n <= MAX_ORDER``; ``m == n`` gives the all-pass form.
    band : float
        ``(omega tau)max = 2 pi fmax tau`` of the delay.

    Returns
    -------
    BandFit

    Raises
    ------
    InputError
        Bad orders or band.
    NumericalError
        The fitted denominator is not Hurwitz (never expected: every iterate is checked).
    """
    _check_orders(m, n)
    return _fit_cached(int(m), int(n), round_band(band, f"band-optimal approximant B{m},{n}"))


def fit_weighted(m: int, n: int, band: float, weights) -> BandFit:
    """Fit ``Bwm,n``: minimize ``max_x w(x) |F(jx) - exp(-jx)|`` on ``[0, band]``; cached.

    The same method as :func:`fit_band` (every residual and Jacobian row multiplied by
    ``w(x)``; for the all-pass form ``w(x) |dphi(x)|``), started also from the uniform fit, so
    the weighted error is never above the uniform fit's.  The search uses the engine's
    first-order sensitivity to the delay as ``w`` (:func:`selector.search.sensitivity_weights`):
    ``W - W_e ~ sum_l dW/dF_l (F - e^{-jx})``, so ``w |F - e^{-jx}|`` bounds the linearized
    relative gain error and the fit spends its freedom where the engine is sensitive.

    Parameters
    ----------
    m, n, band :
        As in :func:`fit_band`.
    weights : array_like
        :data:`WEIGHT_POINTS` positive samples of ``w`` on ``x = band * linspace(0, 1, K)``
        (normalized and rounded by :func:`normalize_weights`); linear in between.

    Returns
    -------
    BandFit
        Named ``Bwm,n@band#tag``, ``tag`` = :func:`weights_tag`.
    """
    _check_orders(m, n)
    what = f"weighted band-optimal approximant Bw{m},{n}"
    return _fit_cached(int(m), int(n), round_band(band, what), normalize_weights(weights, what))


def band_optimal_weighted(m: int, n: int, band: float, weights):
    """The approximant ``Bwm,n@band#tag`` of :func:`fit_weighted` (family ``"Bw"``).

    Its name does not hold the weights, only their hash: :func:`selector.approximants.approximant`
    resolves it to a fit made earlier in the same process (:func:`weighted_by_name`); a lock
    file re-creates it from the engine (:meth:`selector.search.Problem`).
    """
    fit = fit_weighted(m, n, band, weights)
    return _weighted_cached(fit)


_WEIGHTED_BY_NAME: dict = {}        # name -> Approximant, every weighted fit made in this process


@functools.lru_cache(maxsize=1024)
def _weighted_cached(fit):
    a = rational(fit.name, fit.num, fit.den, family="Bw")
    _WEIGHTED_BY_NAME[a.name.lower()] = a
    return a


def weighted_by_name(name: str):
    """The weighted fit called ``name`` (``Bwm,n@band#tag``) made earlier in this process."""
    try:
        return _WEIGHTED_BY_NAME[name.strip().lower()]
    except KeyError:
        raise InputError(f"'{name}' is an engine-weighted band-optimal fit: it exists only after "
                         "a search with --families +Bw has fitted it for its engine") from None


def _cache_clear():
    _fit_cached.cache_clear()
    _band_optimal_cached.cache_clear()
    _weighted_cached.cache_clear()
    _WEIGHTED_BY_NAME.clear()


fit_band.cache_clear = _cache_clear      # for tests of reproducibility
fit_band.cache_info = _fit_cached.cache_info


def band_optimal(m: int, n: int, band: float):
    """The approximant ``Bm,n@band`` with the interface of every other family.

    Dispatched from ``selector.approximants.approximant("B2,2", band=10.05)``.  The band is
    part of the identity: the name is ``B2,2@10.05`` (band rounded to 4 significant digits)
    and ``family == "B"``.  See the module docstring for the fit.
    """
    _check_orders(m, n)
    return _band_optimal_cached(int(m), int(n),
                                round_band(band, f"band-optimal approximant B{m},{n}"))


@functools.lru_cache(maxsize=1024)
def _band_optimal_cached(m, n, band):
    fit = fit_band(m, n, band)
    return rational(fit.name, fit.num, fit.den, family="B")


# ----------------------------------------------------------------------------- comparison

@dataclass(frozen=True)
class BandRow:
    """One line of :func:`compare_band`: an approximant's max errors on the band.

    ``phase_deg`` is unwrapped, ``amplitude`` is ``max | |F| - 1 |``, ``absolute`` is
    ``max |F - exp(-jx)|``; ``rhp_poles``/``rhp_zeros`` count roots in Re >= 0 (z-plane).
    """

    name: str
    family: str
    m: int
    n: int
    band: float
    amplitude: float
    phase_deg: float
    absolute: float
    rhp_poles: int
    rhp_zeros: int


def _row(name, family, m, n, band, num, den):
    e = band_errors(num, den, band)
    rhp = lambda c: int(np.sum(np.roots(np.asarray(c)[::-1]).real >= 0)) if len(c) > 1 else 0
    return BandRow(name, family, m, n, band, e.amplitude, e.phase_deg, e.absolute,
                   rhp(den), rhp(num))


def compare_band(order: int, band: float, ms=None) -> list[BandRow]:
    """Max errors on ``[0, band]`` of ``Bm,n``, Padé ``Pm,n`` and Paynter of the same order.

    Parameters
    ----------
    order : int
        Denominator degree ``n`` (states per link).
    band : float
        ``(omega tau)max``; rounded as in :func:`round_band` for every row.
    ms : iterable of int, optional
        Numerator degrees; default ``(0, n-1, n)`` (deduplicated).  Paynter rows appear for
        ``m = 0`` and ``m = n`` (``Pi0,n``, ``Pin,n``).

    Returns
    -------
    list of BandRow
        For each ``m``: ``Pm,n``, the Paynter one if any, then ``Bm,n@band``.
    """
    _check_orders(0, order)
    band = round_band(band)
    n = int(order)
    ms = sorted({0, n - 1, n} if ms is None else {int(m) for m in ms})
    rows = []
    for m in ms:
        _check_orders(m, n)
        rows.append(_row(f"P{m},{n}", "P", m, n, band, *_pade(m, n)))
        pay = _paynter(m, n)
        if pay is not None:
            rows.append(_row(f"Pi{m},{n}", "Pi", m, n, band, *pay))
        fit = fit_band(m, n, band)
        rows.append(_row(fit.name, "B", m, n, band, fit.num, fit.den))
    return rows


def compare_orders(x_max: float, max_order: int) -> list[BandRow]:
    """:func:`compare_band` rows for the orders ``1..max_order`` (capped at :data:`MAX_ORDER`)."""
    return [r for n in range(1, min(int(max_order), MAX_ORDER) + 1)
            for r in compare_band(n, x_max)]
