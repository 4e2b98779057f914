"""Rational approximants of the delay ``e^{-s tau}`` (paper §2, eqs. 8-22).

Pure mathematics, no engine knowledge::

    from selector.approximants import approximant, candidates
    a = approximant("Pi0,3")
    a.name, a.order, a.num, a.den        # ascending in z = s*tau, den[0] == 1
    a(z), a.response(x), a.poles(tau), a.state_space(tau), a.ode_text()

See :mod:`.names` for the spelling of names and families, :mod:`.accuracy` for the error
curves and the preliminary choice (paper §4 step 1), :mod:`.audit` for the right-half-plane
check of the paper's claims.
"""

from .core import Approximant, function_key, polyroots, rational
from .evaluation import evaluate, unwrapped_phase
from .names import MAX_ORDER, approximant, candidates, families, parse

__all__ = ["Approximant", "approximant", "candidates", "evaluate", "families", "function_key",
           "parse", "polyroots", "rational", "unwrapped_phase", "MAX_ORDER"]
