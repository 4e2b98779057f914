"""Resumable proofs: what a selection JSON records of its search (``proof``), and a later run
continuing from it.

A search proves levels of added states infeasible; its ``lower_bound`` says that every level
below it is (``lower_bound_reason`` how).  The selection JSON's ``proof`` block records that
bound with what it holds for -- the SHA-256 of the engine file's bytes and of the scoring
settings (:func:`settings_sha256`: every field of :meth:`~selector.spec.ScoringSpec.to_dict`
and the tool's version) -- and the incumbent, the feasible set found (names per delay).  A
later run on the same engine file and settings (:func:`read_proof`) starts its exact scans at
that level and takes the incumbent as its upper bound: levels are never scanned twice, and a
long proof can be spread over several runs, or handed to a cluster.  A proof recorded for
other bytes or other settings is refused (one line naming the file and the field).
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass
from typing import Mapping

from .._version import __version__
from ..errors import InputError
from ..files import read_text

__all__ = ["Proof", "proof_record", "read_proof", "settings_sha256"]


def settings_sha256(spec) -> str:
    """The identity of what a proof holds for: SHA-256 of the scoring settings (as in the
    JSON) and the tool's version (a scoring change is a new version)."""
    text = json.dumps({"settings": spec.to_dict(), "version": __version__}, sort_keys=True,
                      default=str)
    return hashlib.sha256(text.encode()).hexdigest()


@dataclass(frozen=True)
class Proof:
    """A previous run's proof, checked against this run.

    Attributes
    ----------
    path : str
        The JSON file it was read from.
    start : int
        Every level below it was proven infeasible (the recorded ``lower_bound``).
    incumbent : mapping or None
        Delay label -> approximant name of the feasible set found (None: none).
    reason : str
        How the previous run proved ``start`` (its ``lower_bound_reason``).
    """

    path: str
    start: int
    incumbent: Mapping[str, str] | None
    reason: str

    @property
    def excluded_by(self) -> str:
        """What proved the levels below ``start``, said in the new result."""
        return f"the run recorded in {self.path}"


def proof_record(selection, engine_sha256: str | None) -> dict:
    """The ``proof`` block of a selection JSON (``docs/json.md``)."""
    return {"engine_sha256": engine_sha256, "settings_sha256": settings_sha256(selection.spec),
            "lower_bound": selection.lower_bound,
            "lower_bound_reason": selection.lower_bound_reason,
            "incumbent": dict(selection.names) if selection.feasible else None}


def read_proof(path: str, engine_sha256: str | None, spec) -> Proof:
    """The proof recorded in the selection JSON ``path``, for the engine file whose bytes have
    ``engine_sha256`` and the settings ``spec``; a one-line :class:`~selector.errors.InputError`
    naming the file and the field when it holds for something else (or is no such record)."""
    try:
        doc = json.loads(read_text(path))
    except ValueError as exc:
        raise InputError(f"{path}: not a selection JSON ({exc})") from None
    except (InputError, OSError) as exc:   # no such file, a folder...: say what it was to be
        what = f"{path}: {exc.strerror}" if isinstance(exc, OSError) and exc.strerror else exc
        raise InputError(f"the proof to resume from cannot be read: {what}") from None
    proof = doc.get("proof") if isinstance(doc, dict) else None
    if not isinstance(proof, dict):
        raise InputError(f"{path}: field 'proof' missing: not the selection JSON of a run "
                         "(of a version that records its proof)")
    if engine_sha256 is None:
        raise InputError(f"{path}: field 'proof.engine_sha256' cannot be checked: the engine "
                         "is not a readable file")
    if proof.get("engine_sha256") != engine_sha256:
        raise InputError(f"{path}: field 'proof.engine_sha256' is "
                         f"{str(proof.get('engine_sha256'))[:12]}..., this engine file's is "
                         f"{engine_sha256[:12]}...: the proof is of another engine file")
    if proof.get("settings_sha256") != settings_sha256(spec):
        raise InputError(f"{path}: field 'proof.settings_sha256' differs from this run's: the "
                         "proof was made with other scoring settings (or another tool version; "
                         "compare the file's fmax_hz, tolerance, metric, ... with this run's)")
    start = proof.get("lower_bound")
    if not (isinstance(start, int) and not isinstance(start, bool) and start >= 0):
        raise InputError(f"{path}: field 'proof.lower_bound' must be a whole number >= 0, "
                         f"got {start!r}")
    inc = proof.get("incumbent")
    if inc is not None and not (isinstance(inc, dict) and
                                all(isinstance(k, str) and isinstance(v, str)
                                    for k, v in inc.items())):
        raise InputError(f"{path}: field 'proof.incumbent' must map delay names to approximant "
                         "names, or be null")
    return Proof(path=str(path), start=start, incumbent=inc,
                 reason=str(proof.get("lower_bound_reason", "")))
