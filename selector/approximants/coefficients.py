"""Exact coefficients of the paper's approximant families (paper eqs. 12-22).

Every family is built in exact rational arithmetic (:class:`fractions.Fraction`) and rounded to
float once, so the float coefficients are correctly rounded (<= 1 ulp) for any order.  Paynter's
coefficients (eq. 12) contain powers of ``1/pi**2``; they are formed exactly with a 50-digit
rational value of pi and rounded once as well.

All polynomials are lists of ``Fraction`` in ascending powers of ``z = s*tau``.
"""

from __future__ import annotations

from fractions import Fraction
from math import factorial

# pi to 50 decimals: enough that the rounding to float below is the only error.
PI = Fraction("3.14159265358979323846264338327950288419716939937510")
_PI2 = PI * PI

Poly = list  # list[Fraction], ascending powers


def polymul(p: Poly, q: Poly) -> Poly:
    """Exact product of two ascending coefficient lists."""
    out = [Fraction(0)] * (len(p) + len(q) - 1)
    for i, a in enumerate(p):
        if a:
            for j, b in enumerate(q):
                out[i + j] += a * b
    return out


def polypow(p: Poly, k: int) -> Poly:
    """``p(z)**k`` in exact arithmetic (the chains ``(..)^-k`` of eqs. 20-22)."""
    out = [Fraction(1)]
    for _ in range(k):
        out = polymul(out, p)
    return out


def reflect(p: Poly) -> Poly:
    """``p(-z)``."""
    return [(-c if k % 2 else c) for k, c in enumerate(p)]


def scale(p: Poly, c: Fraction) -> Poly:
    """``p(c z)``."""
    return [a * c**k for k, a in enumerate(p)]


def taylor_exp(n: int) -> Poly:
    """``1 + z + z^2/2! + ... + z^n/n!``, the truncated series of ``e^z`` (eq. 13)."""
    return [Fraction(1, factorial(k)) for k in range(n + 1)]


def pade(m: int, n: int) -> tuple[Poly, Poly]:
    """Pade ``[m/n]`` of ``e^{-z}`` (eq. 15): ``b_k = (-1)^k m!(m+n-k)!/((m+n)! k! (m-k)!)``."""
    mn = factorial(m + n)
    num = [Fraction((-1) ** k * factorial(m) * factorial(m + n - k), mn * factorial(k) * factorial(m - k))
           for k in range(m + 1)]
    den = [Fraction(factorial(n) * factorial(m + n - k), mn * factorial(k) * factorial(n - k))
           for k in range(n + 1)]
    return num, den


def _elementary(values: list[Fraction]) -> Poly:
    """Coefficients of ``prod (1 + v w)`` in ascending powers of ``w``."""
    out = [Fraction(1)]
    for v in values:
        out = polymul(out, [Fraction(1), v])
    return out


def paynter_kc_ks(n: int) -> tuple[int, int]:
    """Numbers of factors ``(k_c, k_s)`` of the truncated products of eq. (12) giving degree ``n``.

    ``n = 2 k_c`` when ``k_c > k_s`` (then ``k_s = k_c - 1``, the largest that keeps the degree),
    ``n = 2 k_s + 1`` when ``k_c <= k_s`` (then ``k_c = k_s``).
    """
    if n % 2 == 0:
        return n // 2, n // 2 - 1
    return (n - 1) // 2, (n - 1) // 2


def paynter_exp(n: int) -> Poly:
    """Degree-``n`` Paynter polynomial approximating ``e^z`` (eq. 12):

    ``prod_{i<=kc} [1 + 4 z^2/((2i-1)^2 pi^2)] + z prod_{i<=ks} [1 + z^2/(i^2 pi^2)]``.
    """
    kc, ks = paynter_kc_ks(n)
    ch = _elementary([Fraction(4, (2 * i - 1) ** 2) / _PI2 for i in range(1, kc + 1)])
    sh = _elementary([Fraction(1, i * i) / _PI2 for i in range(1, ks + 1)])
    out = [Fraction(0)] * (n + 1)
    for j, c in enumerate(ch):
        out[2 * j] += c
    for j, c in enumerate(sh):
        out[2 * j + 1] += c
    return out
