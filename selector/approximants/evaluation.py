"""Many approximants evaluated at once: ``F(jx)`` and its unwrapped phase, section by section.

Vectorized over all sections of all approximants and all frequencies; the approximants may be
given by name (:func:`selector.approximants.approximant`) or as objects.
"""

from __future__ import annotations

from typing import Iterable, Sequence

import numpy as np

from .core import _CHUNK, Approximant
from .names import approximant

__all__ = ["evaluate", "unwrapped_phase"]


def _stack(approximants: Sequence[Approximant]):
    """Section coefficients padded to degree 2, shape (S, 3), and the first row of each."""
    nums = [a._sec3[0] for a in approximants]
    counts = [len(n) for n in nums]
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]]).astype(int)
    return (np.concatenate(nums), np.concatenate([a._sec3[1] for a in approximants]), starts)


def _ratio_jx(N: np.ndarray, D: np.ndarray, x: np.ndarray) -> np.ndarray:
    """``num(jx)/den(jx)`` of each section row (``x`` broadcast against rows), in real arithmetic."""
    x2 = x * x
    rn = N[:, :1] - N[:, 2:3] * x2
    im_n = N[:, 1:2] * x
    rd = D[:, :1] - D[:, 2:3] * x2
    im_d = D[:, 1:2] * x
    q = rd * rd
    q += im_d * im_d
    out = np.empty(np.broadcast_shapes(rn.shape, im_d.shape), complex)
    re = rn * rd
    re += im_n * im_d
    im = im_n * rd
    im -= rn * im_d
    out.real = re / q
    out.imag = im / q
    return out


def _as_list(approximants) -> list[Approximant]:
    if isinstance(approximants, (Approximant, str)):
        approximants = [approximants]
    return [a if isinstance(a, Approximant) else approximant(a) for a in approximants]


def evaluate(approximants: Iterable[Approximant | str], x) -> np.ndarray:
    """``F(j x)`` of many approximants at once, shape ``(n_approximants, len(x))``.

    Evaluated section by section (products of degree <= 2 factors), vectorized over all
    sections and frequencies.
    """
    aps = _as_list(approximants)
    x = np.atleast_1d(np.asarray(x, dtype=float))
    N, D, starts = _stack(aps)
    out = np.empty((len(aps), len(x)), complex)
    # blocks of frequencies keep the (sections x block) temporaries in cache
    step = max(16, _CHUNK // max(len(N), 1))
    for i in range(0, len(x), step):
        ratio = _ratio_jx(N, D, x[i:i + step])
        out[:, i:i + step] = ratio if len(starts) == len(N) else \
            np.multiply.reduceat(ratio, starts, axis=0)
    return out


def unwrapped_phase(approximants: Iterable[Approximant | str], x) -> np.ndarray:
    """Continuous ``arg F(j x)`` (rad) for ``x >= 0``, shape ``(n_approximants, len(x))``.

    Each real factor ``c0 + c1 z + c2 z^2`` at ``z = j x`` has ``Im = c1 x`` of one sign for
    ``x > 0`` (or ``Re > 0`` when its roots are real of opposite signs), so its ``atan2`` is
    continuous; the sum over factors is the unwrapped phase, exact on any grid.
    """
    aps = _as_list(approximants)
    x = np.atleast_1d(np.asarray(x, dtype=float))
    N, D, starts = _stack(aps)
    x2 = x * x

    def arg(C):
        return np.arctan2(C[:, 1:2] * x, C[:, :1] - C[:, 2:3] * x2)

    return np.add.reduceat(arg(N) - arg(D), starts, axis=0)
