"""selector: minimal-order rational replacement of transport delays in LPRE dynamics models.

Flow of data, one module per stage::

    engine file --parser--> Engine (model) --frequency/evaluate--> gains
        --search--> Selection --report/plots/spectrum--> outputs
"""

__version__ = "0.1.0"
