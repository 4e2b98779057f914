"""Accuracy of approximants and the preliminary choice (paper §3 and §4 step 1).

Errors of ``F(j x)`` against ``e^{-j x}``, ``x = omega tau``:

    dA(x)   = |F(j x)| - 1                              (amplitude error)
    dphi(x) = arg F(j x) + x          (degrees, arg unwrapped continuously from x = 0)

Their maxima over ``[0, x_max]`` are those of the continuous curves: a dense grid, then the
three highest grid maxima of each curve are zoomed in on (vectorized over approximants).
The preliminary choice for a delay ``tau`` takes ``x_max = 2 pi fmax tau`` and keeps the
lowest-order approximants whose ``max |dA|`` and ``max |dphi|`` are within tolerance.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Iterable, Mapping

import numpy as np

from ..errors import InputError
from .core import _CHUNK, Approximant
from .evaluation import _as_list, _stack
from .names import candidates as _cands, families as _fams

GRID = 2001          # points of the coarse grid on [0, x_max]
_PEAKS = 3           # grid maxima refined per curve
_ZOOM = 33           # points per zoom step
_ROUNDS = 5          # zoom steps: the bracket shrinks 16x each


@dataclass(frozen=True, eq=False)
class ErrorCurves:
    """``dA(x)`` and ``dphi(x)`` (degrees) of one approximant on a grid ``x = omega tau``."""

    name: str
    x: np.ndarray
    amplitude: np.ndarray
    phase_deg: np.ndarray


@dataclass(frozen=True)
class Accuracy:
    """Maxima of the error curves of one approximant on ``[0, x_max]``.

    ``max_amp = max |dA|`` at ``x_amp``; ``max_phase = max |dphi|`` (degrees) at ``x_phase``.
    """

    name: str
    family: str
    order: int
    x_max: float
    max_amp: float
    x_amp: float
    max_phase: float
    x_phase: float
    rhp_poles: int
    rhp_zeros: int

    def score(self, amp_tol: float, phase_tol: float) -> float:
        """``max(max_amp/amp_tol, max_phase/phase_tol)``: <= 1 means within both tolerances."""
        return max(_ratio(self.max_amp, amp_tol), _ratio(self.max_phase, phase_tol))


def _ratio(err, tol):
    return err / tol if tol > 0 else (0.0 if err == 0 else np.inf)


def _rows(stack, X: np.ndarray, which=(0, 1)):
    """``(|F(jX)|, unwrapped arg F(jX))`` with row ``i`` of ``X`` for approximant ``i``; only
    those of ``which`` (0: the modulus, 1: the phase; None for the other)."""
    N, D, starts = stack
    counts = np.diff(np.append(starts, len(N)))
    Xs = np.repeat(X, counts, axis=0) if X.shape[0] > 1 else X   # (S, K): x of each section
    x2 = Xs * Xs
    rn, im_n = N[:, :1] - N[:, 2:3] * x2, N[:, 1:2] * Xs
    rd, im_d = D[:, :1] - D[:, 2:3] * x2, D[:, 1:2] * Xs
    mag = np.multiply.reduceat(np.hypot(rn, im_n) / np.hypot(rd, im_d), starts, axis=0) \
        if 0 in which else None
    # each real factor's atan2 is continuous in x >= 0 (see evaluation.unwrapped_phase)
    ph = np.add.reduceat(np.arctan2(im_n, rn) - np.arctan2(im_d, rd), starts, axis=0) \
        if 1 in which else None
    return mag, ph


def _errors(stack, X, which=(0, 1)):
    """``|dA|, |dphi|`` (deg), only those of ``which`` (:func:`_rows`); a single shared row
    ``X`` is processed in cache-sized blocks."""
    if X.shape[0] > 1:
        mag, ph = _rows(stack, X, which)
        return (None if mag is None else np.abs(mag - 1.0),
                None if ph is None else np.abs(np.degrees(ph + X)))
    n_a, K = len(stack[2]), X.shape[1]
    eA, eP = np.empty((n_a, K)), np.empty((n_a, K))
    step = max(16, _CHUNK // max(len(stack[0]), 1))
    for i in range(0, K, step):
        xs = X[:, i:i + step]
        mag, ph = _rows(stack, xs)
        eA[:, i:i + step] = np.abs(mag - 1.0)
        eP[:, i:i + step] = np.abs(np.degrees(ph + xs))
    return eA, eP


def error_curves(approximants: Iterable[Approximant | str] | Approximant | str, x
                 ) -> tuple[ErrorCurves, ...]:
    """Error curves ``dA``, ``dphi`` (degrees) of each approximant at ``x = omega tau >= 0``."""
    aps = _as_list(approximants)
    x = np.atleast_1d(np.asarray(x, dtype=float))
    if np.any(x < 0):
        raise InputError("error curves are defined for omega*tau >= 0")
    mag, ph = _rows(_stack(aps), x[None, :])
    out = []
    for a, m, p in zip(aps, mag, ph):
        amp, phase = m - 1.0, np.degrees(p + x)
        for arr in (amp, phase):
            arr.setflags(write=False)
        xx = x.copy()
        xx.setflags(write=False)
        out.append(ErrorCurves(a.name, xx, amp, phase))
    return tuple(out)


def _refined_max(aps, x_max: float, grid: int):
    """``(value, location)`` of the maxima of ``|dA|`` and ``|dphi|``, each shape (n_a,)."""
    n_a = len(aps)
    stack = _stack(aps)
    x = np.linspace(0.0, x_max, grid)
    k = min(_PEAKS, grid)
    rep = _stack([a for a in aps for _ in range(k)])
    out = []
    for which, e in enumerate(_errors(stack, x[None, :])):
        # local maxima of the grid values (endpoints included)
        padded = np.pad(e, ((0, 0), (1, 1)), constant_values=-np.inf)
        is_peak = (padded[:, 1:-1] >= padded[:, :-2]) & (padded[:, 1:-1] >= padded[:, 2:])
        idx = np.argsort(-np.where(is_peak, e, -np.inf), axis=1)[:, :k]      # (n_a, k)
        centre = x[idx]
        best_v = np.take_along_axis(e, idx, axis=1)
        best_x = centre.copy()
        half = np.full(centre.shape, x_max / (grid - 1))
        t = np.linspace(-1.0, 1.0, _ZOOM)
        for _ in range(_ROUNDS):
            X = np.clip(centre[..., None] + half[..., None] * t, 0.0, x_max)   # (n_a, k, Z)
            v = _errors(rep, X.reshape(n_a * k, _ZOOM), (which,))[which].reshape(n_a, k, _ZOOM)
            j = np.argmax(v, axis=2)
            vj = np.take_along_axis(v, j[..., None], axis=2)[..., 0]
            xj = np.take_along_axis(X, j[..., None], axis=2)[..., 0]
            better = vj >= best_v
            best_v = np.where(better, vj, best_v)
            best_x = np.where(better, xj, best_x)
            centre = xj
            half = half * (2.0 / (_ZOOM - 1))
        top = np.argmax(best_v, axis=1)
        r = np.arange(n_a)
        out.append((best_v[r, top], best_x[r, top]))
    return out


def max_errors(approximants: Iterable[Approximant | str], x_max: float, grid: int = GRID
               ) -> tuple[Accuracy, ...]:
    """True maxima of ``|dA|`` and ``|dphi|`` on ``[0, x_max]`` for each approximant."""
    aps = _as_list(approximants)
    x_max = float(x_max)
    if not (x_max > 0 and np.isfinite(x_max)):
        raise InputError(f"(omega*tau)max must be positive, got {x_max!r}")
    if not aps:
        return ()
    (va, xa), (vp, xp) = _refined_max(aps, x_max, grid)
    return tuple(Accuracy(a.name, a.family, a.order, x_max, float(va[i]), float(xa[i]),
                          float(vp[i]), float(xp[i]), a.rhp_poles, a.rhp_zeros)
                 for i, a in enumerate(aps))


@dataclass(frozen=True)
class PreliminaryChoice:
    """Paper §4 step 1 for one delay: accuracy of every candidate and the choice.

    Attributes
    ----------
    tau, fmax, x_max : float
        Delay (s), band (Hz) and ``x_max = 2 pi fmax tau``.
    amp_tol, phase_tol : float
        Tolerances on ``max |dA|`` and ``max |dphi|`` (degrees).
    rows : tuple of Accuracy
        Every candidate, by order.
    feasible : tuple of str
        Names within both tolerances (and without RHP poles unless allowed), best first:
        by order, then by :meth:`Accuracy.score`.
    per_family : mapping family -> tuple of str
        In each family, the feasible approximants of its lowest feasible order, best first.
    overall : tuple of str
        The feasible approximants of the lowest feasible order, best first (the choice).
    rejected : mapping name -> str
        Why an accurate enough candidate was not kept (``"RHP poles"``).
    """

    tau: float
    fmax: float
    x_max: float
    amp_tol: float
    phase_tol: float
    rows: tuple[Accuracy, ...]
    feasible: tuple[str, ...]
    per_family: Mapping[str, tuple[str, ...]] = field(default_factory=dict)
    overall: tuple[str, ...] = ()
    rejected: Mapping[str, str] = field(default_factory=dict)

    @property
    def best(self) -> str | None:
        """The preliminary choice, or None if no candidate is accurate enough."""
        return self.overall[0] if self.overall else None

    def to_json(self) -> dict:
        """JSON-ready dict of the table and the choice (``select-approximants table --json``)."""
        return {
            "tau": self.tau, "fmax": self.fmax, "x_max": self.x_max,
            "amp_tol": self.amp_tol, "phase_tol": self.phase_tol,
            "choice": self.best, "overall": list(self.overall),
            "per_family": {k: list(v) for k, v in self.per_family.items()},
            "rejected": dict(self.rejected),
            "rows": [{"name": r.name, "family": r.family, "order": r.order,
                      "max_amp": r.max_amp, "x_amp": r.x_amp,
                      "max_phase_deg": r.max_phase, "x_phase": r.x_phase,
                      "rhp_poles": r.rhp_poles, "rhp_zeros": r.rhp_zeros,
                      "feasible": r.name in self.feasible}
                     for r in self.rows],
        }


def preliminary_choice(tau: float, fmax: float, amp_tol: float, phase_tol: float,
                       max_order: int = 10, families=None, candidates=None,
                       allow_rhp_poles: bool = False) -> PreliminaryChoice:
    """Lowest-order approximants of ``e^{-s tau}`` within both tolerances on ``0..fmax`` Hz.

    Parameters
    ----------
    tau : float
        Delay (s).
    fmax : float
        Upper frequency of the model (Hz); ``x_max = 2 pi fmax tau`` (paper §4).
    amp_tol : float
        Tolerance on ``max |dA|`` (relative, e.g. 0.05).
    phase_tol : float
        Tolerance on ``max |dphi|`` (degrees).
    max_order, families :
        Candidate set, see :func:`selector.approximants.candidates`.
    candidates : sequence of Approximant or str, optional
        Use these instead.
    allow_rhp_poles : bool
        Keep approximants with right-half-plane poles (they spoil time-domain integration,
        paper §3), default False.
    """
    tau, fmax = float(tau), float(fmax)
    if not (tau > 0 and np.isfinite(tau)):
        raise InputError(f"delay tau must be positive (s), got {tau!r}")
    if not (fmax > 0 and np.isfinite(fmax)):
        raise InputError(f"fmax must be positive (Hz), got {fmax!r}")
    if not (amp_tol >= 0 and phase_tol >= 0):          # also rejects nan
        raise InputError(f"tolerances must be >= 0, got amp_tol={amp_tol!r}, "
                         f"phase_tol={phase_tol!r}")
    aps = _as_list(candidates) if candidates is not None else list(_cands(max_order, families))
    x_max = 2 * np.pi * fmax * tau
    rows = max_errors(aps, x_max)
    ok, rejected = [], {}
    for r in rows:
        if r.score(amp_tol, phase_tol) <= 1.0:
            if r.rhp_poles and not allow_rhp_poles:
                rejected[r.name] = f"{r.rhp_poles} RHP poles"
            else:
                ok.append(r)
    ok.sort(key=lambda r: (r.order, r.score(amp_tol, phase_tol)))
    rank = {f: i for i, f in enumerate(_fams)}
    per_family: dict[str, tuple[str, ...]] = {}
    for fam in sorted({r.family for r in ok}, key=lambda f: rank.get(f, len(rank))):
        mine = [r for r in ok if r.family == fam]
        per_family[fam] = tuple(r.name for r in mine if r.order == mine[0].order)
    overall = tuple(r.name for r in ok if r.order == ok[0].order) if ok else ()
    return PreliminaryChoice(tau, fmax, x_max, float(amp_tol), float(phase_tol), rows,
                             tuple(r.name for r in ok), MappingProxyType(per_family), overall,
                             MappingProxyType(rejected))
