"""Weak-ground warnings of the gain criterion (selector.selection.ground): closed-form gains
with a notch on the axis, a steep roll-off, a pole on the axis; positive and negative cases."""

import numpy as np

from selector.selection.ground import NOTCH, WEAK, ground_warnings
from selector.selection.result import ChannelError

F = np.linspace(0.5, 50.0, 100)            # 0.5 Hz steps: 20 Hz is a grid point


def lowpass(f):
    """``1 / (1 + j f/2)^3``: peak 1/(1 + 1/16)^1.5 at 0.5 Hz, ~6e-5 of it at 50 Hz."""
    return 1 / (1 + 1j * f / 2) ** 3


def notch(f, f0=20.0):
    """``(s^2 + w0^2) / (s + 10)^3``, ``s = j 2 pi f``: an exact zero at ``f0`` (on the grid)."""
    s, w0 = 2j * np.pi * f, 2 * np.pi * f0
    return (s ** 2 + w0 ** 2) / (s + 10) ** 3


def test_binding_at_a_negligible_gain_is_flagged_with_the_floor_to_use():
    W = lowpass(F)
    ratio = abs(lowpass(50.0)) / abs(lowpass(0.5))          # closed form, peak at the first point
    w = ground_warnings(F, {"W_D": W}, {"W_D": ChannelError(0.033, 50.0)})
    assert len(w) == 1
    assert w[0].startswith("W_D: the largest gain error (3.30 %) is at 50 Hz, where |W| is "
                           f"{100 * ratio:.2g} % of its peak")
    assert f"floor setting {WEAK:g}" in w[0]
    # where the error binds at the resonance there is nothing to say
    assert ground_warnings(F, {"W_D": W}, {"W_D": (0.033, 0.5)}) == ()
    # a floor at the threshold covers the weak end: no warning
    assert ground_warnings(F, {"W_D": W}, {"W_D": (0.033, 50.0)}, floor=WEAK) == ()
    # the threshold itself: |W(5 Hz)| / peak = ((1 + 1/16) / (1 + 25/4))^1.5 = 0.0559
    assert ground_warnings(F, {"W_D": W}, {"W_D": (0.033, 5.0)}) == ()
    assert len(ground_warnings(F, {"W_D": W}, {"W_D": (0.033, 5.0)}, weak=0.06)) == 1


def test_a_near_zero_exact_gain_is_flagged_anywhere_in_the_band():
    W = notch(F)
    k = int(np.argmin(np.abs(W)))
    assert F[k] == 20.0 and abs(W[k]) / np.abs(W).max() < NOTCH     # the oracle: a true zero
    w = ground_warnings(F, {"W": W}, {})                    # not binding: still flagged
    assert len(w) == 1 and w[0].startswith("W: the exact gain nearly vanishes at 20 Hz")
    assert ground_warnings(F, {"W": W}, {}, floor=1e-3) == ()
    # a notch of 1e-3 of the peak is not a near-zero gain
    shallow = notch(F, f0=20.25)                             # between grid points
    assert abs(shallow).min() / abs(shallow).max() > NOTCH
    assert ground_warnings(F, {"W": shallow}, {}) == ()


def test_a_pole_on_the_axis_and_a_healthy_gain():
    s = 2j * np.pi * F
    with np.errstate(divide="ignore", invalid="ignore"):
        W = 1 / (s ** 2 + (2 * np.pi * 20.0) ** 2)
    w = ground_warnings(F, {"W": W}, {"W": (np.inf, 20.0)})
    assert any("not finite at 20 Hz" in x for x in w)
    flat = 1 / (1 + 1j * F / 100)                           # |W| within 11 % of its peak
    assert ground_warnings(F, {"W": flat}, {"W": 50.0}) == ()
