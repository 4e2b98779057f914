"""selector: minimal-order rational replacement of transport delays in LPRE dynamics models.

Flow of data, one stage per package (docs/ARCHITECTURE.md)::

    engine file --model--> Engine --spec--> ScoringSpec --selection--> Problem
        --algorithms--> Selection --analysis/output--> spectrum, step responses, reports

Examples
--------
>>> from selector.model import load_engine
>>> from selector.selection import select
>>> sel = select(load_engine("engines/gas_generator.yaml"))       # its fmax, tolerance: 50 Hz, 5 %
>>> sel.names, sel.added_states, sel.proven
({'tau22': 'Pi2,2', 'tau22r': 'P2,2'}, 6, True)
>>> round(sel.max_error, 4)
0.0352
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
