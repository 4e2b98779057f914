"""The :class:`Approximant` object: a rational replacement ``F(z) = B_m(z)/A_n(z)`` of ``e^{-z}``.

``z = s*tau`` throughout; coefficients are ascending with ``den[0] == 1`` (paper eq. 8).  Each
approximant carries its factorization into real *sections* of degree <= 2, which is what it is
evaluated and realized with: a product of low-order factors is accurate where the expanded
polynomials of order 10-20 are not.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Sequence

import numpy as np

from ..arrays import frozen
from ..errors import InputError, NumericalError
from . import realization

_CHUNK = 1 << 16      # elements per temporary in the vectorized evaluations (evaluation.py)

# A root whose imaginary part is below this (relative) is taken as real.
_REAL_TOL = 1e-9


def _trim(c: np.ndarray) -> np.ndarray:
    nz = np.flatnonzero(c)
    return c[: nz[-1] + 1] if nz.size else c[:1]


def polyroots(c) -> np.ndarray:
    """Roots of the ascending polynomial ``c`` (``c[0] != 0``), accurate for degree <= 40.

    The variable is rescaled so the roots have unit geometric mean (balancing the companion
    matrix), and every root is polished by Newton steps on the original coefficients.
    """
    c = _trim(np.asarray(c, dtype=float))
    n = len(c) - 1
    if n == 0:
        return np.zeros(0, complex)
    rho = abs(c[0] / c[n]) ** (1.0 / n) if c[0] else 1.0
    w = np.roots((c * rho ** np.arange(n + 1))[::-1]).astype(complex)
    r = w * rho
    # Newton polish with the residual computed exactly: the roots come out correct to about
    # an ulp of the float polynomial even where the float residual is pure rounding noise
    # (P20,20: 1e-7 -> 1e-16).
    M, e0 = _integers(c)
    dc = c[1:] * np.arange(1, n + 1)                  # c', as numpy's polyder forms it
    # one root of each conjugate pair is polished, the other mirrored
    r = np.where(np.abs(r.imag) <= 1e-12 * np.abs(r), r.real + 0j, r)
    upper = r[r.imag >= 0]
    for _ in range(2):
        upper = _quantize(upper)
        f = _exact_residual(M, e0, upper)
        d = _polyval(dc, upper)
        ok = d != 0
        step = np.where(ok, f / np.where(ok, d, 1), 0)
        small = np.abs(step) < 1e-3 * np.abs(upper) + 1e-300
        upper = np.where(small, upper - step, upper)
    cplx = upper[upper.imag > 0]
    if 2 * len(cplx) + np.count_nonzero(upper.imag <= 0) != n:
        return r                                  # no clean conjugate structure: keep eig roots
    return np.concatenate([upper[upper.imag <= 0].real + 0j, cplx, np.conj(cplx)])


def _integers(c: np.ndarray) -> tuple[list[int], int]:
    """``(M, e0)`` with ``c_k = M_k 2^e0`` exactly (integers ``M_k``)."""
    mant, exps = zip(*(_int_exp(v) for v in c))
    e0 = min(exps)
    return [m << (e - e0) for m, e in zip(mant, exps)], e0


def _exact_residual(M: list[int], e0: int, roots: np.ndarray) -> np.ndarray:
    """``c(r)`` for the float coefficients ``c_k = M_k 2^e0`` (:func:`_integers`) and float
    complex ``r``, exactly, rounded once.

    Everything is an integer times a power of two: Horner runs on Python integers.
    """
    n = len(M) - 1
    out = np.empty(len(roots), complex)
    for i, z in enumerate(roots):
        q = 52 - math.frexp(abs(z))[1]                     # z = (X + iY) 2^-q exactly
        X, Y = int(math.ldexp(z.real, q)), int(math.ldexp(z.imag, q))
        if q < 0:
            X, Y, q = X >> -q << -q, Y >> -q << -q, 0      # (not reached for |z| < 2^52)
        re, im = M[n], 0
        for k in range(n - 1, -1, -1):                     # acc <- acc (X + iY) + M_k 2^{q(n-k)}
            re, im = re * X - im * Y + (M[k] << (q * (n - k))), re * Y + im * X
        scale = 2 ** (q * n)
        out[i] = complex(_ratio(re, scale, e0), _ratio(im, scale, e0))
    return out


def _quantize(r: np.ndarray) -> np.ndarray:
    """Round each root to 53 bits relative to its modulus (so Horner's integers stay short)."""
    q = 52 - np.frexp(np.abs(r))[1]
    return np.ldexp(np.trunc(np.ldexp(r.real, q)), -q) + 1j * np.ldexp(np.trunc(np.ldexp(r.imag, q)), -q)


def _int_exp(v: float) -> tuple[int, int]:
    """``v = m * 2**e`` with integer ``m``."""
    if v == 0:
        return 0, 0
    num, den = float(v).as_integer_ratio()
    return num, -(den.bit_length() - 1)


def _ratio(a: int, scale: int, e0: int) -> float:
    """``a / scale * 2**e0`` correctly rounded (integer true division is)."""
    if e0 >= 0:
        return (a << e0) / scale
    return a / (scale << -e0)


def _low_roots(c) -> np.ndarray:
    """Roots of an ascending polynomial of degree <= 2 (stable quadratic formula)."""
    c = _trim(np.asarray(c, float))
    if len(c) == 1:
        return np.zeros(0, complex)
    if len(c) == 2:
        return np.array([-c[0] / c[1]], complex)
    c0, c1, c2 = c
    disc = complex(c1 * c1 - 4 * c0 * c2)
    sq = np.sqrt(disc)
    q = -(c1 + (sq if (np.conj(c1) * sq).real >= 0 else -sq)) / 2
    if q == 0:
        return np.zeros(2, complex)
    r = np.array([q / c2, c0 / q], complex)
    if disc.real < 0:          # exact conjugate pair
        r[1] = np.conj(r[0])
    return r


def _factors(roots: np.ndarray) -> list[tuple[int, np.ndarray, float]]:
    """Real factors ``(degree, ascending coeffs with c[0] = 1, |root|)`` of ``prod (1 - z/r)``."""
    out = []
    roots = np.asarray(roots, complex)
    mag = np.abs(roots)
    real = np.abs(roots.imag) <= _REAL_TOL * np.maximum(mag, 1e-300)
    for r in roots[real].real:
        out.append((1, np.array([0.0, 1.0]) if r == 0 else np.array([1.0, -1.0 / r]), abs(r)))
    upper = roots[~real & (roots.imag > 0)]
    lower = roots[~real & (roots.imag < 0)]
    if len(upper) != len(lower):
        raise NumericalError("complex roots of a real polynomial are not in conjugate pairs")
    for r in upper:
        m2 = abs(r) ** 2
        out.append((2, np.array([1.0, -2.0 * r.real / m2, 1.0 / m2]), abs(r)))
    out.sort(key=lambda f: f[2])
    return out


def _pair_sections(zeros: np.ndarray, poles: np.ndarray, gain: float):
    """Group zero and pole factors into proper sections of degree <= 2 (balanced by |root|)."""
    dens = [[d, c] for d, c, _ in _factors(poles)]
    nums = _factors(zeros)
    slots = [[np.array([1.0]), d] for d, _ in dens]  # [numerator, capacity left]
    cplx = [f for f in nums if f[0] == 2]
    reals = [f for f in nums if f[0] == 1]
    # Complex zero pairs need a fresh degree-2 denominator; merge two real poles if none is left.
    for _, c, _ in cplx:
        i = next((i for i, (d, _) in enumerate(dens) if d == 2 and slots[i][1] == 2), None)
        if i is None:
            ones = [i for i, (d, _) in enumerate(dens) if d == 1 and slots[i][1] == 1]
            if len(ones) < 2:
                raise NumericalError("cannot pair zeros with poles into proper sections")
            i, j = ones[:2]
            dens[i] = [2, np.convolve(dens[i][1], dens[j][1])]
            slots[i] = [np.array([1.0]), 2]
            del dens[j], slots[j]
        slots[i] = [c, 0]
    for _, c, _ in reals:
        i = next((i for i in range(len(dens)) if slots[i][1] >= 1), None)
        if i is None:
            raise NumericalError("more zeros than poles")
        slots[i] = [np.convolve(slots[i][0], c), slots[i][1] - 1]
    sections = [(num, den) for (num, _), (_, den) in zip(slots, dens)]
    if not sections:
        sections = [(np.array([1.0]), np.array([1.0]))]
    sections[0] = (sections[0][0] * gain, sections[0][1])
    return tuple((frozen(n), frozen(d)) for n, d in sections)


def _padded(polys) -> np.ndarray:
    """Read-only ``(k, 3)`` array of ``k`` ascending polynomials of degree <= 2, zero-padded."""
    out = np.zeros((len(polys), 3))
    for row, p in zip(out, polys):
        row[:len(p)] = p
    out.setflags(write=False)
    return out


def _polyval(c: np.ndarray, z):
    out = np.zeros_like(z) + c[-1]
    for a in c[-2::-1]:
        out = out * z + a
    return out


@dataclass(frozen=True, eq=False)
class Approximant:
    """A rational approximant ``F(z) = num(z)/den(z)`` of ``e^{-z}``, ``z = s*tau``.

    Attributes
    ----------
    name : str
        User-facing spelling (``"P2,2"``, ``"Pi0,3"``, ``"R3(P1,1)"``, ``"none"``).
    family : str
        ``"none"``, ``"T0"``, ``"Tn"``, ``"P"``, ``"Pi0"``, ``"Pin"``, ``"R(T0,1)"``,
        ``"R(T0,2)"``, ``"R(P1,1)"``, ``"B"`` (band-optimal) or ``"custom"``.
    order : int
        ``n``, the denominator degree = states added per delay link (eq. 10).
    m : int
        Numerator degree.
    num, den : ndarray
        Ascending coefficients in ``z`` (read-only), ``den[0] == 1``.
    sections : tuple of (ndarray, ndarray)
        Real factors ``(num_i, den_i)`` of degree <= 2 with ``prod num_i/den_i == F``; chains
        are their ``k`` equal elements, other families are factored from their poles and zeros.
    key : tuple
        Identity of the *function*: aliases (``P1,1 = T1,1 = Pi1,1 = R1(P1,1)``) share it.
    aliases : tuple of str
        Other names of the same function.
    """

    name: str
    family: str
    order: int
    m: int
    num: np.ndarray
    den: np.ndarray
    sections: tuple = None
    key: tuple = None
    aliases: tuple[str, ...] = ()
    _zeros_z: np.ndarray = field(default=None, repr=False)
    _poles_z: np.ndarray = field(default=None, repr=False)
    _sec3: tuple = field(default=None, repr=False)   # sections padded to (k, 3) num, den

    def __post_init__(self):
        set_ = object.__setattr__
        set_(self, "num", frozen(self.num))
        set_(self, "den", frozen(self.den))
        if self.sections is None:
            zeros = polyroots(self.num) if len(self.num) > 1 else np.zeros(0, complex)
            poles = polyroots(self.den) if len(self.den) > 1 else np.zeros(0, complex)
            set_(self, "sections", _pair_sections(zeros, poles, float(self.num[0])))
        else:
            # known factors (chains): roots of each low-order factor, not of the expanded
            # polynomial, whose repeated roots are ill-conditioned
            set_(self, "sections", tuple((frozen(n), frozen(d)) for n, d in self.sections))
            zeros = np.concatenate([_low_roots(n) for n, _ in self.sections] or [np.zeros(0)])
            poles = np.concatenate([_low_roots(d) for _, d in self.sections] or [np.zeros(0)])
            zeros, poles = zeros.astype(complex), poles.astype(complex)
        for z in (zeros, poles):
            z.setflags(write=False)
        set_(self, "_zeros_z", zeros)
        set_(self, "_poles_z", poles)
        secs = self.sections or ((np.array([1.0]), np.array([1.0])),)
        set_(self, "_sec3", tuple(_padded([p[i] for p in secs]) for i in (0, 1)))
        if self.key is None:
            set_(self, "key", function_key(self.num, self.den))
        set_(self, "aliases", tuple(a for a in self.aliases if a != self.name))

    # --- identity ---------------------------------------------------------------------------
    def __eq__(self, other):
        return isinstance(other, Approximant) and (self.name, self.key) == (other.name, other.key)

    def __hash__(self):
        return hash((self.name, self.key))

    def __repr__(self):
        return f"Approximant({self.name!r}, order={self.order}, m={self.m})"

    def __str__(self):
        return self.name

    # --- evaluation -------------------------------------------------------------------------
    def __call__(self, z):
        """``F(z)`` for complex ``z = s*tau`` (any shape), as the product of the sections."""
        z = np.asarray(z, dtype=complex)
        out = np.ones_like(z)
        for n, d in self.sections:
            out = out * (_polyval(n, z) / _polyval(d, z))
        return out

    def response(self, x):
        """``F(j x)`` for real ``x = omega*tau``."""
        return self(1j * np.asarray(x, dtype=float))

    def poles(self, tau: float = 1.0) -> np.ndarray:
        """Poles in ``s`` (rad/s) for delay ``tau`` (s): roots of ``den(s tau)``."""
        return self._poles_z / tau

    def zeros(self, tau: float = 1.0) -> np.ndarray:
        """Zeros in ``s`` (rad/s) for delay ``tau`` (s): roots of ``num(s tau)``."""
        return self._zeros_z / tau

    @property
    def rhp_poles(self) -> int:
        """Number of poles with ``Re > 0`` (computed, not taken from the paper)."""
        return int(np.count_nonzero(self._poles_z.real > _REAL_TOL * np.abs(self._poles_z)))

    @property
    def rhp_zeros(self) -> int:
        """Number of zeros with ``Re > 0``."""
        return int(np.count_nonzero(self._zeros_z.real > _REAL_TOL * np.abs(self._zeros_z)))

    @property
    def is_allpass(self) -> bool:
        """``|F(jx)| = 1`` for all real x: ``num(z) = ±den(-z)`` (Pn,n, Tn,n, Pin,n, Rk(P1,1))."""
        if self.m != self.order:
            return self.order == 0
        refl = self.den * (-1.0) ** np.arange(len(self.den))
        scale = np.max(np.abs(self.den))
        return bool(np.allclose(self.num, refl, rtol=1e-13, atol=1e-15 * scale)
                    or np.allclose(self.num, -refl, rtol=1e-13, atol=1e-15 * scale))

    # --- realizations (selector.approximants.realization) -----------------------------------
    def state_space(self, tau: float, spectral: bool = False):
        """``(A, B, C, D)`` realizing ``F(s tau)``; see :func:`realization.state_space`."""
        return realization.state_space(self, tau, spectral=spectral)

    def ode_text(self, x: str = "x", y: str = "y", tau: str | float = "tau", form: str = "10",
                 digits: int = 12) -> str:
        """The link ``y = F(p tau) x`` as ODE text; see :func:`realization.ode_text`."""
        return realization.ode_text(self, x=x, y=y, tau=tau, form=form, digits=digits)


def function_key(num, den) -> tuple:
    """Identity of the rational function: its trimmed float coefficients (``-0.0`` -> ``0.0``)."""
    n = tuple(float(v) + 0.0 for v in _trim(np.asarray(num, float)))
    d = tuple(float(v) + 0.0 for v in _trim(np.asarray(den, float)))
    return (n, d)


def rational(name: str, num, den, family: str = "custom", sections=None,
             aliases: Sequence[str] = ()) -> Approximant:
    """Build an :class:`Approximant` from coefficients (used for fitted band-optimal ones).

    Parameters
    ----------
    name : str
    num, den : array_like
        Ascending coefficients in ``z = s tau``; ``den[0]`` must be 1 and ``deg num <= deg den``.
    family : str
    sections : sequence of (num_i, den_i), optional
        A known factorization into real factors of degree <= 2 (checked against ``num/den``).

    Raises
    ------
    InputError
        If the coefficients are not finite, ``den[0] != 1`` or the function is improper.
    """
    num = _trim(np.atleast_1d(np.asarray(num, dtype=float)))
    den = _trim(np.atleast_1d(np.asarray(den, dtype=float)))
    if num.ndim != 1 or den.ndim != 1 or not (np.all(np.isfinite(num)) and np.all(np.isfinite(den))):
        raise InputError(f"approximant '{name}': coefficients must be finite 1-D arrays")
    if abs(den[0] - 1.0) > 1e-12:
        raise InputError(f"approximant '{name}': den[0] must be 1 (ascending powers of s*tau), "
                         f"got {den[0]!r}")
    den = den.copy()
    den[0] = 1.0
    if len(num) > len(den):
        raise InputError(f"approximant '{name}': numerator degree {len(num) - 1} exceeds "
                         f"denominator degree {len(den) - 1} (improper)")
    if sections is not None:
        sections = tuple((np.asarray(n, float), np.asarray(d, float)) for n, d in sections)
        if any(len(n) > 3 or len(d) > 3 for n, d in sections):
            raise InputError(f"approximant '{name}': sections must have degree <= 2")
    a = Approximant(name=name, family=family, order=len(den) - 1, m=len(num) - 1, num=num,
                    den=den, sections=sections, aliases=tuple(aliases))
    if sections is not None:
        z = np.array([0.3j, 1.1j, 0.7 + 2.0j, 5.0j])
        exact = _polyval(num, z) / _polyval(den, z)
        if not np.allclose(a(z), exact, rtol=1e-9, atol=0):
            raise InputError(f"approximant '{name}': the product of the sections is not num/den")
    return a
