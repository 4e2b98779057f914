"""Checks of an assembled engine model: channels that can carry a gain, and regularity."""

from __future__ import annotations

import numpy as np

from ..errors import ModelError
from .engine import Engine

__all__ = ["check_channels", "check_regular"]


def check_channels(engine: Engine, file: str | None = None) -> None:
    """Raise ModelError for a channel whose input enters no equation (its gain is 0)."""
    for name, ch in engine.channels.items():
        k = engine.inputs.index(ch.input)
        if not np.any(engine.E[:, k]):
            raise ModelError(f"input '{ch.input}' enters no equation, so the gain is identically "
                             "zero", file=file or engine.source or None,
                             equation=f"channels.{name}", term=ch.input)


# --- regularity --------------------------------------------------------------------------------
def check_regular(engine: Engine, file: str | None = None, rtol: float = 1e-11) -> None:
    """Raise ModelError when ``det(sD + B + C diag(e^{-s tau}) S) == 0`` identically.

    Generic-rank test: the characteristic matrix (rows and columns equilibrated) is evaluated at
    a few pseudo-random complex ``s`` spread over 0.1-1000 rad/s; a regular system is singular
    only at its isolated characteristic roots, so rank deficiency at *all* of them means the
    determinant vanishes identically.  The dependent equations are named from the left null
    vector.
    """
    file = file or engine.source or None
    M0 = np.abs(engine.D) + np.abs(engine.B) + np.abs(engine.C) @ engine.S
    for j in np.flatnonzero(~M0.any(axis=0)):
        raise ModelError(f"variable '{engine.variables[j]}' appears in no equation "
                         "(structurally singular system)", file=file, term=engine.variables[j])
    for i in np.flatnonzero(~M0.any(axis=1)):
        raise ModelError("equation has no variable term (structurally singular system)",
                         file=file, equation=engine.equations[i])
    rng = np.random.default_rng(20170101)
    mags = np.array([0.1, 3.0, 60.0, 1000.0]) * rng.uniform(0.7, 1.4, 4)
    s = mags * np.exp(1j * rng.uniform(0.2, 1.4, 4))
    M = engine.characteristic_matrix(s)
    M = M / np.abs(M).max(axis=2, keepdims=True)
    M = M / np.abs(M).max(axis=1, keepdims=True)
    U, sv, _ = np.linalg.svd(M)
    ratio = sv[:, -1] / sv[:, 0]
    if np.all(ratio < rtol):
        u = np.abs(U[0, :, -1])
        rows = [engine.equations[i] for i in np.flatnonzero(u > 0.05 * u.max())]
        raise ModelError("structurally singular system: det(sD + B + C e^{-s tau}) = 0 for all "
                         f"s; dependent equations: {', '.join(rows)}", file=file)
