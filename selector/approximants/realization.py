"""State-space and ODE forms of an approximant (paper eqs. 10, 11, 19).

:func:`state_space` realizes ``F(s tau)`` as a cascade of balanced first- and second-order
sections (one per :attr:`Approximant.sections` entry).  Entries are ``O(|pole|) = O(1/tau)``,
so the realization stays accurate at orders where the companion (controller canonical) form
of the expanded polynomials -- :func:`companion` -- loses everything: the monic ``[10/10]``
Pade denominator has constant term ``(2n)!/n! tau^-n = 6.7e41`` at ``tau = 1e-3``.
"""

from __future__ import annotations

import numpy as np

from ..errors import InputError


def _section_ss(num: np.ndarray, den: np.ndarray, tau: float):
    """Balanced realization of one section ``num(s tau)/den(s tau)``, degree <= 2."""
    num = np.pad(np.asarray(num, float), (0, 3 - len(num)))
    den = np.pad(np.asarray(den, float), (0, 3 - len(den)))
    deg = 2 if den[2] != 0 else (1 if den[1] != 0 else 0)
    if deg == 0:
        return np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)), np.array([[num[0] / den[0]]])
    # in s: coefficient of s^k is c_k tau^k; make the denominator monic in s
    t = tau ** np.arange(3)
    a = den * t / (den[deg] * t[deg])
    b = num * t / (den[deg] * t[deg])
    if deg == 1:
        # b0 + b1 s over a0 + s: D = b1, residue r = b0 - b1 a0 at pole p = -a0
        d = b[1]
        r = b[0] - d * a[0]
        p = -a[0]
        g = np.sqrt(abs(r)) if r != 0 else 1.0
        return np.array([[p]]), np.array([[g]]), np.array([[r / g]]), np.array([[d]])
    d = b[2]
    r1 = b[1] - d * a[1]          # strictly proper part r1 s + r0 over s^2 + a1 s + a0
    r0 = b[0] - d * a[0]
    disc = a[1] ** 2 - 4 * a[0]
    if disc < 0:
        # modal form [[sig, w], [-w, sig]]: C adj(sI - A) B = (s - sig) c.b + w (c1 b2 - c2 b1)
        sig, w = -a[1] / 2, np.sqrt(-disc) / 2
        A = np.array([[sig, w], [-w, sig]])
        cvec = np.array([(r0 + sig * r1) / w, r1])     # with B = [0, 1]
    else:
        # real poles p1, p2: triangular cascade x1' = p1 x1 + g x2, x2' = p2 x2 + u
        sq = np.sqrt(disc)
        q = -(a[1] + np.copysign(sq, a[1])) / 2      # stable quadratic formula
        p1 = q if q != 0 else 0.0
        p2 = a[0] / q if q != 0 else 0.0
        g = np.sqrt(abs(p1 * p2)) or max(abs(p1), abs(p2), 1.0)
        A = np.array([[p1, g], [0.0, p2]])
        # Y = [c1 g + c2 (s - p1)] / ((s - p1)(s - p2)) with B = [0, 1]
        cvec = np.array([(r0 + r1 * p1) / g, r1])
    nb = np.sqrt(np.linalg.norm(cvec)) or 1.0
    B = np.array([[0.0], [nb]])
    C = (cvec / nb)[None, :]
    return A, B, C, np.array([[d]])


#: Power-of-two shrink of the coupling between consecutive sections for ``spectral=True``.
SPECTRAL_SHIFT = 26


def state_space(approximant, tau: float, spectral: bool = False):
    """``(A, B, C, D)`` realizing ``F(s tau)`` as a cascade of its sections.

    Section ``i`` feeds section ``i+1`` (``u_{i+1} = y_i``); each is a balanced first-order
    lag or a second-order block in modal form (complex pair) or triangular form (real pair).
    All entries are ``O(|pole|) = O(1/tau)``.

    A chain ``Rk(.)`` has ``k``-fold poles, i.e. a Jordan block of size ``k``: in *any*
    balanced realization the computed eigenvalues of such a block scatter by about
    ``eps**(1/k) |pole|`` (2 % for ``R10(T0,2)``), although the frequency response is exact
    to rounding.  ``spectral=True`` applies the exact (power-of-two) similarity that shrinks the
    coupling between sections by ``2**-26`` each, which makes ``eig(A)`` return the poles to
    ~1e-9; the price is a large output gain (``|C| ~ 2**(26(k-1))``), so use it to look at
    eigenvalues, not to integrate in time.

    Parameters
    ----------
    approximant : Approximant
    tau : float
        Delay (s), > 0.
    spectral : bool
        Scale the cascade coupling for accurate eigenvalues (see above).

    Returns
    -------
    A, B, C, D : ndarray
        Shapes ``(n, n), (n, 1), (1, n), (1, 1)`` with ``n = approximant.order``.
    """
    tau = float(tau)
    if not (tau > 0 and np.isfinite(tau)):
        raise InputError(f"delay tau must be a positive number of seconds, got {tau!r}")
    blocks = [_section_ss(n, d, tau) for n, d in approximant.sections]
    n = sum(b[0].shape[0] for b in blocks)
    A = np.zeros((n, n))
    B = np.zeros((n, 1))
    C = np.zeros((1, n))
    D = np.ones((1, 1))
    # cascade: x_i' = A_i x_i + B_i (C_prev x_prev + D_prev u) ... accumulated as (Cc, Dc)
    i = 0
    Cc = np.zeros((1, n))       # output of the cascade so far as a function of the states
    for Ai, Bi, Ci, Di in blocks:
        k = Ai.shape[0]
        sl = slice(i, i + k)
        A[sl, sl] = Ai
        A[sl, :i] = Bi @ Cc[:, :i]
        B[sl] = Bi * D[0, 0]
        Cc = Di * Cc
        Cc[:, sl] = Ci
        D = Di * D
        i += k
    C = Cc
    if spectral and len(blocks) > 1:
        sizes = [b[0].shape[0] for b in blocks]
        t = np.repeat(2.0 ** (SPECTRAL_SHIFT * np.arange(len(blocks))), sizes)
        A = A * t[None, :] / t[:, None]
        B = B / t[:, None]
        C = C * t[None, :]
    return A, B, C, D


def companion(approximant, tau: float):
    """Controller canonical form of the expanded ``num(s tau)/den(s tau)`` (for comparison).

    This is what ``scipy.signal.tf2ss`` builds; it is ill-conditioned beyond order ~5-10.
    """
    from scipy.signal import tf2ss
    n = approximant.order
    t = tau ** np.arange(n + 1)
    den = approximant.den * t
    num = np.pad(approximant.num, (0, n + 1 - len(approximant.num))) * t
    return tf2ss(num[::-1], den[::-1])


def frequency_response(A, B, C, D, s) -> np.ndarray:
    """``C (sI - A)^-1 B + D`` of a SISO realization at the points ``s``."""
    s = np.atleast_1d(np.asarray(s, complex))
    n = A.shape[0]
    if n == 0:
        return np.full(s.shape, D[0, 0], complex)
    M = s[:, None, None] * np.eye(n) - A
    x = np.linalg.solve(M, np.broadcast_to(B.astype(complex), (len(s), n, 1)))
    return (C @ x)[:, 0, 0] + D[0, 0]


# --- ODE text (paper eqs. 10, 11) -------------------------------------------------------------

def _num(v: float, digits: int) -> str:
    return f"{v:.{digits}g}"


def _deriv(var: str, k: int) -> str:
    return var if k == 0 else (f"d{var}/dt" if k == 1 else f"d^{k}{var}/dt^{k}")


def _tau(tau, k: int) -> str:
    if k == 0:
        return ""
    t = tau if isinstance(tau, str) else f"{float(tau):g}"
    return f"{t}" if k == 1 else f"{t}^{k}"


def _side(coeffs, var: str, tau, digits: int) -> str:
    terms = []
    for k, c in enumerate(coeffs):
        if c == 0:
            continue
        factors = [f for f in (_tau(tau, k), _deriv(var, k)) if f]
        body = "*".join(factors)
        mag = abs(c)
        term = body if mag == 1 else f"{_num(mag, digits)}*{body}"
        sign = "-" if c < 0 else "+"
        terms.append((sign, term))
    if not terms:
        return "0"
    first = ("-" if terms[0][0] == "-" else "") + terms[0][1]
    return " ".join([first] + [f"{s} {t}" for s, t in terms[1:]])


def ode_text(approximant, x: str = "x", y: str = "y", tau="tau", form: str = "10",
             digits: int = 12) -> str:
    """The delay link ``y(t) = x(t - tau)`` replaced by the ODE of the approximant.

    Parameters
    ----------
    approximant : Approximant
    x, y : str
        Names of the link's input and output.
    tau : str or float
        The delay, as a name or a number (seconds).
    form : {"10", "11", "cascade"}
        ``"10"``: paper eq. (10), ``a0 y + a1 tau y' + ... = b0 x + b1 tau x' + ...``.
        ``"11"``: eq. (11), with the intermediate variable ``z = x/A_n(p tau)``:
        ``A_n(p tau) z = x``, ``y = B_m(p tau) z``.
        ``"cascade"``: one eq.-(10) line per section (eq. 19 for chains), through
        intermediate variables ``y_1, y_2, ...``; the well-conditioned form for high orders.
    digits : int
        Significant digits of the coefficients.
    """
    a = approximant
    if form == "10":
        return f"{_side(a.den, y, tau, digits)} = {_side(a.num, x, tau, digits)}"
    if form == "11":
        zname = f"z_{y}"
        return (f"{_side(a.den, zname, tau, digits)} = {x}\n"
                f"{y} = {_side(a.num, zname, tau, digits)}")
    if form == "cascade":
        lines = []
        secs = a.sections
        inp = x
        for i, (n, d) in enumerate(secs):
            out = y if i == len(secs) - 1 else f"{y}_{i + 1}"
            lines.append(f"{_side(d, out, tau, digits)} = {_side(n, inp, tau, digits)}")
            inp = out
        return "\n".join(lines)
    raise InputError(f"ODE form must be '10', '11' or 'cascade', got {form!r}")
