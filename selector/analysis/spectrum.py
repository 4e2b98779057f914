"""Spectrum of the approximated engine: physical and parasitic eigenvalues, matched and missed
roots, stability verdicts, the modes criterion.

One concept, the classified spectrum (:class:`SpectrumReport`): the eigenvalues, their
match to the exact roots and the verdicts drawn from both.

Every delay replaced by an approximant of order ``n`` adds ``n`` eigenvalues to the spectrum of
the ODE (descriptor) system; these *parasitic* eigenvalues (paper §2, after eq. 11) describe no
physical process and must be excluded from the stability analysis.  Eigenvalues are
``lambda = -delta f + j 2 pi f`` (paper §4); the band is ``0 <= f <= band * fmax``; real
eigenvalues have ``f = 0`` and no decrement.

The class is a measured statement (:func:`classify_exact`).  For an eigenvalue ``lambda`` and an
exact root ``r`` (a root of ``det M(s)``, ``M(s) = sD + B + C diag(e^{-s tau}) S``), with
``rho = max(|r|, 0.01 * 2 pi fmax)``:

* complex root (``Im r > 0``): frequency error ``e_f = |Im lambda - Im r| / rho`` (for a lightly
  damped mode this is ``|f_a - f_e| / f_e``) and decrement error
  ``e_d = |delta_a - delta_e| / max(|delta_e|, decrement_floor)`` (``inf`` for a real ``lambda``);
* real root: ``e_f = |lambda - r| / rho`` (relative distance), no decrement error.

The distance is ``d = max(e_f / frequency, e_d / decrement)`` with the tolerances of
:class:`MatchTolerance` (defaults: 20 % in frequency, 50 % in decrement, decrement floor 0.25);
``lambda`` *matches* ``r`` when ``d <= 1``.  The exact roots compared with are those of the box
(:func:`selector.analysis.roots.exact_roots`) plus the root that a converged robust Newton on the
exact ``det M`` reaches from each eigenvalue (:func:`selector.analysis.roots.newton_refine`; it
finds roots outside the box).  Pairs are taken in order of increasing ``d``: each eigenvalue
matches at most one root, a root of multiplicity ``m`` at most ``m`` eigenvalues.  Matched
eigenvalues are *physical*, the others *parasitic*; an exact root in the band without an
eigenvalue is *missed*.  Every eigenvalue carries the root it was compared with (its match, or
the nearest root) and both errors.

The paper's procedure is kept as the second opinion (:func:`track_parasitic`): the spectrum
without delays (``F = 1``), then the approximated delays introduced one at a time from the
smallest, each grown geometrically from ``tau/2^(steps-1)`` to ``tau``, eigenvalues of successive
spectra matched (Hungarian assignment on ``|l - m| / (1 + |l| + |m|)``); eigenvalues born with an
approximant are parasitic.  Disagreements are reported.

The modes criterion (``--modes-tol DF,DD``, :func:`modes_verdict`) asks that every exact mode in
the band with decrement ``<= max_decrement`` (default :data:`MODES_MAX_DECREMENT` = 3: the lightly
damped modes, which decide stability; a mode with ``delta = 3`` loses 95 % of its amplitude per
period) be matched by an eigenvalue within ``DF`` (relative) in frequency and ``DD`` (absolute)
in decrement, with the same stability verdict and a certified root count.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Mapping

import numpy as np
import scipy.linalg

from ..files import json_number, json_text, write_text
from ..linalg import finite_eigenvalues
from ..model import Engine
from ..spec import MODES_MAX_DECREMENT
from .frequency import resolve_links
from .roots import NOT_DECIDED, STABLE, UNSTABLE, RootSet, exact_roots, newton_refine
from .roots.certify import on_axis
from .system import assemble

__all__ = ["SpectrumReport", "MatchTolerance", "Matching", "analyze_spectrum", "mode_errors", "finite_eigenvalues", "approximated_eigenvalues",
           "track_parasitic", "classify_exact", "MODES_MAX_DECREMENT", "verdict_word",
           "approximated_stability"]



def _spectrum(engine: Engine, selection: Mapping) -> np.ndarray:
    sys = assemble(engine, selection)
    return finite_eigenvalues(sys.E, sys.A)


def _delay_of(key) -> str:
    return key.delay if isinstance(key, tuple) else key


def _is_none(value) -> bool:
    name = getattr(value, "name", value)
    return isinstance(name, str) and name.strip().lower() == "none"


def track_parasitic(engine: Engine, selection: Mapping, steps: int = 6):
    """The paper's procedure: introduce the approximated delays one at a time, smallest first.

    Parameters
    ----------
    engine : Engine
    selection : mapping
        Delay name or Link -> approximant (see :func:`selector.system.assemble`).
    steps : int
        Each delay grows over ``tau * 2^-k``, ``k = steps-1 .. 0``, spectra matched step by step.

    Returns
    -------
    eigenvalues : ndarray of complex
        The final spectrum (all finite eigenvalues, both half-planes).
    born : list of str or None
        ``None`` for eigenvalues continued from the delay-free spectrum, else the delay whose
        approximant created it.
    order : list of str
        The delays in the order they were introduced.
    """
    resolve_links(engine, selection)           # unknown delay / link / approximant -> InputError
    full = {k: v for k, v in selection.items()}
    delays = sorted({_delay_of(k) for k, v in full.items() if not _is_none(v)},
                    key=lambda d: (engine.delays[d], d))
    # delays of the engine absent from the map are an error for assemble: keep that contract
    base = {k: ("none" if _delay_of(k) in delays else v) for k, v in full.items()}
    lam = _spectrum(engine, base)
    born: list[str | None] = [None] * lam.size
    introduced: list[str] = []
    for d in delays:
        for k in range(steps - 1, -1, -1):
            taus = {d: engine.delays[d] * 2.0 ** -k}
            eng = engine.with_delays(**taus)
            sel = {key: (v if _delay_of(key) in introduced or _delay_of(key) == d else "none")
                   for key, v in full.items()}
            new = _spectrum(eng, sel)
            lam, born = _match(lam, born, new, d)
        introduced.append(d)
    return lam, born, introduced


def _match(old, born_old, new, delay):
    """Carry labels from ``old`` to ``new`` (Hungarian on scaled distance); unmatched are born."""
    born = [delay] * new.size
    if old.size and new.size:
        from scipy.optimize import linear_sum_assignment    # lazy: scipy.optimize only here
        cost = np.abs(old[:, None] - new[None, :]) / (1 + np.abs(old[:, None]) + np.abs(new[None, :]))
        r, c = linear_sum_assignment(cost)
        for i, j in zip(r, c):
            born[j] = born_old[i]
    return new, born


def approximated_eigenvalues(engine: Engine, selection: Mapping) -> np.ndarray:
    """All finite eigenvalues of the engine with its delays replaced by ``selection``.

    Examples
    --------
    >>> from selector.model import Engine
    >>> e = Engine(name="x", variables=("x",), inputs=(), equations=("e",), D=[[1.0]],
    ...            B=[[1.0]], C=[[0.0]], E=np.zeros((1, 0)), links=[("x", "d")], delays={"d": 1.0})
    >>> np.sort_complex(approximated_eigenvalues(e, {"d": "P1,1"})).real.round(6).tolist()
    [-2.0, -1.0]
    """
    resolve_links(engine, selection)
    return _spectrum(engine, selection)


# --------------------------------------------------------------------------------------------
# The exact test: distance to the exact roots
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class MatchTolerance:
    """When an eigenvalue is the image of an exact root (module docstring).

    The defaults decide identity ("this eigenvalue is that mode"), not accuracy, which the
    errors reported with every match and the ``--modes-tol`` criterion judge: 20 % in frequency,
    50 % in decrement.  A mode approximated at five times its decrement (0.48 for 0.098, the
    staged-combustion engine's 64.5 Hz root) or at 42 % of its frequency (3.50 Hz for 8.36 Hz)
    is not a match; the staged engine's turbopump-gas-generator mode (15.57 Hz, 1.25) is matched
    by the paper's final set (14.59 Hz, 1.64: -6 %, +31 %).

    Attributes
    ----------
    frequency : float
        Largest ``e_f``: ``|Im lambda - Im r| / |r|`` (complex root) or ``|lambda - r| / |r|``
        (real root).
    decrement : float
        Largest ``e_d = |delta_a - delta_e| / max(|delta_e|, decrement_floor)`` (complex roots).
    decrement_floor : float
        Decrements below it are compared absolutely (a marginal mode's ``delta_e ~ 0`` would
        otherwise demand an exact decrement).

    Examples
    --------
    >>> MatchTolerance().frequency, MatchTolerance().decrement
    (0.2, 0.5)
    """

    frequency: float = 0.2
    decrement: float = 0.5
    decrement_floor: float = 0.25

    def __post_init__(self):
        for k in ("frequency", "decrement", "decrement_floor"):
            v = getattr(self, k)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"MatchTolerance.{k} must be a positive number, got {v!r}")

    def describe(self) -> str:
        """``"frequency within 20 %, decrement within 50 %, absolute below 0.25"``."""
        return (f"frequency within {100 * self.frequency:g} %, decrement within "
                f"{100 * self.decrement:g} %, absolute below {self.decrement_floor:g}")


def _decrement(z) -> np.ndarray:
    """``delta = -Re z / f``, ``f = Im z / 2 pi``; ``inf`` when ``Im z <= 0``."""
    z = np.asarray(z, dtype=complex)
    f = z.imag / (2 * np.pi)
    with np.errstate(all="ignore"):
        return np.where(f > 0, -z.real / np.where(f > 0, f, 1.0), np.inf)


def mode_errors(eigenvalues, roots, fmax: float, tolerance: MatchTolerance = MatchTolerance()):
    """Frequency and decrement errors of eigenvalues against roots, and the distance.

    Broadcasts ``eigenvalues`` against ``roots`` (both with ``Im >= 0``).

    Returns
    -------
    e_f, e_d, distance : ndarray
        ``e_d`` is NaN for real roots; ``distance = max(e_f / tol_f, e_d / tol_d) <= 1`` is a match.

    Examples
    --------
    >>> r = -0.098 * 64.5 + 2j * np.pi * 64.5             # a lightly damped 64.5 Hz root
    >>> lam = -0.48 * 64.5 + 2j * np.pi * 64.5            # same frequency, 5 times the decrement
    >>> e_f, e_d, d = mode_errors(lam, r, 50.0)
    >>> float(e_f), round(float(e_d), 2), bool(d <= 1)
    (0.0, 1.53, False)
    """
    lam = np.asarray(eigenvalues, dtype=complex)
    r = np.asarray(roots, dtype=complex)
    lam, r = np.broadcast_arrays(lam, r)
    rho = np.maximum(np.abs(r), 0.01 * 2 * np.pi * fmax)
    real = r.imag == 0
    with np.errstate(all="ignore"):
        e_f = np.where(real, np.abs(lam - r), np.abs(lam.imag - r.imag)) / rho
        dr = _decrement(r)
        e_d = np.abs(_decrement(lam) - dr) / np.maximum(np.abs(dr), tolerance.decrement_floor)
    e_d = np.where(real, np.nan, np.where(np.isnan(e_d), np.inf, e_d))
    dist = np.maximum(e_f / tolerance.frequency, np.where(real, 0.0, e_d / tolerance.decrement))
    return e_f, e_d, dist


@dataclass(frozen=True, eq=False)
class Matching:
    """Eigenvalues paired with exact roots (:func:`classify_exact`).

    Attributes
    ----------
    roots : ndarray of complex
        The exact roots compared with (``Im >= 0``): the box's roots first, in their order, then
        roots Newton found outside it.
    multiplicities : ndarray of int
    physical : ndarray of bool
        Per eigenvalue.
    compared : ndarray of int
        Per eigenvalue, index into ``roots`` of its match (physical) or of the root nearest to
        it in the s-plane (parasitic); -1 when no root is known.
    f_error, decrement_error, distance : ndarray of float
        Per eigenvalue, against ``roots[compared]`` (:func:`mode_errors`; NaN without a root).
    newton_root : ndarray of complex
        Per eigenvalue, the root Newton converged to from it (NaN when it did not).
    matched_by : tuple of tuple of int
        Per root, the eigenvalues matched to it.
    """

    roots: np.ndarray
    multiplicities: np.ndarray
    physical: np.ndarray
    compared: np.ndarray
    f_error: np.ndarray
    decrement_error: np.ndarray
    distance: np.ndarray
    newton_root: np.ndarray
    matched_by: tuple


def _fold(z):
    z = np.asarray(z, dtype=complex)
    z = np.where(z.imag < 0, z.conj(), z)
    return np.where(np.abs(z.imag) <= 1e-9 * np.maximum(1.0, np.abs(z)), z.real + 0j, z)


def classify_exact(engine: Engine, eigenvalues, fmax: float, roots: RootSet | None = None, *,
                   tolerance: MatchTolerance = MatchTolerance(), tol: float = 1e-9) -> Matching:
    """The exact test: pair each eigenvalue with an exact root within ``tolerance``.

    Newton on the exact ``det M`` from each eigenvalue adds the root it reaches to the box's
    roots; pairs with distance ``<= 1`` (:func:`mode_errors`) are taken nearest first, one root
    per eigenvalue, ``m`` eigenvalues per root of multiplicity ``m``.

    Parameters
    ----------
    engine : Engine
    eigenvalues : array_like of complex
        With ``Im >= 0``.
    fmax : float
        Band top (Hz); sets the scale floor ``0.01 * 2 pi fmax`` of the relative errors.
    roots : RootSet, optional
        Exact roots of a box; without it, only the roots Newton reaches.
    tolerance : MatchTolerance
    tol : float
        Backward error for Newton's convergence.

    Returns
    -------
    Matching

    Examples
    --------
    >>> from selector.model import Engine
    >>> e = Engine(name="x", variables=("x",), inputs=(), equations=("e",), D=[[1.0]],
    ...            B=[[0.0]], C=[[1.0]], E=np.zeros((1, 0)), links=[("x", "d")], delays={"d": 1.0})
    >>> lam = approximated_eigenvalues(e, {"d": "P2,2"})
    >>> lam = lam[lam.imag >= 0]
    >>> m = classify_exact(e, lam, 1.0)
    >>> int(m.physical.sum()), complex(np.round(m.roots[m.compared[m.physical]][0], 4))
    (1, (-0.3181+1.3372j))
    """
    lam = np.asarray(eigenvalues, dtype=complex).ravel()
    base = np.zeros(0, complex) if roots is None else np.asarray(roots.roots, dtype=complex)
    mult = np.zeros(0, int) if roots is None else np.asarray(roots.multiplicities, dtype=int)
    newton = np.full(lam.shape, np.nan + 0j)
    if lam.size:
        r, ok, _ = newton_refine(engine, lam, tol=tol)
        newton = np.where(ok, _fold(r), np.nan)
    extra = []
    for z in newton[np.isfinite(newton)]:
        known = np.r_[base, np.array(extra, dtype=complex)]
        if not known.size or np.min(np.abs(known - z)) > 1e-6 * max(1.0, abs(z)):
            extra.append(z)
    allr = np.r_[base, np.array(extra, dtype=complex)]
    allm = np.r_[mult, np.ones(len(extra), int)]
    nl, nr = lam.size, allr.size
    physical = np.zeros(nl, bool)
    compared = np.full(nl, -1)
    ef = np.full(nl, np.nan)
    ed = np.full(nl, np.nan)
    dist = np.full(nl, np.nan)
    matched_by: list[list[int]] = [[] for _ in range(nr)]
    if nl and nr:
        EF, ED, DD = mode_errors(lam[:, None], allr[None, :], fmax, tolerance)
        cap = allm.copy()
        order = np.argsort(DD, axis=None, kind="stable")
        for flat in order:
            i, k = divmod(int(flat), nr)
            if DD[i, k] > 1.0:
                break
            if physical[i] or cap[k] == 0:
                continue
            physical[i], compared[i] = True, k
            cap[k] -= 1
            matched_by[k].append(i)
        # a parasitic eigenvalue is compared with the root nearest in the s-plane
        near = np.argmin(np.abs(lam[:, None] - allr[None, :]), axis=1)
        compared = np.where(physical, compared, near)
        rows = np.arange(nl)
        ef, ed, dist = EF[rows, compared], ED[rows, compared], DD[rows, compared]
    return Matching(allr, allm, physical, compared, ef, ed, dist, newton,
                    tuple(tuple(m) for m in matched_by))


# --------------------------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class SpectrumReport:
    """Spectrum of the approximated system against the exact roots, with verdicts.

    Attributes
    ----------
    engine : str
    selection : dict
        Delay (or link label) -> approximant name.
    fmax, band : float
        The band is ``0 <= f <= band * fmax`` (Hz).
    exact : RootSet
        Exact roots (:func:`selector.analysis.roots.exact_roots`).
    eigenvalues : ndarray of complex
        Finite eigenvalues of the approximated system with ``Im >= 0`` (all, not only the band).
    classes : tuple of str
        ``"physical"`` / ``"parasitic"`` by the exact test (:func:`classify_exact`).
    tracking : tuple of str
        The same by the paper's tracking procedure (a copy of ``classes`` when not run).
    born_with : tuple of (str or None)
        The delay whose approximant created the eigenvalue (tracking), or ``None``.
    error : ndarray of float
        ``|lambda - r|`` to the matched root of a physical eigenvalue (NaN for parasitic).
    matched_root : ndarray of complex
        The exact root a physical eigenvalue matches (NaN for parasitic).
    nearest : ndarray of int
        For each exact root (``exact.roots``), index into ``eigenvalues`` of its (nearest)
        matched eigenvalue, or -1 (missed).
    stable_exact, stable_approximated : bool or None
        Exact stability (:class:`~selector.analysis.roots.Stability`: True STABLE, False
        UNSTABLE, None NOT DECIDED); approximated stability with the parasitic eigenvalues
        excluded (None: a physical eigenvalue within ``AXIS_RTOL`` of the imaginary axis).
    warnings : tuple of str
    compared_root : ndarray of complex
        Per eigenvalue, the root it was compared with: its match, or the nearest root (NaN when
        no root is known).
    f_error, decrement_error, distance : ndarray of float
        Per eigenvalue, against ``compared_root`` (:func:`mode_errors`).
    tolerance : MatchTolerance
    tracked : bool
        The tracking procedure was run.
    """

    engine: str
    selection: dict
    fmax: float
    band: float
    exact: RootSet
    eigenvalues: np.ndarray
    classes: tuple[str, ...]
    tracking: tuple[str, ...]
    born_with: tuple
    error: np.ndarray
    matched_root: np.ndarray
    nearest: np.ndarray
    stable_exact: bool | None
    stable_approximated: bool | None
    warnings: tuple[str, ...] = field(default=())
    compared_root: np.ndarray = field(default_factory=lambda: np.zeros(0, complex))
    f_error: np.ndarray = field(default_factory=lambda: np.zeros(0))
    decrement_error: np.ndarray = field(default_factory=lambda: np.zeros(0))
    distance: np.ndarray = field(default_factory=lambda: np.zeros(0))
    tolerance: MatchTolerance = field(default_factory=MatchTolerance)
    tracked: bool = True

    @property
    def exact_verdict(self) -> str:
        """The exact model's verdict with its evidence (:meth:`Stability.describe`)."""
        st = self.exact.stability
        if st is not None:
            return st.describe()
        return verdict_word(self.stable_exact)

    @property
    def approximated_verdict(self) -> str:
        """``"STABLE"``, ``"UNSTABLE"`` (a physical eigenvalue with Re > 0) or ``"NOT DECIDED"``
        (one on the imaginary axis), parasitic eigenvalues excluded."""
        return verdict_word(self.stable_approximated)

    @property
    def omega_band(self) -> float:
        """Top of the band, rad/s: ``2 pi band fmax``."""
        return 2 * np.pi * self.band * self.fmax

    @property
    def in_band(self) -> np.ndarray:
        """Mask of the approximated eigenvalues with ``Im <= 2 pi band fmax``."""
        return self.eigenvalues.imag <= self.omega_band * (1 + 1e-12)

    @property
    def disagreements(self) -> np.ndarray:
        """Indices of eigenvalues the two classifications disagree on."""
        if not self.tracked:
            return np.zeros(0, int)
        return np.flatnonzero(np.array(self.classes) != np.array(self.tracking))

    @property
    def parasitic_rhp(self) -> np.ndarray:
        """Parasitic eigenvalues with ``Re >= 0`` (they corrupt a time-domain simulation)."""
        par = np.array(self.classes) == "parasitic"
        return self.eigenvalues[par & (self.eigenvalues.real >= 0)]

    @property
    def neutral(self) -> bool:
        """The exact model is of neutral type (see :func:`selector.analysis.roots.neutral_check`)."""
        return bool(self.exact.neutral.neutral)

    @property
    def matched(self) -> np.ndarray:
        """Per exact root: an eigenvalue matches it."""
        return np.asarray(self.nearest) >= 0

    @property
    def missed(self) -> np.ndarray:
        """The exact roots in the band without a matching eigenvalue."""
        ex = self.exact
        return ex.roots[ex.in_band & ~self.matched]

    def root_errors(self) -> tuple[np.ndarray, np.ndarray]:
        """Per exact root, ``(e_f, e_d)`` of its matched eigenvalue (NaN when missed)."""
        ex = self.exact
        ef = np.full(ex.roots.size, np.nan)
        ed = np.full(ex.roots.size, np.nan)
        for k, i in enumerate(self.nearest):
            if i >= 0:
                ef[k], ed[k] = self.f_error[i], self.decrement_error[i]
        return ef, ed

    @property
    def headline(self) -> str:
        """``"6 of 9 in-band exact roots matched (tolerance); missed: <f and decrement of each>"``."""
        ex = self.exact
        band = ex.in_band
        n_in, n_ok = int(band.sum()), int((band & self.matched).sum())
        if n_in == 0:
            return (f"no exact root in the band 0..{self.band * self.fmax:g} Hz (box "
                    f"Re s >= {ex.box[0]:.4g}, certified count "
                    f"{'not settled' if ex.certified_count is None else ex.certified_count})")
        text = f"{n_ok} of {n_in} in-band exact roots matched ({self.tolerance.describe()})"
        miss = self.missed
        if miss.size:
            text += "; missed: " + describe_roots(miss)
        return text

    def to_dict(self) -> dict:
        """The ``"spectrum"`` block of the JSON output (band only).

        ``exact[*]``: ``re, im, f_hz, decrement, multiplicity, matched, eigenvalue`` (the matching
        one, or null), ``f_error, decrement_error``; ``approximated[*]``: ``re, im, f_hz,
        decrement, class, error`` (``|lambda - r|`` when physical), ``root`` (the root compared
        with), ``f_error, decrement_error, tracking``; and the counts, headline, tolerance, box
        and warnings.
        """
        ex = self.exact
        ef, ed = self.root_errors()
        exact = []
        for k in np.flatnonzero(ex.in_band):
            i = int(self.nearest[k])
            exact.append(dict(_mode(ex.roots[k]), multiplicity=int(ex.multiplicities[k]),
                              matched=bool(i >= 0),
                              eigenvalue=None if i < 0 else _mode(self.eigenvalues[i]),
                              f_error=json_number(ef[k]), decrement_error=json_number(ed[k])))
        approx = []
        for i, z in enumerate(self.eigenvalues):
            if not self.in_band[i]:
                continue
            r = self.compared_root[i] if self.compared_root.size else np.nan
            approx.append(dict(_mode(z), **{
                "class": self.classes[i], "error": json_number(self.error[i]),
                "root": _mode(r) if np.isfinite(r) else None,
                "f_error": json_number(self.f_error[i]) if self.f_error.size else None,
                "decrement_error": (json_number(self.decrement_error[i])
                                    if self.decrement_error.size else None),
                "tracking": self.tracking[i] if self.tracked else None}))
        s0, s1, w = ex.box
        return {"exact": exact,
                "certified_count": None if ex.certified_count is None else int(ex.certified_count),
                "count_matches": bool(ex.count_matches),
                "approximated": approx,
                "stable_exact": self.stable_exact,
                "stable_approximated": self.stable_approximated,
                "exact_verdict": (self.exact.stability.to_dict()
                                  if self.exact.stability is not None else
                                  {"verdict": verdict_word(self.stable_exact).lower()}),
                "approximated_verdict": verdict_word(self.stable_approximated).lower(),
                "neutral": self.neutral,
                "matched": int((ex.in_band & self.matched).sum()),
                "in_band_roots": int(ex.in_band.sum()),
                "headline": self.headline,
                "tolerance": {"frequency": self.tolerance.frequency,
                              "decrement": self.tolerance.decrement,
                              "decrement_floor": self.tolerance.decrement_floor},
                "box": {"sigma_min": float(s0), "sigma_max": float(s1), "omega_top": float(w)},
                "warnings": list(self.warnings)}

    def to_json(self, path: str | Path | None = None) -> str:
        """JSON text of :meth:`to_dict`; also written to ``path`` when given."""
        text = json_text(self.to_dict())
        if path is not None:
            write_text(path, text + "\n")
        return text


def verdict_word(stable: bool | None) -> str:
    """``True`` -> ``"STABLE"``, ``False`` -> ``"UNSTABLE"``, ``None`` -> ``"NOT DECIDED"``.

    Examples
    --------
    >>> [verdict_word(v) for v in (True, False, None)]
    ['STABLE', 'UNSTABLE', 'NOT DECIDED']
    """
    return NOT_DECIDED if stable is None else STABLE if stable else UNSTABLE


def approximated_stability(eigenvalues) -> bool | None:
    """Stability of a finite spectrum: False with an eigenvalue clearly in ``Re > 0``, None with
    one within :data:`~selector.analysis.roots.certify.AXIS_RTOL` of the imaginary axis (not
    decided), else True.

    Examples
    --------
    >>> approximated_stability([-1 + 2j, -0.1]), approximated_stability([1e-14 + 1j])
    (True, None)
    """
    lam = np.asarray(eigenvalues, dtype=complex)
    axis = on_axis(lam)
    if np.any((lam.real > 0) & ~axis):
        return False
    return None if axis.any() else True


def describe_root(z: complex) -> str:
    """``"8.36 Hz decrement 7.46"`` or ``"real -204.4 1/s"``.

    Examples
    --------
    >>> describe_root(-62.393 + 52.5296j), describe_root(-204.35 + 0j)
    ('8.36 Hz decrement 7.46', 'real -204.3 1/s')
    """
    if z.imag > 0:
        f = z.imag / (2 * np.pi)
        return f"{f:.4g} Hz decrement {-z.real / f:.3g}"
    return f"real {z.real:.4g} 1/s"


def describe_roots(roots, limit: int = 8) -> str:
    """Up to ``limit`` roots by :func:`describe_root`, the least damped first (they decide
    stability), then ``"and N more"``; a short list keeps its order.

    Examples
    --------
    >>> describe_roots([-204.35 + 0j, -62.393 + 52.5296j])
    'real -204.3 1/s, 8.36 Hz decrement 7.46'
    """
    z = np.asarray(roots, dtype=complex)
    if z.size <= limit:
        return ", ".join(describe_root(r) for r in z)
    with np.errstate(all="ignore"):
        order = np.argsort(np.where(z.imag > 0, _decrement(z), np.inf), kind="stable")
    shown = ", ".join(describe_root(r) for r in z[order[:limit]])
    return f"{shown} and {z.size - limit} more (least damped first)"


def _mode(z: complex) -> dict:
    f = z.imag / (2 * np.pi)
    return {"re": float(z.real), "im": float(z.imag), "f_hz": float(f),
            "decrement": float(-z.real / f) if f > 0 else None}


# --------------------------------------------------------------------------------------------
def analyze_spectrum(engine: Engine, selection: Mapping, fmax: float, *, band: float = 1.0,
                     sigma_min: float | None = None, tolerance: MatchTolerance = MatchTolerance(),
                     steps: int = 6, roots: RootSet | None = None,
                     tracking: bool = True) -> SpectrumReport:
    """Spectrum of ``engine`` with the delays approximated by ``selection``, against the exact roots.

    Parameters
    ----------
    engine : Engine
    selection : mapping
        Delay name or Link -> approximant name or object (every link covered; ``"none"`` drops).
    fmax : float
        Band top, Hz.
    band : float
        Band widening factor (``--band``).
    sigma_min : float, optional
        Left edge of the exact-root box (see :func:`selector.analysis.roots.exact_roots`).
    tolerance : MatchTolerance
        When an eigenvalue matches an exact root (module docstring).
    steps : int
        Growth steps per delay of the tracking procedure.
    roots : RootSet, optional
        Precomputed exact roots of ``engine`` (reused across selections).
    tracking : bool
        Also run the paper's tracking procedure (the second opinion; 6 spectra per delay).

    Returns
    -------
    SpectrumReport

    Examples
    --------
    >>> from selector.model import Engine
    >>> e = Engine(name="x", variables=("x",), inputs=(), equations=("e",), D=[[1.0]],
    ...            B=[[0.0]], C=[[1.0]], E=np.zeros((1, 0)), links=[("x", "d")], delays={"d": 1.0})
    >>> rep = analyze_spectrum(e, {"d": "P4,4"}, 1.0)
    >>> rep.headline.split(" (")[0]
    '1 of 1 in-band exact roots matched'
    """
    warnings: list[str] = []
    if roots is None:
        roots = exact_roots(engine, fmax, sigma_min=sigma_min, band=band)
    warnings.extend(roots.warnings)
    if tracking:
        lam_all, born_all, _ = track_parasitic(engine, selection, steps=steps)
    else:
        lam_all = approximated_eigenvalues(engine, selection)
        born_all = [None] * lam_all.size
    up = lam_all.imag >= 0
    lam = lam_all[up]
    born = [b for b, u in zip(born_all, up) if u]
    # a real eigenvalue that splits into a complex pair passes its label to one member only:
    # a pair is continued (physical) when either member is
    low = np.flatnonzero(lam_all.imag < 0)
    if tracking and low.size:
        for i, z in enumerate(lam):
            if z.imag > 0 and born[i] is not None:
                j = low[np.argmin(np.abs(lam_all[low] - z.conjugate()))]
                if born_all[j] is None:
                    born[i] = None
    order = np.lexsort((lam.real, lam.imag))
    lam = lam[order]
    born = tuple(born[i] for i in order)

    mt = classify_exact(engine, lam, fmax, roots, tolerance=tolerance)
    phys = mt.physical
    classes = tuple("physical" if p else "parasitic" for p in phys)
    track = (tuple("physical" if b is None else "parasitic" for b in born) if tracking
             else classes)
    compared = np.where(mt.compared >= 0, mt.roots[np.maximum(mt.compared, 0)]
                        if mt.roots.size else np.nan, np.nan)
    matched = np.where(phys, compared, np.nan)
    error = np.where(phys, np.abs(lam - matched), np.nan)
    # the box's roots come first in mt.roots: their matches, nearest eigenvalue first
    nearest = np.full(roots.roots.size, -1, dtype=int)
    for k in range(roots.roots.size):
        by = mt.matched_by[k]
        if by:
            nearest[k] = min(by, key=lambda i: mt.distance[i])

    stable_approx = approximated_stability(lam[phys])
    prhp = lam[(~phys) & (lam.real >= 0)]
    if prhp.size:
        warnings.append("parasitic eigenvalue(s) in the right half-plane ("
                        + ", ".join(f"{z:.4g}" for z in prhp)
                        + "): a time-domain simulation of the ODE system is corrupted (paper §3)")
    miss = roots.roots[roots.in_band & (nearest < 0)]
    if miss.size:
        warnings.append(f"{miss.size} exact root(s) in the band have no matching eigenvalue "
                        "(missed): " + describe_roots(miss))
    if tracking:
        dis = np.flatnonzero(np.array(classes) != np.array(track))
        if dis.size:
            warnings.append(f"{dis.size} eigenvalue(s) classified differently by tracking and "
                            "by the exact test")
    sel_names = {(f"{k.variable}(t - {k.delay})" if isinstance(k, tuple) else str(k)):
                 getattr(v, "name", str(v)) for k, v in selection.items()}
    return SpectrumReport(engine=engine.name, selection=sel_names, fmax=float(fmax),
                          band=float(band), exact=roots, eigenvalues=lam, classes=classes,
                          tracking=track, born_with=born, error=error, matched_root=matched,
                          nearest=nearest, stable_exact=roots.stable,
                          stable_approximated=stable_approx, warnings=tuple(warnings),
                          compared_root=compared, f_error=mt.f_error,
                          decrement_error=mt.decrement_error, distance=mt.distance,
                          tolerance=tolerance, tracked=bool(tracking))
