"""selector: minimal-order rational replacement of transport delays in LPRE dynamics models.

Flow of data, one stage per package (docs/ARCHITECTURE.md)::

    engine file --model--> Engine --spec--> ScoringSpec --selection--> Problem
        --algorithms--> Selection --analysis/output--> spectrum, step responses, reports

Examples
--------
>>> from selector.model import load_engine
>>> from selector.selection import select
>>> sel = select(load_engine("engines/staged_combustion.yaml"))          # doctest: +SKIP
"""

from ._version import __version__

__all__ = ["__version__", "load_engine", "ScoringSpec", "select", "step_responses"]

_LAZY = {"load_engine": ("selector.model", "load_engine"),
         "ScoringSpec": ("selector.spec", "ScoringSpec"),
         "select": ("selector.selection", "select"),
         "step_responses": ("selector.analysis.exhibits", "step_responses")}


def __getattr__(name):
    # lazy (PEP 562): importing the package must not import numpy before the CLI has set the
    # BLAS thread count (selector.cli._single_threaded_blas)
    if name in _LAZY:
        import importlib
        module, attr = _LAZY[name]
        return getattr(importlib.import_module(module), attr)
    raise AttributeError(f"module 'selector' has no attribute {name!r}")
