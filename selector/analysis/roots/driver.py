"""The driver: all exact roots in a box with a certified count, and exact stability.

One concept, the exact roots in a box and the stability verdict they certify
(:class:`RootSet`, :class:`Stability`); the numerical parts are the modules it drives.

:func:`exact_roots` finds the roots of ``det M(s) = 0`` in the box ``sigma_min <= Re s <=
sigma_max``, ``|Im s| <= omega_top`` (``omega_top = 1.2 * 2 pi * band * fmax``): collocation
candidates (:mod:`.collocation`), Newton refinement (:mod:`.newton`), clustering and
multiplicities, the argument-principle count (:mod:`.counting`) and, where count and roots
disagree, a finer collocation and a subdivision search.  :func:`exact_stability` is the cheap
verdict alone: the certified count of roots in the right half-plane.

Trustworthy range.  Far left, ``|e^{-s tau}|`` grows like ``e^{|Re s| tau}``: the collocation
cannot resolve eigenfunctions ``e^{lambda theta}`` that vary by more than ``e^{SIGMA_TAU_MAX}``
over a delay, so the left edge is limited to ``|sigma_min| tau_max <= SIGMA_TAU_MAX`` (with a
warning).  A box whose roots need more collocation nodes than :data:`.collocation.NODES_MAX`
(a long delay: ``|s| tau`` of several hundred) is refused with a one-line
:class:`~selector.errors.NumericalError` instead of a slow, unreliable answer.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import connected_components

from ... import clock
from ...errors import InputError, NumericalError
from ...model import Engine
from ...progress import as_progress
from .certify import AXIS_RTOL, delay_independent, on_axis, verified_rhp_root
from .bounds import NeutralInfo, neutral_check, root_bound, sigma_max as proven_sigma_max
from .characteristic import backward_error, t_terms
from .collocation import NODES_MAX, collocation_eigenvalues, default_nodes, required_nodes
from .counting import box_vertices, count_in_box, winding_number
from .newton import newton_refine

__all__ = ["RootSet", "Stability", "exact_roots", "exact_stability", "SIGMA_TAU_MAX",
           "PENCIL_MAX", "STABLE", "UNSTABLE", "NOT_DECIDED"]

#: Largest ``|Re s| tau_max`` of the box's left edge (``e^40 ~ 2e17 > 1/eps``).
SIGMA_TAU_MAX = 40.0
#: Largest size of the collocation pencil (variables plus nodes) the driver will build.
PENCIL_MAX = 1500


def _cluster(roots: np.ndarray, rtol: float = 1e-6):
    """Group near-equal roots (Im >= 0 folded); returns centers and copy counts."""
    if roots.size == 0:
        return roots, np.zeros(0, int)
    z = np.where(roots.imag < 0, roots.conj(), roots)
    scale = np.maximum(1.0, np.abs(z))
    d = np.abs(z[:, None] - z[None, :])
    adj = csr_matrix(d <= rtol * np.maximum(scale[:, None], scale[None, :]))
    nc, lab = connected_components(adj, directed=False)
    centers = np.array([z[lab == c].mean() for c in range(nc)])
    sizes = np.bincount(lab, minlength=nc)
    real = np.abs(centers.imag) <= rtol * np.maximum(1.0, np.abs(centers))
    centers = np.where(real, centers.real + 0j, centers)
    return centers, sizes



def _multiplicities(engine: Engine, centers: np.ndarray) -> tuple[np.ndarray, list[str]]:
    """Multiplicity of each root: estimate ``-t^2/t'`` near it, confirmed by a small winding square."""
    notes = []
    if centers.size == 0:
        return np.zeros(0, int), notes
    allz = np.r_[centers, centers[centers.imag > 0].conj()]
    scale = np.maximum(1.0, np.abs(centers))
    dist = np.abs(centers[:, None] - allz[None, :])
    dist[np.arange(centers.size), np.arange(centers.size)] = np.inf
    nearest = dist.min(axis=1)
    w = np.minimum(1e-4 * scale, 0.3 * nearest)
    cplx = centers.imag > 0
    w = np.where(cplx, np.minimum(w, 0.5 * centers.imag), w)
    with np.errstate(all="ignore"):
        t, tp = t_terms(engine, centers + w * np.exp(0.7j))
        m_est = -t * t / tp
    m = np.where(np.isfinite(m_est), np.clip(np.round(m_est.real), 1, 16), 1).astype(int)
    for i in np.flatnonzero(m != 1):
        c, hw = centers[i], w[i]
        cnt = count_in_box(engine, (c.real - hw, c.real + hw, c.imag - hw, c.imag + hw))
        if cnt is not None and cnt >= 1:
            m[i] = cnt
        else:
            notes.append(f"multiplicity of root {c:.6g} not confirmed by winding (estimate {m[i]})")
    return m, notes

@dataclass(frozen=True)
class RootSet:
    """Exact characteristic roots in a box, with the certified count.

    Attributes
    ----------
    roots : ndarray of complex
        Distinct roots with ``Im s >= 0`` in the box, sorted by ``Im`` then ``Re``.
    multiplicities : ndarray of int
    residuals : ndarray of float
        Backward errors (:func:`backward_error`) of the roots.
    box : tuple of float
        ``(sigma_min, sigma_max, omega_top)`` (rad/s) of the counted box
        ``sigma_min <= Re s <= sigma_max``, ``|Im s| <= omega_top``.
    certified_count : int or None
        Argument-principle count in the box, conjugates included (``None``: did not settle).
    count_matches : bool
        ``certified_count == sum(multiplicity * (2 if Im > 0 else 1))``.
    sigma_max_proven : bool
        The right edge is a proven root bound (:func:`root_bound`).
    neutral : NeutralInfo
    stable : bool or None
        The exact verdict (:class:`Stability`): True (STABLE), False (UNSTABLE), None (NOT
        DECIDED); given only where certified.
    stability_certified : bool
        A verdict was given (``stable is not None``).
    fmax, band : float
        The band is ``0 <= f <= band * fmax`` (Hz); the box top is 1.2 times that.
    n_nodes : int
        Total Chebyshev degree used.
    warnings : tuple of str
    stability : Stability
        The verdict with its evidence.
    """

    roots: np.ndarray
    multiplicities: np.ndarray
    residuals: np.ndarray
    box: tuple[float, float, float]
    certified_count: int | None
    count_matches: bool
    sigma_max_proven: bool
    neutral: NeutralInfo
    stable: bool | None
    stability_certified: bool
    fmax: float
    band: float
    n_nodes: int
    warnings: tuple[str, ...] = field(default=())
    stability: "Stability | None" = None

    @property
    def f_hz(self) -> np.ndarray:
        """Frequencies of the roots, Hz: ``Im s / 2 pi``."""
        return self.roots.imag / (2 * np.pi)

    @property
    def decrement(self) -> np.ndarray:
        """``delta = -Re s / f`` (NaN for real roots)."""
        f = self.f_hz
        with np.errstate(all="ignore"):
            return np.where(f > 0, -self.roots.real / np.where(f > 0, f, 1.0), np.nan)

    @property
    def in_band(self) -> np.ndarray:
        """Mask of the roots with ``0 <= Im s <= 2 pi band fmax``."""
        return self.roots.imag <= 2 * np.pi * self.band * self.fmax * (1 + 1e-12)

    def expected_count(self) -> int:
        """Roots found, counted like ``certified_count`` (conjugates and multiplicities)."""
        return int(np.sum(self.multiplicities * np.where(self.roots.imag > 0, 2, 1)))


def _inside(z, box):
    x0, x1, y0, y1 = box
    return (z.real >= x0) & (z.real <= x1) & (z.imag >= y0) & (z.imag <= y1)


def _full(roots, mult):
    """Conjugate-closed list with multiplicities (for counting in arbitrary boxes)."""
    c = roots.imag > 0
    return np.r_[roots, roots[c].conj()], np.r_[mult, mult[c]]



def _delay_names(engine: Engine) -> dict[int, str]:
    """Delayed variable index -> name of its largest delay."""
    out = {}
    for j in np.unique(engine.link_variable_index):
        ls = [l for l, v in enumerate(engine.link_variable_index) if v == j]
        l = max(ls, key=lambda k: engine.link_tau[k])
        out[int(j)] = engine.links[l].delay
    return out


def exact_roots(engine: Engine, fmax: float, sigma_min: float | None = None, band: float = 1.0,
                *, decrement_max: float = 20.0, nodes=None, tol: float = 1e-9,
                max_depth: int = 4, progress=None) -> RootSet:
    """All roots of ``det M(s) = 0`` in the box, to near machine precision, with a certified count.

    Parameters
    ----------
    engine : Engine
    fmax : float
        Band top (Hz).  The box is ``|Im s| <= 1.2 * 2 pi * band * fmax``.
    sigma_min : float, optional
        Left edge of the box (1/s).  Default ``-decrement_max * band * fmax``: every mode of the band
        with decrement ``delta <= decrement_max`` (``lambda = -delta f + j 2 pi f``) is inside.
        Limited to ``|sigma_min| tau_max <= SIGMA_TAU_MAX`` (a warning says so).
    band : float
        Widening factor of the band (``--band``).
    decrement_max : float
        See ``sigma_min``.
    nodes : int or array, optional
        Chebyshev degree per delayed variable (default from the box size).
    tol : float
        Backward-error threshold for accepting a root.
    max_depth : int
        Subdivision depth of the search where the count exceeds the roots found.
    progress : Progress or bool, optional
        Reports the four steps (candidates, box, count, stability): :mod:`selector.progress`.

    Returns
    -------
    RootSet
        Its ``warnings`` say when the box edges were moved (off a root, or into the trustworthy
        range) and when the count is not settled or does not match.

    Raises
    ------
    InputError
        ``fmax`` or ``band`` not a positive number.
    NumericalError
        The box needs more collocation nodes than :data:`.collocation.NODES_MAX` per delayed
        variable (or a pencil larger than :data:`PENCIL_MAX`): a delay long for the band.

    Examples
    --------
    >>> from selector.model import Engine
    >>> e = Engine(name="x", variables=("x",), inputs=(), equations=("e",), D=[[1.0]],
    ...            B=[[0.0]], C=[[1.0]], E=np.zeros((1, 0)), links=[("x", "d")], delays={"d": 1.0})
    >>> rs = exact_roots(e, fmax=1.0)                       # s + e^{-s} = 0
    >>> rs.count_matches, rs.stable, complex(np.round(rs.roots[0], 6))
    (True, True, (-0.318132+1.337236j))
    """
    if not (np.isfinite(fmax) and fmax > 0):
        raise InputError(f"spectrum: fmax must be a positive number of Hz, got {fmax!r}")
    if not (np.isfinite(band) and band > 0):
        raise InputError(f"spectrum: the band factor must be a positive number, got {band!r}")
    warnings: list[str] = []
    omega_top = 1.2 * 2 * np.pi * band * fmax
    if sigma_min is None:
        sigma_min = -decrement_max * band * fmax
    sigma_min = float(sigma_min)
    tau_max = float(engine.link_tau.max()) if engine.n_links else 0.0
    if tau_max > 0 and -sigma_min * tau_max > SIGMA_TAU_MAX:
        limited = -SIGMA_TAU_MAX / tau_max
        warnings.append(f"exact-root box: left edge Re s = {limited:.4g} 1/s instead of "
                        f"{sigma_min:.4g} (|Re s| tau_max <= {SIGMA_TAU_MAX:g} with tau_max = "
                        f"{tau_max:g} s; further left e^(-s tau) is beyond double precision): "
                        "roots further left are not searched")
        sigma_min = limited
    neutral = neutral_check(engine)
    if neutral.neutral and not neutral.strongly_stable:
        warnings.append(neutral.message)
    proven = proven_sigma_max(engine)
    radius = max(omega_top, abs(sigma_min))
    if nodes is None:
        if engine.n_links:
            _check_resolvable(engine, radius, omega_top, sigma_min, band * fmax)
            nodes = default_nodes(engine, radius)
        else:
            nodes = 0
    nodes = np.atleast_1d(np.asarray(nodes, dtype=int))

    def candidates(nodes):
        lam = collocation_eigenvalues(engine, nodes, radius=radius)
        lam = lam[np.isfinite(lam)]
        lam = np.where(lam.imag < 0, lam.conj(), lam)
        span = max(omega_top, 1.0)
        keep = (lam.real >= sigma_min - 0.2 * span) & (lam.imag <= 1.2 * omega_top)
        if proven is not None:
            keep &= lam.real <= proven + 0.2 * span
        return lam[keep]

    with as_progress(progress).task("exact roots", total=4, unit="steps") as bar:
        return _roots_in_box(engine, fmax, band, warnings, omega_top, sigma_min, proven, nodes,
                             candidates, neutral, tol, max_depth, bar)


def _roots_in_box(engine, fmax, band, warnings, omega_top, sigma_min, proven, nodes,
                  candidates, neutral, tol, max_depth, bar) -> RootSet:
    """The steps of :func:`exact_roots` after its box is set, each ticking ``bar``."""
    cand = candidates(nodes)
    bar.update()
    if proven is not None:
        sigma_max = proven
    else:
        top = cand.real.max() if cand.size else 0.0
        sigma_max = max(top, 0.0) + max(1.0, 0.1 * omega_top)
        warnings.append("right edge of the box is not a proven root bound "
                        f"(sigma_max = {sigma_max:.4g} from the discretized spectrum)")
    box = [sigma_min, sigma_max, -omega_top, omega_top]
    requested = tuple(box)

    finder = _Finder(engine, tol)
    finder.add(cand)
    # keep the box edges off the roots: move an edge outwards (a little) if a root sits on it
    span = max(omega_top, abs(sigma_min), 1.0)
    for _ in range(10):
        c, _ = _cluster(finder.found)
        near_top = np.abs(c.imag - box[3]) < 1e-4 * span
        near_left = np.abs(c.real - box[0]) < 1e-4 * span
        if not (near_top.any() or near_left.any()):
            break
        if near_top.any():
            box[3] += 3e-4 * span
            box[2] = -box[3]
        if near_left.any():
            box[0] -= 3e-4 * span

    c, m, notes = finder.known(box)
    bar.update()
    count, raw, _ = winding_number(engine, box_vertices(box))
    if count is None or count != _total(c, m):
        # 1) finer collocation
        nodes = np.minimum(2 * nodes, NODES_MAX)
        finder.add(candidates(nodes))
        c, m, notes = finder.known(box)
        if count is None:                  # a root too close to the contour: nudge the box
            box[0] -= 1.7e-3 * span
            box[3] += 2.3e-3 * span
            box[2] = -box[3]
            count, raw, _ = winding_number(engine, box_vertices(box))
        # 2) subdivision search
        if count is not None and count > _total(c, m):
            _search(finder, tuple(box), max_depth)
            c, m, notes = finder.known(box)
    if box[0] != requested[0]:
        warnings.append(f"exact-root box: left edge moved from {requested[0]:.6g} to "
                        f"{box[0]:.6g} 1/s to keep the contour off a root")
    if box[3] != requested[3]:
        warnings.append(f"exact-root box: top edge moved from {requested[3]:.6g} to "
                        f"{box[3]:.6g} rad/s to keep the contour off a root")
    warnings.extend(notes)
    matches = count is not None and count == _total(c, m)
    if count is None:
        raw_txt = "not finite" if not np.isfinite(raw) else f"{raw:.3f}"
        warnings.append(f"argument-principle count did not settle (phase/2pi = {raw_txt})")
    elif not matches:
        warnings.append(f"certified count {count} != {_total(c, m)} roots found in the box")

    order = np.lexsort((c.real, c.imag))
    c, m = c[order], m[order]
    res = backward_error(engine, c) if c.size else np.zeros(0)
    bar.update()

    st = _decide(engine, c)
    bar.update()
    warnings.extend(st.notes)
    return RootSet(c, m, res, (box[0], box[1], box[3]), count, bool(matches),
                   proven is not None, neutral, st.stable, st.certified, float(fmax),
                   float(band), int(nodes.sum()) if nodes.size else 0, tuple(warnings), st)


def _check_resolvable(engine: Engine, radius, omega_top, sigma_min, f_top):
    """One-line NumericalError when the box needs a collocation beyond :data:`NODES_MAX`."""
    need = required_nodes(engine, radius)
    J = np.unique(engine.link_variable_index)
    size = engine.n_variables + np.minimum(need, NODES_MAX).sum()
    if need.max() <= NODES_MAX and size <= PENCIL_MAX:
        return
    q = int(np.argmax(need))
    name = _delay_names(engine)[int(J[q])]
    tau = engine.delays[name]
    limit = (f"{need.max():.3g} collocation nodes needed, at most {NODES_MAX}"
             if need.max() > NODES_MAX else f"collocation pencil {size:.3g} > {PENCIL_MAX}")
    raise NumericalError(
        f"spectrum: the root box (0..{f_top:g} Hz, Re s >= {sigma_min:.4g}) spans |s| tau up to "
        f"{radius * tau:.0f} for delay '{name}' ({tau:g} s), about "
        f"{omega_top * tau / np.pi:.3g} delay-born roots per root chain ({limit}): "
        "narrow the band (fmax, band factor)")


def _total(c, m) -> int:
    return int(np.sum(m * np.where(c.imag > 0, 2, 1)))


class _Finder:
    """Accumulates Newton-refined roots (all copies); clusters them on demand."""

    def __init__(self, engine, tol):
        self.engine, self.tol = engine, tol
        self.found = np.zeros(0, complex)

    def add(self, z):
        if np.size(z):
            r, ok, _ = newton_refine(self.engine, z, tol=self.tol)
            self.found = np.r_[self.found, r[ok]]

    def known(self, box):
        """Distinct roots (Im >= 0) inside ``box``, multiplicities, notes."""
        c, _ = _cluster(self.found)
        b = (box[0], box[1], 0.0, box[3])
        c = c[_inside(c, b)]
        m, notes = _multiplicities(self.engine, c)
        return c, m, notes


def _search(finder: _Finder, box, depth):
    """Subdivide ``box`` where the winding count exceeds the roots found; Newton from a grid inside."""
    engine = finder.engine
    big = (box[0], box[1], 0.0, box[3])
    stack = [(box, depth)]
    while stack:
        b, d = stack.pop()
        cnt = count_in_box(engine, b)
        cf, mf = _full(*finder.known(big)[:2])
        have = int(mf[_inside(cf, b)].sum())
        if cnt is None or cnt <= have:
            continue
        x0, x1, y0, y1 = b
        gx, gy = np.meshgrid(np.linspace(x0, x1, 7)[1:-1], np.linspace(y0, y1, 7)[1:-1])
        finder.add((gx + 1j * gy).ravel())
        cf, mf = _full(*finder.known(big)[:2])
        if int(mf[_inside(cf, b)].sum()) >= cnt or d == 0:
            continue
        # split along lines kept away from the known roots
        xs = _split(x0, x1, cf.real)
        ys = _split(y0, y1, cf.imag)
        for bx in ((x0, xs), (xs, x1)):
            for by in ((y0, ys), (ys, y1)):
                stack.append(((bx[0], bx[1], by[0], by[1]), d - 1))


def _split(a, b, coords):
    best, score = None, -1.0
    for f in (0.5, 0.46, 0.54, 0.41, 0.59, 0.37, 0.63):
        x = a + f * (b - a)
        sc = np.min(np.abs(coords - x)) if coords.size else np.inf
        if sc > score:
            best, score = x, sc
        if sc > 0.02 * (b - a):
            break
    return best




# Exact stability: three verdicts
# --------------------------------------------------------------------------------------------
#: The three verdicts, as written in reports (JSON: lower case).
STABLE, UNSTABLE, NOT_DECIDED = "STABLE", "UNSTABLE", "NOT DECIDED"


@dataclass(frozen=True)
class Stability:
    """Exact stability of the delay model: STABLE, UNSTABLE or NOT DECIDED, with the evidence.

    A verdict is given only where it is certified: STABLE by a delay-independent small-gain
    bound (:func:`.certify.delay_independent`) or by an argument-principle count of zero roots
    in the region ``Re s >= 0``, ``|s| <= R(0)`` that holds every right-half-plane root
    (:func:`.bounds.root_bound`); UNSTABLE only with a root in the right half-plane found and
    verified by its own count (:func:`.certify.verified_rhp_root`).  Otherwise NOT DECIDED, with
    the reason (a root within :data:`.certify.AXIS_RTOL` of the imaginary axis, a count that did
    not settle, no proven bound and no root found, a count no root was located for).

    Attributes
    ----------
    stable : bool or None
        ``None``: not decided.
    certified : bool
        A verdict was given (``stable is not None``).
    rhp_count : int or None
        Roots with ``Re s >= 0``, multiplicities and conjugates included (``None``: not counted).
    rhp_roots : ndarray of complex
        The verified roots with ``Re s > 0`` found (``Im >= 0``), rightmost first.
    notes : tuple of str
        Why the verdict is not decided (empty when it is).
    how : str
        How the verdict was reached (one phrase; empty when not decided).
    """

    stable: bool | None
    certified: bool
    rhp_count: int | None
    rhp_roots: np.ndarray
    notes: tuple[str, ...] = ()
    how: str = ""

    @property
    def verdict(self) -> str:
        """``"STABLE"``, ``"UNSTABLE"`` or ``"NOT DECIDED"``."""
        return NOT_DECIDED if self.stable is None else STABLE if self.stable else UNSTABLE

    def describe(self) -> str:
        """The verdict with its evidence: ``"STABLE (certified: ...)"``, ``"NOT DECIDED (...)"``."""
        if self.stable is None:
            return f"{NOT_DECIDED} ({'; '.join(self.notes) or 'no certificate'})"
        return f"{self.verdict} (certified: {self.how})"

    def to_dict(self) -> dict:
        """JSON form: ``verdict`` (``stable``, ``unstable``, ``not decided``), ``how``,
        ``reason``, ``rhp_count`` and the verified ``rhp_roots``."""
        return {"verdict": self.verdict.lower(), "how": self.how or None,
                "reason": "; ".join(self.notes) or None, "rhp_count": self.rhp_count,
                "rhp_roots": [{"re": float(z.real), "im": float(z.imag)}
                              for z in self.rhp_roots]}

    @property
    def warning(self) -> str | None:
        """The warning a gain study needs, or None when the exact model is stable.

        An unstable (or undecided) exact model has no steady frequency response: its gains
        ``W(j omega)`` are then a formal measure (the transfer function on the imaginary axis),
        not a response one can measure.
        """
        if self.stable:
            return None
        formal = ("its gains W(j omega) are a formal measure (no steady frequency response "
                  "exists), not a measurable response")
        if self.stable is None:
            return "exact model: stability NOT DECIDED (" + "; ".join(self.notes) + "); " \
                + "if it is unstable, " + formal
        return f"exact model is UNSTABLE ({self.how}): {formal}"


def _fmt_root(z: complex) -> str:
    if z.imag > 0:
        return f"{z.real:.4g} + {z.imag:.4g}j ({z.imag / (2 * np.pi):.4g} Hz)"
    return f"{z.real:.4g}"


def _rhp_count(engine: Engine, proven, scale: float, fast=None):
    """``(count, R0, note)`` of roots with ``Re s >= 0``; count None when not provable/settled."""
    R0 = root_bound(engine, 0.0)
    if R0 is None or proven is None:
        return None, None, ("no proven bound on right-half-plane roots (no differential part, a "
                            "neutral part, or an algebraic block of index > 1)")
    eps = 1e-9 * max(1.0, scale)
    cnt = count_in_box(engine, (-eps, proven, -(R0 + 1.0), R0 + 1.0), fast=fast)
    if cnt is None:
        return None, R0, "the right-half-plane count did not settle (a root on or near the " \
            "imaginary axis?)"
    return cnt, R0, ""


def _locate_rhp(engine: Engine, R0) -> np.ndarray:
    """Candidate roots with ``Re s >= -small``: collocation on the bound's disc, then Newton."""
    radius = min(R0 + 1.0, 1e4) if R0 is not None else 1e3
    if engine.n_links:
        need = required_nodes(engine, radius)
        nodes = np.clip(need, 12, NODES_MAX).astype(int)
        lam = collocation_eigenvalues(engine, nodes, radius=radius)
    else:
        lam = collocation_eigenvalues(engine)
    lam = lam[np.isfinite(lam) & (lam.real > -0.05 * max(radius, 1.0))]
    if not lam.size:
        return np.zeros(0, complex)
    r, ok, _ = newton_refine(engine, np.where(lam.imag < 0, lam.conj(), lam))
    return r[ok]


def _decide(engine: Engine, found: np.ndarray, *, locate: bool = True) -> Stability:
    """The verdict from the certificates (class docstring); ``found``: roots known already."""
    sg = delay_independent(engine)
    if sg.proven:
        return Stability(True, True, 0, np.zeros(0, complex), (), sg.reason)
    proven = proven_sigma_max(engine)
    R0 = root_bound(engine, 0.0)
    scale = max(1.0, R0 or 1.0)
    cnt, _, note = _rhp_count(engine, proven, scale)
    clock.check()
    found = np.asarray(found, dtype=complex)
    if locate and (cnt is None or cnt > 0):
        found = np.r_[found, _locate_rhp(engine, R0)]
    c, _ = _cluster(found[found.real >= -AXIS_RTOL * np.maximum(1.0, np.abs(found))])
    axis = c[on_axis(c)]
    right = c[~on_axis(c) & (c.real > 0)]
    right = right[np.argsort(-right.real)]
    verified = np.array([z for z in right if verified_rhp_root(engine, z)], dtype=complex)
    if verified.size:
        z = verified[0]
        how = ((f"{cnt} root(s) with Re s >= 0" if cnt else "a root with Re s > 0")
               + f", rightmost s = {_fmt_root(z)}, verified by an argument-principle count")
        return Stability(False, True, cnt, verified, (), how)
    if axis.size:
        return Stability(None, False, cnt, verified, (
            f"a root on the imaginary axis (s = {_fmt_root(axis[0])}, within a relative "
            f"{AXIS_RTOL:g}): marginal",))
    if cnt == 0:
        return Stability(True, True, 0, verified, (), "argument-principle count 0 in Re s >= 0, "
                         f"|s| <= {R0:.4g} (every such root lies there)")
    if cnt is not None:
        return Stability(None, False, cnt, verified, (
            f"the count finds {cnt} root(s) with Re s >= 0, none of which was located and "
            "verified",))
    return Stability(None, False, None, verified, (
        note + ("; " if note else "") + "no right-half-plane root found; the small-gain test "
        f"does not apply ({sg.reason})",))


def exact_stability(engine: Engine) -> Stability:
    """Exact stability of the delay model: STABLE, UNSTABLE or NOT DECIDED (:class:`Stability`).

    First the delay-independent small-gain test (:func:`.certify.delay_independent`); then the
    count of roots in ``0 <= Re s <= sigma_max``, ``|Im s| <= R(0) + 1`` by the argument
    principle (:func:`.counting.count_in_box`), where :func:`.bounds.root_bound` proves that every
    root with ``Re s >= 0`` has ``|s| <= R(0)`` and :func:`.bounds.sigma_max` bounds ``Re s``
    (ODE-type and index-1 DDAE models); right-half-plane roots are located by collocation and
    Newton and each one verified by a count of its own.

    Examples
    --------
    >>> from selector.model import Engine
    >>> def scalar(a, b):       # x' = a x + b x(t - 1)
    ...     return Engine(name="x", variables=("x",), inputs=(), equations=("e",), D=[[1.0]],
    ...                   B=[[-a]], C=[[-b]], E=np.zeros((1, 0)), links=[("x", "d")],
    ...                   delays={"d": 1.0})
    >>> exact_stability(scalar(0.0, -1.0)).verdict       # s + e^{-s}: stable
    'STABLE'
    >>> st = exact_stability(scalar(0.5, -0.2))         # s - 0.5 + 0.2 e^{-s} = 0 at s = 0.36054
    >>> st.verdict, st.rhp_count, round(float(st.rhp_roots[0].real), 5)
    ('UNSTABLE', 1, 0.36054)
    >>> exact_stability(scalar(0.0, 0.0)).describe()     # s = 0: marginal
    'NOT DECIDED (a root on the imaginary axis (s = 0, within a relative 1e-08): marginal)'
    """
    return _decide(engine, np.zeros(0, complex))
