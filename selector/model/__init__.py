"""The engine model: the :class:`Engine` data object and the files it is read from.

Stage one of the flow (engine file -> ``Engine``): :mod:`.engine` holds the immutable model of
paper eqs. (4)-(6); :mod:`.yaml_file` (with :mod:`.equations`) and :mod:`.matrices` read and
write it; :mod:`.checks` are the structural checks every reader applies.
"""

from __future__ import annotations

from pathlib import Path

from .engine import Channel, Engine, Link
from .matrices import load_matrices, save_matrices
from .yaml_file import load_yaml, parse_engine

__all__ = ["Engine", "Link", "Channel", "load_engine", "parse_engine", "load_yaml",
           "load_matrices", "save_matrices"]


def load_engine(path: str | Path) -> Engine:
    """Read an engine model from a YAML file (``.yaml``/``.yml``) or matrices (``.npz``/``.mat``).

    Examples
    --------
    >>> from selector.model import load_engine
    >>> eng = load_engine("engines/gas_generator.yaml")
    >>> eng.delays
    mappingproxy({'tau22': 0.011, 'tau22r': 0.0049})
    """
    path = Path(path)
    if path.suffix.lower() in (".npz", ".mat"):
        return load_matrices(path)
    return load_yaml(path)
