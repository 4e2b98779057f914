"""Exact characteristic roots of the delay model: ``det M(s) = 0`` with a certified count.

The model (paper eqs. 4-6, see :mod:`selector.model`)

    D x'(t) + B x(t) + sum_l C[:, l] x_{j(l)}(t - tau_l) = 0

has the characteristic matrix ``M(s) = s D + B + C diag(e^{-s tau}) S``.  Its roots are found in
the box ``sigma_min <= Re s <= sigma_max``, ``|Im s| <= omega_top`` (``omega_top = 1.2 * 2 pi *
band * fmax``) in four steps, one module each:

1. *Candidates* (:mod:`.collocation`): eigenvalues of a Chebyshev collocation of the
   infinitesimal generator (as in TRACE-DDE / DDE-BIFTOOL).
2. *Newton refinement* (:mod:`.newton`) on the exact ``M(s)``: damped Newton on ``det M``
   through ``t(s) = d log det M / ds = tr(M^-1 M')``, a multiplicity used only when proven by the
   argument principle.  A candidate is a root only if its backward error
   ``sigma_min(M(s)) / (|s| |D| + |B| + sum_l |e^{-s tau_l}| |C_l|)`` is below ``tol``: spurious
   discretization eigenvalues never pass.
3. *Dedupe and multiplicity* (:mod:`.driver`): copies are clustered (a double root is only found
   to ~sqrt(eps)) and the multiplicity is checked by the argument principle on a small square.
4. *Certified count* (:mod:`.counting`): the winding number of ``det M`` along the box boundary
   with the step controlled by ``|d arg det M / ds| <= |tr(M^-1 M')|``.  Where the count and the
   found roots disagree, the collocation is refined and the box is subdivided and searched.

The right edge ``sigma_max`` is a proven bound on ``Re s`` of any root (:mod:`.bounds`,
:func:`root_bound`) for ODE-type and index-1 DDAE models; for models of higher index it falls
back to the candidates' spectrum plus a margin, and says so.  The same bound certifies the cheap
stability verdict :func:`exact_stability`.

All evaluations of ``M`` are overflow-free (:mod:`.characteristic`: delayed columns scaled by
``e^{Re(s) tau}`` beyond ``|Re s| tau = 30``), and the box is limited to the range the
collocation resolves (:data:`.driver.SIGMA_TAU_MAX`; a band a long delay makes too dense is
refused with a one-line :class:`~selector.errors.NumericalError`).

Conjugate symmetry: ``M`` is real on the real axis, so roots come in conjugate pairs and only
``Im s >= 0`` is reported.  The box used for the count is symmetric, so a real root never lies
on its boundary; ``certified_count`` counts roots with ``|Im s| <= omega_top`` *including
conjugates* (a complex pair counts 2, a real root 1, each times its multiplicity).
"""

from .bounds import NeutralInfo, neutral_check, root_bound, sigma_max
from .characteristic import backward_error, characteristic_derivatives
from .collocation import collocation_eigenvalues
from .counting import count_in_box, winding_number
from .driver import NOT_DECIDED, STABLE, UNSTABLE, RootSet, Stability, exact_roots, \
    exact_stability
from .newton import newton_refine

__all__ = ["RootSet", "NeutralInfo", "Stability", "STABLE", "UNSTABLE", "NOT_DECIDED",
           "exact_roots", "exact_stability",
           "newton_refine", "backward_error", "winding_number", "collocation_eigenvalues",
           "neutral_check", "root_bound", "sigma_max", "characteristic_derivatives",
           "count_in_box"]
