"""Spectrum of the approximated engine: physical and parasitic eigenvalues, stability verdicts.

Every delay replaced by an approximant of order ``n`` adds ``n`` eigenvalues to the spectrum of
the ODE (descriptor) system; these *parasitic* eigenvalues (paper §2, after eq. 11) describe no
physical process and must be excluded from the stability analysis.  Two classifications are
made and compared:

1. *Tracking* (the paper's procedure): the spectrum without delays (``F = 1``), then the
   approximated delays introduced one at a time from the smallest; each delay is grown
   geometrically from ``tau/2^(steps-1)`` to ``tau`` and the eigenvalues of successive spectra are
   matched (Hungarian assignment on the scaled distance ``|l - m| / (1 + |l| + |m|)``).
   Eigenvalues born with an approximant are parasitic.
2. *Exact test*: Newton refinement on the exact ``M(s) = sD + B + C diag(e^{-s tau}) S``
   (:func:`selector.roots.newton_refine`) from each eigenvalue.  It is physical when Newton
   converges to a true root within ``rtol * max(|root|, 0.01 * 2 pi fmax)`` and no closer
   eigenvalue claims that root (a root of multiplicity ``m`` accepts ``m``); the distance is the
   eigenvalue's error.

The exact test is the reported class (``"class"`` in the JSON); the tracking class and the
disagreements are kept in the report.  Eigenvalues are ``lambda = -delta f + j 2 pi f`` (paper
§4); the band is ``0 <= f <= band * fmax``; real eigenvalues have ``f = 0`` and no decrement.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Mapping

import numpy as np
import scipy.linalg
from scipy.optimize import linear_sum_assignment

from ..files import json_number, write_text
from ..model import Engine
from .frequency import resolve_links
from .roots import RootSet, exact_roots, newton_refine
from .system import assemble

__all__ = ["SpectrumReport", "analyze_spectrum", "modes_match",
           "finite_eigenvalues", "track_parasitic", "classify_exact"]


def finite_eigenvalues(E: np.ndarray, A: np.ndarray) -> np.ndarray:
    """Finite eigenvalues of ``E x' = A x`` (generalized problem ``A v = lambda E v``).

    ``E`` and ``A`` are scaled to unit norm first; an eigenvalue is infinite when
    ``|beta| <= 1e-10 |alpha|`` in the scaled pencil.
    """
    nE, nA = np.linalg.norm(E), np.linalg.norm(A)
    if A.size == 0:
        return np.zeros(0, complex)
    if nE == 0:
        return np.zeros(0, complex)
    nA = nA or 1.0
    alpha, beta = scipy.linalg.eigvals(A / nA, E / nE, homogeneous_eigvals=True)
    keep = np.abs(beta) > 1e-10 * np.abs(alpha)
    lam = alpha[keep] / beta[keep] * (nA / nE)
    # clean the conjugate symmetry of a real pencil
    return np.where(np.abs(lam.imag) <= 1e-12 * np.maximum(1.0, np.abs(lam)), lam.real + 0j, lam)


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
        cost = np.abs(old[:, None] - new[None, :]) / (1 + np.abs(old[:, None]) + np.abs(new[None, :]))
        r, c = linear_sum_assignment(cost)
        for i, j in zip(r, c):
            born[j] = born_old[i]
    return new, born


def classify_exact(engine: Engine, eigenvalues, fmax: float, rtol: float = 0.2,
                   roots: RootSet | None = None, tol: float = 1e-9):
    """The exact test: Newton on ``det M`` from each eigenvalue.

    Returns
    -------
    physical : ndarray of bool
    root : ndarray of complex
        The root Newton converged to (NaN when it did not).
    error : ndarray of float
        ``|eigenvalue - root|`` (NaN when not converged).
    """
    lam = np.asarray(eigenvalues, dtype=complex)
    if lam.size == 0:
        return np.zeros(0, bool), np.zeros(0, complex), np.zeros(0)
    r, ok, _ = newton_refine(engine, lam, tol=tol)
    r = np.where(ok, r, np.nan)
    r = np.where(np.abs(r.imag) <= 1e-9 * np.maximum(1.0, np.abs(r)), r.real + 0j, r)
    # fold conjugates consistently with the eigenvalue's half-plane
    r = np.where((lam.imag >= 0) != (r.imag >= 0), r.conj(), r)
    err = np.abs(lam - r)
    near = ok & (err <= rtol * np.maximum(np.abs(r), 0.01 * 2 * np.pi * fmax))
    phys = near.copy()
    # one eigenvalue per root (m for a root of multiplicity m): the closest ones win
    ref, mult = (roots.roots, roots.multiplicities) if roots is not None else (np.zeros(0), [])
    idx = np.flatnonzero(near)
    groups: dict[int, list[int]] = {}
    keys = []
    for i in idx:
        for g, z in enumerate(keys):
            if abs(r[i] - z) <= 1e-6 * max(1.0, abs(z)):
                groups[g].append(i)
                break
        else:
            keys.append(r[i])
            groups[len(keys) - 1] = [i]
    for g, members in groups.items():
        z = keys[g]
        m = 1
        if len(ref):
            d = np.abs(ref - (z.conj() if z.imag < 0 else z))
            if d.min() <= 1e-6 * max(1.0, abs(z)):
                m = int(mult[np.argmin(d)])
        members = sorted(members, key=lambda i: err[i])
        for i in members[m:]:
            phys[i] = False
    return phys, r, err


# --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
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
        Exact roots (:func:`selector.roots.exact_roots`).
    eigenvalues : ndarray of complex
        Finite eigenvalues of the approximated system with ``Im >= 0`` (all, not only the band).
    classes : tuple of str
        ``"physical"`` / ``"parasitic"`` by the exact test.
    tracking : tuple of str
        The same by the paper's tracking procedure.
    born_with : tuple of (str or None)
        The delay whose approximant created the eigenvalue (tracking), or ``None``.
    error : ndarray of float
        Distance to the exact root of a physical eigenvalue (NaN for parasitic).
    matched_root : ndarray of complex
        The exact root reached by Newton (NaN if none).
    nearest : ndarray of int
        For each exact root (``exact.roots``), index into ``eigenvalues`` of its physical
        eigenvalue, or -1 (missed).
    stable_exact, stable_approximated : bool
        Exact stability; approximated stability with the parasitic eigenvalues excluded.
    warnings : tuple of str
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
    stable_exact: bool
    stable_approximated: bool
    warnings: tuple[str, ...] = field(default=())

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
        return np.flatnonzero(np.array(self.classes) != np.array(self.tracking))

    @property
    def parasitic_rhp(self) -> np.ndarray:
        """Parasitic eigenvalues with ``Re >= 0`` (they corrupt a time-domain simulation)."""
        par = np.array(self.classes) == "parasitic"
        return self.eigenvalues[par & (self.eigenvalues.real >= 0)]

    @property
    def neutral(self) -> bool:
        """The exact model is of neutral type (see :func:`selector.roots.neutral_check`)."""
        return bool(self.exact.neutral.neutral)

    def to_dict(self) -> dict:
        """The ``"spectrum"`` block of issue 5 (band only)."""
        ex = self.exact
        exact = [dict(_mode(z), multiplicity=int(m))
                 for z, m in zip(ex.roots[ex.in_band], ex.multiplicities[ex.in_band])]
        approx = [dict(_mode(z), **{"class": self.classes[i], "error": json_number(self.error[i])})
                  for i, z in enumerate(self.eigenvalues) if self.in_band[i]]
        return {"exact": exact,
                "certified_count": None if ex.certified_count is None else int(ex.certified_count),
                "count_matches": bool(ex.count_matches),
                "approximated": approx,
                "stable_exact": bool(self.stable_exact),
                "stable_approximated": bool(self.stable_approximated),
                "neutral": self.neutral}

    def to_json(self, path: str | Path | None = None) -> str:
        """JSON text of :meth:`to_dict`; also written to ``path`` when given."""
        text = json.dumps(self.to_dict(), indent=2)
        if path is not None:
            write_text(path, text + "\n")
        return text


def _mode(z: complex) -> dict:
    f = z.imag / (2 * np.pi)
    return {"re": float(z.real), "im": float(z.imag), "f_hz": float(f),
            "decrement": float(-z.real / f) if f > 0 else None}


# --------------------------------------------------------------------------------------------
def analyze_spectrum(engine: Engine, selection: Mapping, fmax: float, *, band: float = 1.0,
                     sigma_min: float | None = None, rtol: float = 0.2, steps: int = 6,
                     roots: RootSet | None = None) -> SpectrumReport:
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
        Left edge of the exact-root box (see :func:`selector.roots.exact_roots`).
    rtol : float
        Relative distance within which an eigenvalue counts as converging to a root "close by".
    steps : int
        Growth steps per delay of the tracking procedure.
    roots : RootSet, optional
        Precomputed exact roots of ``engine`` (reused across selections).

    Returns
    -------
    SpectrumReport
    """
    warnings: list[str] = []
    if roots is None:
        roots = exact_roots(engine, fmax, sigma_min=sigma_min, band=band)
    warnings.extend(roots.warnings)
    lam_all, born_all, _ = track_parasitic(engine, selection, steps=steps)
    up = lam_all.imag >= 0
    lam = lam_all[up]
    born = [b for b, u in zip(born_all, up) if u]
    # a real eigenvalue that splits into a complex pair passes its label to one member only:
    # a pair is continued (physical) when either member is
    low = np.flatnonzero(lam_all.imag < 0)
    if low.size:
        for i, z in enumerate(lam):
            if z.imag > 0 and born[i] is not None:
                j = low[np.argmin(np.abs(lam_all[low] - z.conjugate()))]
                if born_all[j] is None:
                    born[i] = None
    order = np.lexsort((lam.real, lam.imag))
    lam = lam[order]
    born = tuple(born[i] for i in order)
    tracking = tuple("physical" if b is None else "parasitic" for b in born)

    phys, root, err = classify_exact(engine, lam, fmax, rtol=rtol, roots=roots)
    classes = tuple("physical" if p else "parasitic" for p in phys)
    error = np.where(phys, err, np.nan)
    matched = np.where(phys, root, np.nan)

    nearest = np.full(roots.roots.size, -1, dtype=int)
    for k, z in enumerate(roots.roots):
        d = np.abs(matched - z)
        d[~np.isfinite(d)] = np.inf
        if d.size and d.min() <= 1e-6 * max(1.0, abs(z)):
            cand = np.flatnonzero(d <= 1e-6 * max(1.0, abs(z)))
            nearest[k] = cand[np.argmin(err[cand])]

    stable_approx = bool(np.all(lam[phys].real < 0))
    prhp = lam[(~phys) & (lam.real >= 0)]
    if prhp.size:
        warnings.append("parasitic eigenvalue(s) in the right half-plane ("
                        + ", ".join(f"{z:.4g}" for z in prhp)
                        + "): a time-domain simulation of the ODE system is corrupted (paper §3)")
    missed = int(np.sum((nearest < 0) & roots.in_band))
    if missed:
        warnings.append(f"{missed} exact root(s) in the band have no physical eigenvalue (missed)")
    dis = np.flatnonzero(np.array(classes) != np.array(tracking))
    if dis.size:
        warnings.append(f"{dis.size} eigenvalue(s) classified differently by tracking and by the exact test")
    sel_names = {(f"{k.variable}(t - {k.delay})" if isinstance(k, tuple) else str(k)):
                 getattr(v, "name", str(v)) for k, v in selection.items()}
    return SpectrumReport(engine=engine.name, selection=sel_names, fmax=float(fmax),
                          band=float(band), exact=roots, eigenvalues=lam, classes=classes,
                          tracking=tracking, born_with=born, error=error, matched_root=matched,
                          nearest=nearest, stable_exact=bool(roots.stable),
                          stable_approximated=stable_approx, warnings=tuple(warnings))


def modes_match(report: SpectrumReport, df: float, dd: float) -> bool:
    """The ``--modes-tol DF,DD`` criterion.

    True when every exact root in the band has a physical eigenvalue within ``df`` (relative) in
    frequency and ``dd`` (absolute) in decrement (a real root: within ``df * |root|``), the two
    stability verdicts agree, and the exact count is certified (an uncertified count could hide a
    root, so it never passes).
    """
    ex = report.exact
    if not ex.count_matches or report.stable_exact != report.stable_approximated:
        return False
    for k in np.flatnonzero(ex.in_band):
        i = report.nearest[k]
        if i < 0:
            return False
        z, lam = ex.roots[k], report.eigenvalues[i]
        if z.imag > 0:
            fe, fa = z.imag / (2 * np.pi), lam.imag / (2 * np.pi)
            if fa <= 0 or abs(fa - fe) > df * fe or abs(-lam.real / fa + z.real / fe) > dd:
                return False
        elif abs(lam - z) > df * max(abs(z), 1e-12):
            return False
    return True
