"""Compatibility: the spectrum moved to :mod:`selector.analysis.spectrum` and the modes criterion
to :mod:`selector.analysis.modes` (re-exported here)."""

from .analysis.modes import modes_match
from .analysis.spectrum import SpectrumReport, analyze_spectrum
from .output.report import format_spectrum

__all__ = ["SpectrumReport", "analyze_spectrum", "modes_match", "format_spectrum"]
