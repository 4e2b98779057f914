"""The fit of one ``Bm,n`` (or ``Bwm,n``) on one band: starts, reweighting, trust region.

See :mod:`selector.approximants.band` for the method.  :func:`fit` is pure: the warm start it
needs (the fit one order lower, raised) is passed in, so a fit is a deterministic function of
its arguments, whichever cache its dependency came from.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from ...errors import NumericalError
from .labels import band_label
from .metrics import BandErrors, band_errors, factor_phase, fine_grid, objective
from .starts import damping, hurwitz, starts as closed_starts
from .minimax_step import MinimaxProblem, minimax_step
from .weights import weight_on, weights_tag

__all__ = ["BandFit", "fit", "MIN_DAMPING"]

_SK_ITERS = 8          # weighted equation-error iterations per start
_SK_GAIN = 1e-3        # relative decrease below which the reweighting counts as converged
_TR_ITERS = 40         # trust-region iterations
_PROBE_ITERS = 10      # iterations of the second trust region before it must do better
_STALL = 1e-4          # relative decrease over 6 accepted steps that counts as converged
_SCORE_MARGIN = 1.01   # candidates within this factor of the best grid error are verified
_PRED_TOL = 1e-9       # predicted relative decrease below which a point counts as stationary
_KEEP = 0.1            # a trust-region step keeps at least this part of each coefficient of A
_NEAR_FLOOR = 4.0      # poles with damping below this times the floor get linearized rows
_FLOOR_SLACK = 1e-6    # a warm start's damping may be this far (relative) below the floor
_NOISE = 1e-15         # absolute rounding level of the grid error (times max(1, band))
#: Smallest damping ratio -Re(p)/|p| of a fitted pole (unless a start already has less).
#: Below it the minimax buys phase with near-resonances (2 pi jumps of the phase) and adds
#: lightly damped parasitic modes to the engine model.
MIN_DAMPING = 0.05


@dataclass(frozen=True, eq=False)
class BandFit:
    """A fitted band-optimal rational function (pure coefficients, a plain value).

    Attributes
    ----------
    m, n : int
        Numerator and denominator degrees; ``m == n`` is the all-pass form.
    band : float
        The band ``(omega tau)max`` it is fitted on (already rounded, :func:`round_band`).
    num, den : ndarray
        Ascending coefficients in ``z = s tau``, ``num[0] = den[0] = 1`` (read-only).
    error : float
        Max on the band of the fitted objective: phase error in rad (all-pass) or
        ``|F(jx) - exp(-jx)|`` (``m < n``), on the fine verification grid; for a weighted
        fit, the max of ``w(x)`` times that error (``w`` normalized to max 1).
    start, start_error : str, float
        The best start (Padé/Paynter of the same order, or a warm start) and its error
        (same objective, same grid).
    iterations : int
        Trust-region iterations used.
    weights : tuple of float or None
        Normalized weight samples of a weighted fit (:func:`fit_weighted`), else None.
    solves : int
        Convex solves the fit took (0 for a fit read back from the disk cache).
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
    solves: int = 0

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


class _Point(NamedTuple):
    """An iterate evaluated on the fitting grid."""

    theta: np.ndarray
    roots: np.ndarray      # of A (scaled variable)
    zeta: float            # smallest damping ratio; -inf when the degree drops
    e: np.ndarray          # weighted error on the grid
    A: np.ndarray
    F: np.ndarray | None
    E: float               # max |e|


class _Fitter:
    """Scaled-variable fit on ``w = z / band in [0, 1]`` for one (m, n, band, weights)."""

    def __init__(self, m, n, band, weights=None):
        self.m, self.n, self.band = m, n, band
        self.allpass = m == n
        # grid: ~12 points per coefficient plus 8 per radian (>= 25 per ripple of the error,
        # so the continuous maximum exceeds the grid one by < 0.5 %; the reported error is
        # the fine-grid one)
        self.K = 64 * math.ceil((12 * (m + n + 1) + 8 * band) / 64)
        self.w = np.linspace(0.0, 1.0, self.K)
        self.x = band * self.w
        self.V = (1j * self.w[:, None]) ** np.arange(n + 1)   # monomials in jw
        self.target = np.exp(-1j * self.x)
        self.rot = np.exp(-0.5j * self.x)
        self.p = n if self.allpass else m + n
        self.scale_b = band ** np.arange(m + 1)
        self.scale_a = band ** np.arange(n + 1)
        self.sign = (-1.0) ** np.arange(n + 1)
        # frequency weight of the error (1, or the engine sensitivity, see fit_weighted)
        self.wt = np.ones(self.K) if weights is None else weight_on(weights, self.x, band)
        self.solves = 0
        self.weighted = weights is not None
        self.min_damping = MIN_DAMPING

    # coefficients: theta = (beta_1..beta_m, alpha_1..alpha_n) scaled; all-pass: alpha only
    def unpack(self, theta):
        alpha = np.concatenate(([1.0], theta[self.p - self.n:]))
        if self.allpass:
            return alpha * self.sign, alpha
        return np.concatenate(([1.0], theta[:self.m])), alpha

    def pack(self, num, den):
        alpha = np.asarray(den, float) * self.scale_a
        if self.allpass:
            return alpha[1:].copy()
        return np.r_[(np.asarray(num, float) * self.scale_b)[1:], alpha[1:]]

    def to_z(self, theta):
        beta, alpha = self.unpack(theta)
        return beta / self.scale_b, alpha / self.scale_a

    def point(self, theta) -> _Point:
        """The iterate ``theta`` evaluated once: roots of A, damping, error on the grid."""
        beta, alpha = self.unpack(theta)
        roots = np.roots(alpha[::-1])
        degree_ok = abs(alpha[-1]) > 1e-12 * np.max(np.abs(alpha)) and roots.size == self.n
        zeta = float(np.min(-roots.real / np.abs(roots))) if degree_ok else -np.inf
        A = self.V @ alpha
        if self.allpass:
            e, F = self.wt * (self.x - 2 * factor_phase(self.w, roots)), None
        else:
            F = (self.V[:, :self.m + 1] @ beta) / A
            e = self.wt * (F - self.target)
        return _Point(theta, roots, zeta, e, A, F, float(np.max(np.abs(e))))

    def jacobian(self, pt: _Point):
        """d residual / d theta of the true error at the iterate."""
        A, F = pt.A, pt.F
        if self.allpass:
            return -2 * self.wt[:, None] * np.imag(self.V[:, 1:] / A[:, None])
        return self.wt[:, None] * np.hstack([self.V[:, 1:self.m + 1] / A[:, None],
                                             -(F / A)[:, None] * self.V[:, 1:]])

    def _step(self, *args, **kw):
        step = minimax_step(*args, **kw)
        if step is not None:
            self.solves += step.solves
        return step

    # -- stage 2: weighted equation error (Sanathanan-Koerner / all-pass phase condition)
    def reweighted(self, pt: _Point, D) -> list[_Point]:
        out, seed = [], ()
        for _ in range(_SK_ITERS):
            beta, alpha = self.unpack(pt.theta)
            W = self.wt / np.abs(pt.A)
            if self.allpass:
                g = self.rot * pt.A
                J = np.imag(self.rot[:, None] * self.V[:, 1:]) * W[:, None]
                G = np.real(self.rot[:, None] * self.V[:, 1:]) * W[:, None]
                step = self._step(J * D, g.imag * W, 1e6, G * D, -g.real * W, seed=seed)
            else:
                eq = self.V[:, :self.m + 1] @ beta - self.target * pt.A
                J = np.hstack([self.V[:, 1:self.m + 1], -self.target[:, None] * self.V[:, 1:]])
                step = self._step(J * D * W[:, None], eq * W, 1e6, seed=seed)
            if step is None:
                break
            seed = step.points
            new = self.point(pt.theta + D * step.u)
            if not new.zeta > self.min_damping:
                break
            out.append(new)
            if new.E > (1 - _SK_GAIN) * pt.E:      # the fixed point is reached (or it drifts away)
                break
            pt = new
        return out

    def stability_rows(self, pt: _Point, D):
        """Linearized stability constraints ``L u >= l`` of a trust-region step.

        Necessary for Hurwitz: every coefficient of ``A`` positive; a step keeps at least the
        part :data:`_KEEP` of each (a real pole leaves through infinity when the leading one
        changes sign).  Damping floor of the poles near it: a pole ``p`` moves by ``dp =
        -sum_k p^k dalpha_k / A'(p)`` and keeps damping ``zeta`` while ``Im(p e^{-j(pi -
        psi)}) >= 0``, ``cos psi = zeta`` (upper half-plane; the conjugate gives the same
        row).  Without these rows the trust region learns of the limits only by rejected steps.
        """
        alpha = self.unpack(pt.theta)[1]
        off = self.p - self.n
        k = np.arange(1, self.n + 1)
        L = np.zeros((self.n, self.p))
        L[:, off:] = np.diag(D[off:])
        l = -(1.0 - _KEEP) * alpha[1:]
        r = pt.roots
        r = r[(r.imag > 0) & (-r.real < _NEAR_FLOOR * self.min_damping * np.abs(r))]
        if r.size:
            dA = np.polynomial.polynomial.polyval(r, alpha[1:] * k)       # A'(p)
            rot = np.exp(-1j * (np.pi - np.arccos(self.min_damping)))
            g = np.zeros((r.size, self.p), complex)
            g[:, off:] = -(r[:, None] ** k) / dA[:, None] * D[off:]
            L = np.vstack([L, np.imag(g * rot)])
            l = np.concatenate([l, -np.imag(r * rot)])
        return L, l

    # -- stage 3: trust-region linearized minimax (Madsen)
    def trust_region(self, pt: _Point, D, iters=_TR_ITERS):
        radius, hist, its, seed = 0.5, [pt.E], 0, ()
        noise = _NOISE * max(1.0, self.band)      # rounding level of the grid error itself
        model = None
        for its in range(1, iters + 1):
            if model is None:                     # the linear model at a new iterate
                L, l = self.stability_rows(pt, D)
                model = MinimaxProblem(self.jacobian(pt) * D, pt.e, L=L, l=l)
            step = model.solve(radius, seed)
            if step is None:
                radius /= 4
                if radius < 1e-10:
                    break
                continue
            self.solves += step.solves
            seed = step.points
            pred = pt.E - step.value
            if pred <= max(_PRED_TOL * pt.E, noise):     # stationary (to a step's accuracy)
                break
            new = self.point(pt.theta + D * step.u)
            rho = (pt.E - new.E) / pred if new.zeta > self.min_damping else -1.0
            if rho > 1e-3:
                pt, model = new, None
                hist.append(pt.E)
                if len(hist) > 6 and hist[-7] - pt.E <= _STALL * hist[-7]:
                    break
            if rho < 0.25:          # shrink below the step taken (a box it did not touch
                radius = min(radius, float(np.max(np.abs(step.u)))) / 4    # repeats it)
            elif rho > 0.75:
                radius *= 2
            if radius < 1e-10:
                break
        return pt, its

    def run(self, starts):
        """Reweighted iterates from every start, then the trust region from the best one.

        Returns ``[(start name, point)]`` of every start and reweighted iterate, those of the
        trust region's ends, and the trust-region iterations.  For ``m = 0`` (no zeros) a second
        trust region starts from the best candidate of the other kind of start (closed form
        vs. the raised lower-order fit): there the fast pole of the raised start may leave the
        first one at a poorer local minimum.  The second runs :data:`_PROBE_ITERS` iterations
        and goes on (to :data:`_TR_ITERS` in all) only if it is ahead by then.
        """
        cands = [(name, self.point(self.pack(num, den))) for name, num, den in starts]
        # column equilibration from the first start's Jacobian
        D = 1.0 / np.maximum(np.max(np.abs(self.jacobian(cands[0][1])), axis=0), 1e-300)
        for name, pt in list(cands):
            cands += [(name, q) for q in self.reweighted(pt, D)]
        name, best = min(cands, key=lambda c: c[1].E)
        end, its = self.trust_region(best, D)
        ends = [(name, end)]
        warm = name.startswith("B")             # the raised start is named after its fit
        other = [c for c in cands if c[0].startswith("B") != warm]
        if self.m == 0 and other:       # a short probe, continued where it does better
            name2, best2 = min(other, key=lambda c: c[1].E)
            end2, its2 = self.trust_region(best2, D, _PROBE_ITERS)
            if end2.E < end.E and its2 == _PROBE_ITERS:
                end2, more = self.trust_region(end2, D, _TR_ITERS - _PROBE_ITERS)
                its2 += more
            ends.append((name2, end2))
            its += its2
        return cands, ends, its


def fit(m: int, n: int, band: float, weights=None, warm=()) -> BandFit:
    """Fit ``Bm,n`` (``weights`` None) or ``Bwm,n`` on ``[0, band]`` from the given starts.

    Parameters
    ----------
    m, n : int
        Degrees (checked by the caller).
    band : float
        Rounded band.
    weights : tuple or None
        Normalized weight samples (:func:`~.weights.normalize_weights`).
    warm : sequence of (name, num, den)
        Warm starts besides Padé/Paynter of the same order (the lower-order fit raised,
        :func:`~.starts.raised`).

    Returns
    -------
    BandFit
        The best candidate by the true objective on the fine grid; never worse than its best
        start.

    Examples
    --------
    >>> f = fit(1, 1, 2.0)
    >>> f.name, f.error < f.start_error
    ('B1,1@2', True)
    """
    allpass = m == n
    closed = closed_starts(m, n)
    fitter = _Fitter(m, n, band, weights)
    floor = min([MIN_DAMPING] + [0.5 * damping(den) for _, _, den in closed])
    # a warm start sits on the floor where the lower fit's damping limit was active (up to
    # rounding): keep it, and let the floor give way by that rounding so it stays feasible
    zeta = [damping(np.asarray(den) * fitter.scale_a) for _, _, den in warm]
    warm = [s for s, z in zip(warm, zeta) if z >= (1 - _FLOOR_SLACK) * floor]
    fitter.min_damping = min([floor] + [(1 - 1e-9) * z for z in zeta
                                        if z >= (1 - _FLOOR_SLACK) * floor])
    given = [(name, np.array(num, float), np.array(den, float)) for name, num, den in
             list(closed) + list(warm)]
    cands, ends, its = fitter.run(given)
    x = fine_grid(band)
    wt = None if weights is None else weight_on(weights, x, band)
    # true error on the fine grid, coefficients converted back to z, of the candidates that
    # can win (the fitting grid's max is within 0.5 % of the continuous one) and the ends of
    # the trust region; the starts with their exact coefficients (no round trip)
    ns = len(given)
    start_bar = _SCORE_MARGIN * min(pt.E for _, pt in cands[:ns])
    start_scores = [(objective(num, den, allpass, x, wt), name, num, den)
                    for (name, num, den), (_, pt) in zip(given, cands[:ns])
                    if pt.E <= start_bar and hurwitz(den)]
    bar = _SCORE_MARGIN * min(pt.E for _, pt in cands + ends)
    scored = []
    for name, pt in [c for c in cands[ns:] if c[1].E <= bar] + ends:
        num, den = fitter.to_z(pt.theta)
        if hurwitz(den):
            scored.append((objective(num, den, allpass, x, wt), name, num, den))
    start_error, start_name = min(start_scores, key=lambda s: s[0])[:2] if start_scores \
        else (np.inf, given[0][0])
    err, _, num, den = min(start_scores + scored, key=lambda s: s[0])
    if not (err <= start_error) or not hurwitz(den):       # invariants of the method
        raise NumericalError(f"band-optimal fit B{m},{n}@{band_label(band)}: the result is "
                             f"worse than its Padé/Paynter start or not Hurwitz")
    num, den = np.array(num, float), np.array(den, float)
    num.setflags(write=False)
    den.setflags(write=False)
    return BandFit(m=m, n=n, band=band, num=num, den=den, error=float(err),
                   start=start_name, start_error=float(start_error), iterations=int(its),
                   weights=weights, solves=fitter.solves)
