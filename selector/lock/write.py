"""Writing lock files: :func:`lock_record` / :func:`write_lock` of a feasible selection or
robust set (format :data:`~selector.lock.read.LOCK_FORMAT`, ``docs/json.md``)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Sequence

from ..errors import InputError
from ..files import json_number, write_text
from ..provenance import Provenance
from ..selection import RobustSelection, Selection
from ..selection.result import errors_record, selection_record
from .read import LOCK_FORMAT

__all__ = ["lock_record", "write_lock"]


def lock_record(selection: Selection | RobustSelection, *,
                variants: Sequence[Selection] | None = None,
                provenance: Provenance | None = None) -> dict:
    """The JSON-ready lock of a feasible selection (what :func:`write_lock` writes).

    Parameters
    ----------
    selection : Selection or RobustSelection
    variants : sequence of Selection
        For a robust selection: the variants' own selections, in the order of
        ``selection.gaps`` (their engines, sources and settings go into the lock).
    provenance : Provenance, optional
        Default: this tool, now, and the digests of the engine file(s).

    Examples
    --------
    >>> lock_record(sel)["format"]
    'selector-lock/2'
    """
    if not selection.feasible:
        raise InputError("refusing to lock an infeasible selection")
    record = selection_record(selection.choices)
    unknown = [k for k, r in record.items() if r["num"] is None]
    if unknown:
        raise InputError(f"cannot lock: no coefficients known for {', '.join(unknown)}")
    if isinstance(selection, RobustSelection):
        if variants is None or len(variants) != len(selection.gaps):
            raise InputError("a robust lock needs the variants' own selections, one per variant")
        if provenance is None:
            sources = list(dict.fromkeys(v.source for v in variants))
            provenance = Provenance.of(engine=sources[0]) if len(sources) == 1 else \
                Provenance.of(variants={g.name: v.source for g, v in zip(selection.gaps,
                                                                           variants)})
        return {"format": LOCK_FORMAT, "kind": "robust", "provenance": provenance.to_dict(),
                "selection": record, "added_states": selection.added_states,
                "max_error": float(selection.max_error),
                "variants": [{"name": g.name, "engine": v.engine, "source": v.source,
                              "added_states": g.added_states, "max_error": float(g.max_error),
                              "gain_error": {c: {"max": float(m), "at_hz": float(f)}
                                             for c, (m, f) in g.gain_error.items()},
                              **v.spec.to_dict()}
                             for g, v in zip(selection.gaps, variants)]}
    if provenance is None:
        provenance = Provenance.of(engine=selection.source or None)
    return {"format": LOCK_FORMAT, "kind": "selection", "provenance": provenance.to_dict(),
            "engine": selection.engine, "source": selection.source, "selection": record,
            "added_states": selection.added_states,
            "max_error": json_number(selection.max_error),
            "gain_error": errors_record(selection.gain_error), **selection.spec.to_dict()}


def write_lock(selection: Selection | RobustSelection, path: str | Path, *,
               variants: Sequence[Selection] | None = None,
               provenance: Provenance | None = None) -> Path:
    """Write the lock file of a feasible selection (see :func:`lock_record`).

    Examples
    --------
    ``sel``: the gas generator's selection; ``res``: a batch study of three of its variants.

    >>> write_lock(sel, tmp / "gas_generator.lock.json").name
    'gas_generator.lock.json'
    >>> from selector.lock import read_lock
    >>> read_lock(tmp / "gas_generator.lock.json").added_states
    6
    >>> path = write_lock(res.robust, tmp / "robust.lock.json",
    ...                   variants=[v.selection for v in res.variants])
    >>> read_lock(path).robust, len(read_lock(path).variants)
    (True, 3)
    """
    try:
        data = lock_record(selection, variants=variants, provenance=provenance)
    except InputError as exc:
        raise InputError(f"{path}: {exc}") from None
    return write_text(path, json.dumps(data, indent=2) + "\n")


