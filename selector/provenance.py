"""Provenance of an output file: which tool version wrote it, when, and from which inputs.

Every selection JSON, lock file and report carries one :class:`Provenance` record (issue 15):
the tool's version (:data:`selector.__version__`), the UTC time of writing, and the SHA-256
digest of each input file (the engine file; the sweep file of a batch study), so a reader can
tell whether a result still belongs to the file beside it.  A floor-1 module: it imports nothing
of the tool but its version, so the lock (floor 8), the selection result (floor 6) and the
report writer (floor 7) share it.

JSON form (``Provenance.to_dict``)::

    {"tool": "selector", "version": "0.3.0", "created_utc": "2026-12-18T20:40:00Z",
     "inputs": [{"role": "engine", "path": "engines/gas_generator.yaml",
                 "sha256": "3f5c..."}]}

``sha256`` is null when the input is no readable file (an engine built in
memory).
"""

from __future__ import annotations

import datetime as _dt
import hashlib
import os
from dataclasses import dataclass
from typing import Mapping

from ._version import __version__
from .files import MAX_INPUT_BYTES, is_stdio, stdin_sha256

__all__ = ["Provenance", "InputFile", "file_sha256", "TOOL"]

TOOL = "selector"


def file_sha256(path: str | os.PathLike | None) -> str | None:
    """Hex SHA-256 of a file's bytes; for ``-``, of what was read from standard input
    (:func:`selector.files.stdin_sha256`); None when ``path`` is empty or not a readable regular
    file (an engine built in memory), or nothing was read from standard input.

    Examples
    --------
    >>> file_sha256(None) is None
    True
    >>> len(file_sha256(__file__))
    64
    """
    if not path:
        return None
    if is_stdio(path):
        return stdin_sha256()
    try:
        if not os.path.isfile(path) or os.path.getsize(path) > MAX_INPUT_BYTES:
            return None
        with open(path, "rb") as fh:
            return hashlib.file_digest(fh, "sha256").hexdigest()
    except OSError:
        return None


def _source_date() -> _dt.datetime | None:
    """``$SOURCE_DATE_EPOCH`` as a UTC time (None: unset or not a whole number of seconds)."""
    value = os.environ.get("SOURCE_DATE_EPOCH", "").strip()
    if not value.isdigit() or len(value) > 12:
        return None
    return _dt.datetime.fromtimestamp(int(value), _dt.timezone.utc)


@dataclass(frozen=True)
class InputFile:
    """One input of a result: its role (``engine``, ``sweep``, ``variant``), path as given,
    and SHA-256 (None: not a readable file)."""

    role: str
    path: str
    sha256: str | None

    def to_dict(self) -> dict:
        return {"role": self.role, "path": self.path, "sha256": self.sha256}


@dataclass(frozen=True)
class Provenance:
    """Who wrote a result, when, from what.

    Attributes
    ----------
    version : str
        :data:`selector.__version__` of the writing tool.
    created_utc : str
        ISO 8601 time of writing, UTC, seconds (``2026-12-18T20:40:00Z``).
    inputs : tuple of InputFile
    tool : str
        ``"selector"``.

    Examples
    --------
    >>> p = Provenance.of(engine="engines/gas_generator.yaml")
    >>> p.version == __version__ and p.inputs[0].role == "engine"
    True
    >>> sorted(p.to_dict())
    ['created_utc', 'inputs', 'tool', 'version']
    """

    version: str
    created_utc: str
    inputs: tuple[InputFile, ...] = ()
    tool: str = TOOL

    @classmethod
    def of(cls, engine: str | os.PathLike | None = None, sweep: str | os.PathLike | None = None,
           *, variants: Mapping[str, str] | None = None,
           now: _dt.datetime | None = None) -> "Provenance":
        """The provenance of a result written now from these input files (digests read now).

        Parameters
        ----------
        engine, sweep : path, optional
            The engine file; the sweep file of a batch study.
        variants : mapping name -> path, optional
            The engine files of a batch of files (role ``variant:<name>``).
        now : datetime, optional
            The time to record; default ``$SOURCE_DATE_EPOCH`` (seconds since 1970, the
            reproducible-builds convention: regenerated results then differ only where the
            results do), else the current UTC time.
        """
        inputs = []
        if engine is not None:
            inputs.append(InputFile("engine", str(engine), file_sha256(engine)))
        if sweep is not None:
            inputs.append(InputFile("sweep", str(sweep), file_sha256(sweep)))
        for name, path in (variants or {}).items():
            inputs.append(InputFile(f"variant:{name}", str(path), file_sha256(path)))
        t = (now or _source_date() or _dt.datetime.now(_dt.timezone.utc)).astimezone(
            _dt.timezone.utc)
        return cls(__version__, t.strftime("%Y-%m-%dT%H:%M:%SZ"), tuple(inputs))

    def digest(self, role: str = "engine") -> str | None:
        """The SHA-256 recorded for the input of ``role`` (None: none recorded)."""
        return next((i.sha256 for i in self.inputs if i.role == role), None)

    def to_dict(self) -> dict:
        return {"tool": self.tool, "version": self.version, "created_utc": self.created_utc,
                "inputs": [i.to_dict() for i in self.inputs]}

