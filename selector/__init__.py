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
