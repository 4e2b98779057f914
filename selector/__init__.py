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

__version__ = "0.2.0"


def __getattr__(name):
    # lazy (PEP 562): importing the package must not import numpy before the CLI has set the
    # BLAS thread count (selector.cli._single_threaded_blas)
    if name == "step_responses":          # the step responses of a Selection (issue 16)
        from .selection.exhibits import step_responses
        return step_responses
    raise AttributeError(f"module 'selector' has no attribute {name!r}")
