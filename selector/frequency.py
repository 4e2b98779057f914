"""Compatibility: the gains moved to :mod:`selector.analysis.frequency` (re-exported here)."""

from .analysis.frequency import (characteristic_matrix, gain, gains, gains_dropped, link_factors,
                                 resolve_links, response, solve)

__all__ = ["characteristic_matrix", "gain", "gains", "gains_dropped", "link_factors",
           "resolve_links", "response", "solve"]
