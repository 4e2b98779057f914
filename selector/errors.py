"""Exceptions of the tool, and the exit codes of the command line.

Every error a user can cause is a :class:`SelectorError` whose ``str`` is one line that names
where the problem is (file, equation or field, term).  The CLI prints that line and exits with
``exit_code``; it never shows a traceback for these.

Exit codes (:data:`EXIT_CODES`): 0 ok; 1 infeasible, or a lock check failed; 2 bad input
(files, flags, an output path that cannot be written, a lost cluster); 3 numerical trouble;
4 an internal error (a bug: one line asking for a report, the traceback under ``--debug``).
"""

from __future__ import annotations

import reprlib

_REPR = reprlib.Repr()                      # keyword arguments only from Python 3.12
_REPR.maxlevel = 2
_REPR.maxtuple = _REPR.maxlist = _REPR.maxarray = _REPR.maxdict = 4
_REPR.maxset = _REPR.maxfrozenset = _REPR.maxdeque = 4
_REPR.maxstring = _REPR.maxlong = _REPR.maxother = 40


#: What each exit code of the command line means.
EXIT_CODES = {0: "ok", 1: "infeasible, or the lock check failed", 2: "bad input",
              3: "numerical trouble", 4: "internal error"}
EXIT_OK, EXIT_FAILED, EXIT_INPUT, EXIT_NUMERICAL, EXIT_INTERNAL = range(5)


def show_value(value) -> str:
    """A user's value for a one-line message: truncated, never expanded (a YAML alias bomb or a
    5,000-digit integer prints in a few dozen characters).

    Examples
    --------
    >>> show_value([[1, 2, 3, 4, 5, 6]] * 3)
    '[[1, 2, 3, 4, ...], [1, 2, 3, 4, ...], [1, 2, 3, 4, ...]]'
    """
    try:
        return _REPR.repr(value)
    except Exception:                       # a hostile __repr__: say what it is, not what it says
        return f"<{type(value).__name__}>"


def listed(names, limit: int = 8, empty: str = "none") -> str:
    """Names for a one-line message: the first ``limit``, then how many more.

    Examples
    --------
    >>> listed(["a", "b", "c"], limit=2), listed([])
    ('a, b and 1 more', 'none')
    """
    names = list(names)
    more = f" and {len(names) - limit} more" if len(names) > limit else ""
    return ", ".join(names[:limit]) + more if names else empty


def _escapes() -> dict[int, str]:
    table = {}
    for c in [*range(0x20), 0x7F, *range(0x80, 0xA0), 0x2028, 0x2029]:
        table[c] = {0x09: "\\t", 0x0A: "\\n", 0x0D: "\\r"}.get(
            c, f"\\x{c:02x}" if c < 0x100 else f"\\u{c:04x}")
    return table


_ESCAPES = _escapes()


def printable(text, keep: str = "") -> str:
    r"""``text`` with its control characters (C0, DEL, C1, the Unicode line and paragraph
    separators) escaped: a name or path quoted in a message can neither retitle a terminal
    (ESC, BEL) nor split a one-line message (a newline).  ``keep``: control characters left as
    they are (a report's newlines).

    Examples
    --------
    >>> printable("eq\x1b]0;pwned\x07 in a\nb.yaml")
    'eq\\x1b]0;pwned\\x07 in a\\nb.yaml'
    >>> printable("a\x1b\nb", keep="\n")
    'a\\x1b\nb'
    """
    table = {c: e for c, e in _ESCAPES.items() if chr(c) not in keep} if keep else _ESCAPES
    return str(text).translate(table)


def control_character(text: str, allowed: str = "") -> str | None:
    r"""The first control character of ``text`` as :func:`printable` escapes it, those in
    ``allowed`` aside; None when there is none (names shown in a report are checked with it).

    Examples
    --------
    >>> control_character("lag\x1b]0;T\x07"), control_character("a\nb", allowed="\n")
    ('\\x1b', None)
    """
    return next((_ESCAPES[ord(c)] for c in text if ord(c) in _ESCAPES and c not in allowed),
                None)


MESSAGE_LIMIT = 400
"""Longest message text of a :class:`ModelError` (the location is cut separately)."""


def _short(text, limit: int = 80) -> str:
    """A location (equation name, term) cut to ``limit`` characters for a one-line message."""
    text = " ".join(str(text).split())
    return text if len(text) <= limit else text[:limit - 3] + "..."


class SelectorError(Exception):
    """Base class: a one-line, user-facing error."""

    exit_code = 2


class ModelError(SelectorError):
    """A defect of an engine file or matrix model.

    Parameters
    ----------
    message : str
        What is wrong, in one line.
    file, equation, field, term : str, optional
        Where: the file, the equation (by its name) or the field (a key of the file, as a
        path: ``delays.tau22``, ``selection.tolerance``; an array of a matrix file), and the
        offending term.  One of ``equation`` and ``field``.
    """

    def __init__(self, message: str, *, file: str | None = None,
                 equation: str | None = None, field: str | None = None,
                 term: str | None = None):
        self.message = message
        self.file = file
        self.equation = equation
        self.field = field
        self.term = term
        super().__init__(self._format())

    def _format(self) -> str:
        where = []
        if self.file:
            where.append(str(self.file))
        if self.field:
            where.append(f"field '{_short(self.field)}'")
        elif self.equation:
            where.append(f"equation '{_short(self.equation)}'")
        if self.term:
            where.append(f"term '{_short(self.term)}'")
        # names quoted from a file may be arbitrarily long: the line stays readable
        text = _short(self.message, MESSAGE_LIMIT)
        return f"{': '.join(where)}: {text}" if where else text


class InputError(SelectorError):
    """Bad command-line arguments, sweep or lock file."""


class NumericalError(SelectorError):
    """Numerical trouble that makes a result untrustworthy (singular matrix, ill conditioning)."""

    exit_code = 3


class SettingError(InputError):
    """A scoring or search setting with a bad value.

    The message speaks the library's vocabulary, ``file: block.field: problem`` (e.g.
    ``engines/x.yaml: selection.tolerance: must be a fraction in (0, 1) ...``), or
    ``field: problem`` for a value given directly from Python; :mod:`selector.commands` names
    the command-line flag instead of the field when the value came from a flag.

    Parameters
    ----------
    field : str
        The setting's name (``fmax``, ``tolerance`` ...).
    problem : str
        What is wrong with it, in one line.
    file : str, optional
        The file the value came from (engine file, sweep file, lock file).
    block : str, optional
        The file's block holding the settings (``selection``, ``settings``).
    """

    def __init__(self, field: str, problem: str, *, file: str | None = None,
                 block: str | None = None):
        self.field, self.problem, self.file, self.block = field, " ".join(problem.split()), \
            file, block
        where = f"{block}.{field}" if block else field
        super().__init__(f"{file}: {where}: {self.problem}" if file else f"{where}: {self.problem}")


class ClusterError(SelectorError):
    """A distributed batch run lost its Dask scheduler or every worker (or timed out).

    Attributes
    ----------
    finished : tuple
        The results of the variants that were done before
        (:class:`selector.batch.runner.VariantResult`).
    pending : tuple of str
        The names of the variants that were not.
    """

    def __init__(self, message: str, *, finished: tuple = (), pending: tuple = ()):
        self.finished, self.pending = tuple(finished), tuple(pending)
        super().__init__(" ".join(message.split()))
