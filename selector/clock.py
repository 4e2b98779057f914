"""The wall-time budget of a run shared by its phases (``--time-limit`` bounds the whole run).

A phase that may be cut short runs inside :func:`within` (a deadline in force for the
enclosed code); long loops of the kernels call :func:`check` between steps, which raises
:class:`TimeUp` once the deadline has passed.  Outside :func:`within` :func:`check` does
nothing, so the kernels cost the same when no limit is set.  The caller catches
:class:`TimeUp` and says which phase was cut and what that leaves unproven.

Examples
--------
>>> with within(0.0, "stability verdict"):
...     try:
...         check()
...     except TimeUp as exc:
...         print(exc.phase)
stability verdict
>>> check()             # no deadline in force: nothing happens
"""

from __future__ import annotations

import contextlib
import time
from dataclasses import dataclass

__all__ = ["TimeUp", "Deadline", "within", "check", "remaining", "phase"]


class TimeUp(Exception):
    """The deadline of the phase ``phase`` passed before it finished."""

    def __init__(self, phase: str):
        super().__init__(f"{phase}: the time limit was reached")
        self.phase = phase


@dataclass(frozen=True)
class Deadline:
    """A phase's deadline: ``at`` (``time.perf_counter()`` seconds) and its name."""

    at: float
    phase: str


_STACK: list[Deadline] = []


@contextlib.contextmanager
def within(seconds: float | None, phase: str):
    """Run the enclosed code with a deadline ``seconds`` from now (None: no deadline; an inner
    deadline never extends an outer one)."""
    if seconds is None:
        yield None
        return
    at = time.perf_counter() + max(0.0, float(seconds))
    if _STACK:
        at = min(at, _STACK[-1].at)
    d = Deadline(at, phase)
    _STACK.append(d)
    try:
        yield d
    finally:
        _STACK.remove(d)


def phase() -> str | None:
    """The name of the innermost deadline's phase (None: none in force)."""
    return None if not _STACK else _STACK[-1].phase


def remaining() -> float | None:
    """Seconds left before the innermost deadline (None: none in force)."""
    return None if not _STACK else _STACK[-1].at - time.perf_counter()


def check() -> None:
    """Raise :class:`TimeUp` when the innermost deadline has passed."""
    if _STACK and time.perf_counter() > _STACK[-1].at:
        raise TimeUp(_STACK[-1].phase)
