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
The unknowns are the coefficients in the scaled variable ``w = z / x_max`` (the band becomes
``w in [0, 1]``, which keeps the monomial basis well conditioned up to order ~10), with the
columns equilibrated at the start.  Every step is a small convex problem, ``min max_i |c_i +
M_i u|`` over the fitting grid (an LP for the all-pass phase, an SOCP for the complex error),
solved by :func:`.minimax_step.minimax_step`: Clarabel called directly on an exchanged working set of
grid points, in the orthonormal basis of ``M``'s range (see :mod:`.minimax_step`).

1. *Starts*: the Padé and (where it exists, ``m = 0`` or ``m = n``) Paynter approximant of the
   same order (paper eqs. 15-17, the exact coefficients of :mod:`..coefficients`), and the fit
   one order lower -- on the same band, with the same weights -- times a fast section
   (:func:`.starts.raised`), so that raising the order never makes the fit markedly worse.
2. *Weighted equation error* (Sanathanan & Koerner 1963, the Lawson-type reweighting of the
   linearized problem by the previous denominator): for ``m < n``
   ``min max |B(jx) - exp(-jx) A(jx)| / |A_prev(jx)|``; for the all-pass form
   ``min max |Im(exp(-jx/2) A(jx))| / |A_prev(jx)|`` subject to ``Re(exp(-jx/2) A(jx)) >= 0``
   (the linearized condition ``arg A(jx) = x/2``: at the fixed point the residual is
   ``sin(dphi/2)``, the constraint keeps the branch ``|dphi| < pi``).  Fixed-point iterations
   from every start; an iterate whose denominator is not Hurwitz (damping below the floor) is
   rejected.
3. *Trust-region linearized minimax* (Madsen 1975, "An algorithm for minimax solution of
   overdetermined systems of non-linear equations"): the true error is linearized at the
   current iterate, ``e + (dB - F dA)/A`` or ``dphi - 2 Im(dA/A)``, minimized in max norm within
   a box ``|du| <= r`` and the linearized stability limits (every coefficient of ``A`` stays
   positive, the poles near the damping floor stay above it); the step is accepted when the
   true error decreases, ``r`` adapts to the ratio of actual to predicted decrease, steps
   whose denominator is not Hurwitz (or loses degree) are rejected and ``r`` shrunk, and the
   iteration stops when the predicted decrease falls to the accuracy of a step or to the
   rounding level of the error (``1e-15 max(1, x_max)``).  This converges to a local minimax
   point (a Chebyshev stationary point), from the best candidate of steps 1-2.

All candidates that can win are compared by their TRUE error on a fine grid, with the
coefficients converted back to ascending powers of ``z``; the best one is returned, so a fit
is never worse on the band than the best start it came from.  Global optimality is not
guaranteed (the problem is non-convex).  Fits are deterministic plain values (:class:`BandFit`,
approximants built by :func:`selector.approximants.rational`), cached in memory and in a
persistent cache (:mod:`.store`: ``~/.cache/selector`` unless ``SELECTOR_CACHE_DIR`` says
otherwise, ``off`` disables it).  :func:`clear_caches` forgets them, :func:`fit_counts`
counts how they were obtained.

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

from .api import (FitCounts, band_optimal, band_optimal_weighted, clear_caches, fit_band,
                  fit_counts, fit_weighted)
from .compare import BandRow, band_row, compare_band, compare_orders
from .fitter import MIN_DAMPING, BandFit
from .labels import BAND_DIGITS, MAX_ORDER, band_label, round_band
from .metrics import BandErrors, band_errors
from .store import cache_dir
from .weights import WEIGHT_POINTS, normalize_weights, weights_tag

__all__ = ["BandFit", "BandRow", "BandErrors", "FitCounts", "band_optimal",
           "band_optimal_weighted", "fit_band", "fit_weighted", "band_label", "round_band",
           "band_errors", "band_row", "compare_band", "compare_orders", "clear_caches",
           "fit_counts", "cache_dir", "MAX_ORDER", "BAND_DIGITS", "MIN_DAMPING", "WEIGHT_POINTS",
           "normalize_weights", "weights_tag"]
