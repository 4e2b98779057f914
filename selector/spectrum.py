"""Compatibility: the spectrum moved to :mod:`selector.analysis.spectrum` (re-exported here)."""

from .analysis.spectrum import SpectrumReport, analyze_spectrum, modes_match
from .output.report import format_spectrum

__all__ = ["SpectrumReport", "analyze_spectrum", "modes_match", "format_spectrum"]
