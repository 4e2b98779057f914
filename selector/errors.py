"""Exceptions of the tool.

Every error a user can cause is a :class:`SelectorError` whose ``str`` is one line that names
where the problem is (file, equation, term).  The CLI prints that line and exits with
``exit_code``; it never shows a traceback for these.
"""

from __future__ import annotations


class SelectorError(Exception):
    """Base class: a one-line, user-facing error."""

    exit_code = 2


class ModelError(SelectorError):
    """A defect of an engine file or matrix model.

    Parameters
    ----------
    message : str
        What is wrong, in one line.
    file, equation, term : str, optional
        Where: the file, the equation name (or YAML key) and the offending term.
    """

    def __init__(self, message: str, *, file: str | None = None,
                 equation: str | None = None, term: str | None = None):
        self.message = message
        self.file = file
        self.equation = equation
        self.term = term
        super().__init__(self._format())

    def _format(self) -> str:
        where = []
        if self.file:
            where.append(str(self.file))
        if self.equation:
            where.append(f"equation '{self.equation}'")
        if self.term:
            where.append(f"term '{self.term}'")
        text = " ".join(self.message.split())
        return f"{': '.join(where)}: {text}" if where else text


class InputError(SelectorError):
    """Bad command-line arguments, sweep or lock file."""


class NumericalError(SelectorError):
    """Numerical trouble that makes a result untrustworthy (singular matrix, ill conditioning)."""

    exit_code = 3
