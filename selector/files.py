"""Writing the tool's output files: JSON numbers, and atomic text writes.

Every result file (selection JSON, lock, CSV, report) is written to a temporary file in the same
directory and renamed over the target, so a concurrent reader (a CI job, a watcher) sees the old
file or the new one, never an empty or half-written one.
"""

from __future__ import annotations

import math
import os
import tempfile
from pathlib import Path

__all__ = ["json_number", "write_text"]


def json_number(x: float):
    """JSON has no inf/nan: an unbounded value (pole on the axis) is written as null.

    Examples
    --------
    >>> json_number(0.5), json_number(float("inf"))
    (0.5, None)
    """
    return float(x) if math.isfinite(x) else None


def write_text(path: str | os.PathLike, text: str) -> Path:
    """Write ``text`` to ``path`` atomically (temporary file in the same directory, then rename).

    Examples
    --------
    >>> write_text("/tmp/selector-doc.txt", "hello\\n")                  # doctest: +SKIP
    PosixPath('/tmp/selector-doc.txt')
    """
    path = Path(path)
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent or ".")
    except OSError as exc:              # name the file the user asked for, not the temporary
        raise OSError(exc.errno, exc.strerror, str(path)) from None
    try:
        with os.fdopen(fd, "w", encoding="utf-8", newline="") as fh:
            fh.write(text)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise
    return path
