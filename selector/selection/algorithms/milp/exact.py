"""Exact scoring for the upper-bound search (:mod:`.search`): parts, verdicts, peaks.

Every set the search returns or records is judged here, never by the linear model: the
evaluator's rank-L update on its full grid (``W = X_o - P_o Δ (I + G Δ)^{-1} Y``, exact for
the approximated model), then :meth:`~selector.selection.evaluate.LowRankEvaluator.refine`
for the true maximum of the continuous curve.

Robust problems
---------------
One combination for several engine variants: the problem is a list of :class:`Part` objects,
each an evaluator, the columns of the combination row it reads (``cols``) and a tolerance
scale (``errors * scale <= tol``).  :func:`parts_of` reads them from the problem: an evaluator
with ``evs``/``cols``/``scale`` (the robust selection's
:class:`~selector.selection.robust.WorstCase`) or a single evaluator.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np

from ...evaluate import local_maxima

__all__ = ["Part", "parts_of", "Exact", "Verdict", "peaks_above", "CHUNK"]

#: Single-change and screening rows per evaluator call.
CHUNK = 2048


@dataclass(frozen=True)
class Part:
    """One evaluator of a (robust) problem.

    Attributes
    ----------
    evaluator : LowRankEvaluator
        Provides ``gains(rows, idx)``, ``errors(rows, idx)``, ``max_errors(rows, idx)``,
        ``refine(row)``, ``We`` (the reference gains ``W_e``), ``denom`` (the error
        denominator ``d``), ``f_hz``, ``metric``.
    cols : ndarray of int
        Columns of the combination row that are this evaluator's slots, in its slot order.
    scale : float
        Errors are multiplied by it before comparing with the tolerance (``tol / tol_v``).
    """

    evaluator: object
    cols: np.ndarray
    scale: float = 1.0

    @property
    def denom(self) -> np.ndarray:
        """The error denominator ``d`` (nf, nch) of the evaluator."""
        return self.evaluator.denom


def parts_of(problem) -> tuple[Part, ...]:
    """The :class:`Part` list of a problem (module docstring, *Robust problems*).

    Examples
    --------
    >>> from selector.model import load_engine
    >>> from selector.selection import Problem
    >>> from selector.spec import ScoringSpec
    >>> eng = load_engine("engines/gas_generator.yaml")
    >>> P = Problem(eng, ScoringSpec.for_engine(eng))
    >>> [(len(p.cols), p.scale) for p in parts_of(P)]
    [(2, 1.0)]
    """
    ev = problem.evaluator
    if hasattr(ev, "evs"):
        return tuple(Part(e, np.asarray(c, int), float(s))
                     for e, c, s in zip(ev.evs, ev.cols, ev.scale))
    return (Part(ev, np.arange(len(problem.slot_candidates)), 1.0),)


def peaks_above(e: np.ndarray, level: float, top: int) -> list[tuple[int, int]]:
    """``(grid position, channel)`` of the local maxima of each column of ``e`` above
    ``level``, the ``top`` highest per channel.

    Examples
    --------
    >>> peaks_above(np.array([[0., 1.], [2., 0.], [1., 0.]]), 0.5, 3)
    [(1, 0), (0, 1)]
    """
    return [(int(j), ch) for ch in range(e.shape[1]) for j in local_maxima(e[:, ch], level, top)]


@dataclass
class Verdict:
    """The exact verdict on one row.

    Attributes
    ----------
    ok : bool
        Within the tolerance on the full grid and refined, and accepted by the problem.
    grid_max : float
        Max error on the full grid.
    failures : list of (int, ndarray)
        ``(part, grid indices)`` where the grid error exceeds the tolerance.
    per, at : ndarray or None
        Refined per-channel maxima and where (Hz), when the grid passed.
    """

    ok: bool
    grid_max: float
    failures: list
    per: np.ndarray | None = None
    at: np.ndarray | None = None


class Exact:
    """Exact scores of combination rows over all parts (the evaluators on their full grids).

    Parameters
    ----------
    parts : sequence of Part
    tol : float
        The tolerance.

    Attributes
    ----------
    evaluated : int
        Rows scored so far (the search's count of combinations).
    """

    def __init__(self, parts: Sequence[Part], tol: float):
        self.parts, self.tol = tuple(parts), float(tol)
        self.evaluated = 0

    def grid(self, row) -> list[np.ndarray]:
        """Per part: the full-grid error curves ``(nf_p, nch_p)`` of one row, scaled."""
        self.evaluated += 1
        return [p.evaluator.errors(np.asarray(row)[None, p.cols])[0] * p.scale for p in self.parts]

    def failures(self, curves, top: int = 3):
        """``(grid max, [(part, grid indices)])``: local maxima above the tolerance, the ``top``
        highest per channel, and the first non-finite point (where a proposal fails)."""
        worst, out = 0.0, []
        for k, e in enumerate(curves):
            worst = max(worst, float(e.max()))
            bad = []
            for c in range(e.shape[1]):
                ec = e[:, c]
                if not ec.max() > self.tol:
                    continue
                bad.extend(local_maxima(ec, self.tol, top).tolist())
                if not np.isfinite(ec).all():
                    bad.append(int(np.argmax(~np.isfinite(ec))))
            if bad:
                out.append((k, np.unique(bad)))
        return worst, out

    def refine(self, row):
        """Refined per-channel maxima (scaled) and where, concatenated over parts."""
        per, at = [], []
        for p in self.parts:
            a, b = p.evaluator.refine(np.asarray(row)[p.cols])
            per.append(a * p.scale)
            at.append(b)
        return np.concatenate(per), np.concatenate(at)

    def max_errors(self, rows) -> np.ndarray:
        """Full-grid max error of each row, the worst over parts (scaled)."""
        self.evaluated += len(rows)
        return np.max([np.concatenate([p.evaluator.max_errors(rows[a:a + CHUNK][:, p.cols])[0]
                                       for a in range(0, len(rows), CHUNK)]) * p.scale
                       for p in self.parts], axis=0)

    def screen(self, rows, stages) -> np.ndarray:
        """Full-grid max error of each row, ``inf`` for rows discarded on a frequency subset.

        ``stages[k]`` are grid-index subsets per part, cheapest first; a row is dropped as soon
        as a subset value exceeds the tolerance (a lower bound of its maximum)."""
        rows = np.atleast_2d(rows)
        out = np.full(len(rows), np.inf)
        self.evaluated += len(rows)
        alive = np.arange(len(rows))
        for stage in list(stages) + [None]:
            m = np.zeros(len(alive))
            live = np.ones(len(alive), bool)
            for k, p in enumerate(self.parts):
                sel = np.flatnonzero(live)
                if not len(sel):
                    break
                idx = slice(None) if stage is None else stage[k]
                mk = np.concatenate([p.evaluator.max_errors(rows[alive[sel[a:a + CHUNK]]][:, p.cols],
                                                            idx)[0]
                                     for a in range(0, len(sel), CHUNK)]) * p.scale
                m[sel] = np.maximum(m[sel], mk)
                live[sel] = mk <= self.tol
            if stage is None:
                out[alive[live]] = m[live]
            alive = alive[live]
            if not len(alive):
                break
        return out
