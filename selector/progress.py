"""Progress of the long phases (band fits, the search, root finding, batch variants), on stderr.

The library takes a :class:`Progress` object (or ``True``/``False``, read by
:func:`as_progress`), opens one :meth:`Progress.task` per phase and ticks it; it never prints
otherwise.  How a task shows is the object's *mode*:

``"auto"``
    a tqdm bar when the stream is a terminal, nothing otherwise;
``"always"``
    a tqdm bar in a terminal, else one status line every ``interval`` seconds (CI logs);
``"never"``
    nothing.

Every task also records its wall time (:attr:`Progress.timings`), whatever the mode, so a
caller can show the time per phase (the CLI's ``-v``) without the phases printing anything.
A bar or a status line appears only for a task still running after ``delay`` seconds.

A task may have stages (:meth:`Task.stage`: the search's levels, each with its number of
combinations as the total, so the bar has an ETA) and a *horizon* (``limit``: the time limit
of the phase, shown as the time left of it); the status lines say the same as the bar:
``progress: search (level 5): 1200/5000 combinations, 24 %, ETA 12 s, 48 s of the 60 s time
limit left``.

Examples
--------
>>> import io
>>> p = Progress("always", stream=io.StringIO(), interval=0, delay=0)
>>> with p.task("search", total=3, unit="level") as t:
...     t.update(2)
>>> p.stream.getvalue().splitlines()[0].split(", ETA")[0]
'progress: search: 2/3 level, 67 %'
>>> [name for name, seconds in p.timings]
['search']
"""

from __future__ import annotations

import sys
import time

__all__ = ["MODES", "Progress", "Task", "as_progress"]

#: The modes of :class:`Progress`.
MODES = ("auto", "always", "never")


def _isatty(stream) -> bool:
    try:
        return bool(stream.isatty())
    except (AttributeError, ValueError, OSError):       # closed, or no such method
        return False


class Progress:
    """How the long phases report, and their recorded wall times.

    Parameters
    ----------
    mode : {"auto", "always", "never"}
    stream : file, optional
        Where bars and status lines go (default ``sys.stderr`` at the time of each task).
    interval : float
        Seconds between two status lines (mode ``always`` without a terminal).
    delay : float
        A task shorter than this shows nothing.

    Examples
    --------
    >>> p = Progress("never")
    >>> with p.task("band fits", total=2, unit="delay") as t:
    ...     t.update()
    >>> p.timings[0][0]
    'band fits'
    """

    def __init__(self, mode: str = "auto", stream=None, *, interval: float = 10.0,
                 delay: float = 2.0):
        if mode not in MODES:
            raise ValueError(f"progress mode must be one of {', '.join(MODES)}, got {mode!r}")
        self.mode, self._stream = mode, stream
        self.interval, self.delay = float(interval), float(delay)
        self.timings: list[tuple[str, float]] = []

    @property
    def stream(self):
        return sys.stderr if self._stream is None else self._stream

    def task(self, desc: str, total: int | None = None, unit: str = "it", *,
             limit: float | None = None, of: float | None = None) -> "Task":
        """A phase named ``desc`` (``total`` steps of ``unit``, None: unknown; ``limit``: its
        time limit in seconds, the bar's horizon; ``of``: the run's time limit that ``limit``
        is a share of); a context manager, closed at the end of the block."""
        return Task(self, desc, total, unit, limit=limit, of=of)

    def __repr__(self) -> str:
        return f"Progress({self.mode!r})"


def as_progress(progress) -> Progress:
    """The :class:`Progress` of a library argument: a Progress as is; ``True``: ``"auto"``;
    ``False`` or None: ``"never"``.

    Examples
    --------
    >>> as_progress(False).mode, as_progress(True).mode
    ('never', 'auto')
    """
    if isinstance(progress, Progress):
        return progress
    return Progress("auto" if progress else "never")


class Task:
    """One phase of a :class:`Progress`: ``update(n)`` per step, ``close()`` at the end."""

    def __init__(self, owner: Progress, desc: str, total: int | None, unit: str, *,
                 limit: float | None = None, of: float | None = None):
        self.owner, self.desc, self.total, self.unit = owner, desc, total, unit
        self.of = of
        self.limit = limit if limit is not None and limit > 0 and limit != float("inf") \
            else None
        self.n = 0
        self.label = ""
        self._t0 = self._last = self._stage_t0 = time.monotonic()
        self._bar = None
        self._lines = False
        self._closed = False
        stream = owner.stream
        tty = _isatty(stream)
        if owner.mode != "never" and tty:
            from tqdm import tqdm                          # lazy: only when a bar is wanted
            self._bar = tqdm(total=total, desc=desc, unit=unit, file=stream, leave=False,
                             delay=owner.delay)
        elif owner.mode == "always":
            self._lines = True
            self._last = self._t0 + owner.delay - owner.interval    # first line after delay

    def stage(self, label: str, total: int | None = None) -> None:
        """A new stage of the phase (``"level 5"``) of ``total`` steps: the count restarts,
        the bar shows the stage's total and its ETA."""
        self.label, self.total, self.n = label, total, 0
        self._stage_t0 = time.monotonic()
        if self._bar is not None:
            self._bar.reset(total=total)
            self._bar.set_description(self._title(), refresh=False)
            self._postfix()

    def _title(self) -> str:
        return f"{self.desc} ({self.label})" if self.label else self.desc

    def _left(self) -> str:
        """The time left of the limit (the horizon), '' without one."""
        if self.limit is None:
            return ""
        left = max(self.limit - (time.monotonic() - self._t0), 0.0)
        if self.of is not None and abs(self.of - self.limit) > 1e-9 * self.of:
            return (f"{left:.0f} s left of its {self.limit:.3g} s share of the {self.of:g} s "
                    "time limit")
        return f"{left:.0f} s of the {self.limit:g} s time limit left"

    def _postfix(self) -> None:
        if self._bar is not None and self.limit is not None:
            self._bar.set_postfix_str(self._left(), refresh=False)

    def update(self, n: int = 1) -> None:
        """``n`` more steps done."""
        self.n += n
        if self._bar is not None:
            self._postfix()
            self._bar.update(n)
        elif self._lines:
            now = time.monotonic()
            if now - self._last >= self.owner.interval:
                self._last = now
                self._line()

    def status(self) -> str:
        """What the bar shows, as one line: done/total, percentage and ETA when the total is
        known, the time left of the limit when there is one."""
        parts = [f"{self.n}/{self.total} {self.unit}" if self.total is not None else
                 f"{self.n} {self.unit}"]
        if self.total:
            parts.append(f"{100 * self.n / self.total:.0f} %")
            spent = time.monotonic() - self._stage_t0
            if 0 < self.n < self.total and spent > 0:
                parts.append(f"ETA {(self.total - self.n) * spent / self.n:.0f} s")
        if self.limit is not None:
            parts.append(self._left())
        return ", ".join(parts)

    def _line(self, end: str = "") -> None:
        print(f"progress: {self._title()}: {self.status()}{end}", file=self.owner.stream,
              flush=True)

    def close(self) -> None:
        """End the phase (its wall time goes to the owner's ``timings``); idempotent."""
        if self._closed:
            return
        self._closed = True
        elapsed = time.monotonic() - self._t0
        self.owner.timings.append((self.desc, elapsed))
        if self._bar is not None:
            self._bar.close()
        elif self._lines and elapsed >= self.owner.delay:
            self._line(", done")

    def __enter__(self) -> "Task":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
