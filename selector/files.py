"""The tool's files: bounded reads of input files, atomic writes of output files, and the checks
of output paths that run before the work starts.

One concept: the files a run reads and writes, and the rules that keep them whole.

Writing
-------
Every result file (selection JSON, lock, CSV, report, figures, exported matrices) is written to
a temporary file in the same directory and renamed over the target (:func:`atomic_output`), so
a concurrent reader (a CI job, a watcher) sees the old file or the new one, never an empty or
half-written one, and a full disk leaves the old file in place.  The rename replaces a symbolic
link *inside* an output directory instead of writing through it (``--plots DIR`` never
overwrites a file outside ``DIR``); a path the user names directly is resolved first, so
``--json results/latest.json`` -> ``run-7.json`` updates the file the link points to.  A target
that is not a regular file (``/dev/null``, ``/dev/stdout``, a FIFO) cannot be replaced and is
written directly.

Output paths
------------
One rule for every output (``--json``, ``--csv``, ``--export``, ``--lock``, ``--plots``,
``--report``, ``show --save-model``): missing parent directories are created when the file is
written (:func:`make_parents`), and :func:`check_output_path` / :func:`check_output_dir` check
before the work that they can be (the nearest existing ancestor takes a new directory);
:func:`refuse_overwriting`: no output names an input or another output.

Reading
-------
:func:`read_text` reads at most :data:`MAX_INPUT_BYTES` and decodes UTF-8, so a corrupt or
enormous input is a one-line error, not a ``UnicodeDecodeError`` or an exhausted memory.

Standard streams
----------------
The path :data:`STDIO` (``-``) reads standard input (:func:`read_text`, same limits) and
writes standard output (:func:`atomic_output`, only where :func:`check_output_path` was told
``stdout=True``: one output at most can take the stream).
"""

from __future__ import annotations

import errno
import hashlib
import json
import math
import os
import stat
import sys
import tempfile
from contextlib import contextmanager
from pathlib import Path

from .errors import InputError

__all__ = ["json_number", "write_text", "write_bytes", "atomic_output", "read_text",
           "check_output_path", "check_output_dir", "refuse_overwriting", "make_parents", "is_stdio",
           "MAX_INPUT_BYTES", "STDIO", "json_text", "stdin_sha256"]

#: The path that means standard input (reading) or standard output (writing).
STDIO = "-"


def is_stdio(path) -> bool:
    """True for the path ``-`` (standard input or output).

    Examples
    --------
    >>> is_stdio("-"), is_stdio("./-"), is_stdio(None)
    (True, False, False)
    """
    return path is not None and os.fspath(path) == STDIO

#: Largest input file (engine, sweep, lock) the tool reads: a 3,000-variable engine is 0.2 MB.
MAX_INPUT_BYTES = 64 * 2 ** 20


def json_number(x: float):
    """JSON has no inf/nan: an unbounded value (pole on the axis) is written as null.

    Examples
    --------
    >>> json_number(0.5), json_number(float("inf"))
    (0.5, None)
    """
    return float(x) if math.isfinite(x) else None


def json_text(data, indent: int = 2) -> str:
    """``json.dumps(data, indent=indent)``, but a list of numbers (or strings) on one line.

    Step responses and curves are arrays of thousands of numbers: one per line made the
    selection JSON ten times longer to read and to diff.

    Examples
    --------
    >>> print(json_text({"t": [0.0, 0.5], "rows": [{"a": 1}]}))
    {
      "t": [0.0, 0.5],
      "rows": [
        {
          "a": 1
        }
      ]
    }
    """
    def scalar(x):
        return x is None or isinstance(x, (bool, int, float, str))

    def enc(obj, level: int) -> str:
        pad, inner = " " * (indent * level), " " * (indent * (level + 1))
        if isinstance(obj, dict):
            if not obj:
                return "{}"
            return "{\n" + ",\n".join(f"{inner}{json.dumps(str(k))}: {enc(v, level + 1)}"
                                       for k, v in obj.items()) + f"\n{pad}}}"
        if isinstance(obj, (list, tuple)):
            if all(scalar(x) for x in obj):
                return json.dumps(list(obj))
            return "[\n" + ",\n".join(f"{inner}{enc(v, level + 1)}" for v in obj) + f"\n{pad}]"
        return json.dumps(obj)

    return enc(data, 0)


# --- reading ----------------------------------------------------------------------------------
_STDIN_SHA256: list[str] = []       # standard input can be read once: its digest, once read


def stdin_sha256() -> str | None:
    """SHA-256 of what :func:`read_text` read from standard input (None: nothing read), for the
    provenance of an engine given as ``-``."""
    return _STDIN_SHA256[-1] if _STDIN_SHA256 else None


def read_text(path: str | os.PathLike, *, limit: int = MAX_INPUT_BYTES) -> str:
    """The UTF-8 text of an input file, at most ``limit`` bytes.

    ``path`` ``-`` reads standard input (its digest is kept: :func:`stdin_sha256`).

    Raises
    ------
    OSError
        The file cannot be read (missing, a directory, no permission).
    ValueError
        One line: larger than ``limit``, or not UTF-8 (the first bad byte and its offset).

    Examples
    --------
    >>> read_text("engines/gas_generator.yaml").splitlines()[17]
    'name: gas-generator'
    """
    if is_stdio(path):                      # '-': standard input, the same bound
        stream = sys.stdin
        if stream is None:
            raise OSError(errno.EBADF, "no standard input", STDIO)
        data = stream.buffer.read(limit + 1) if hasattr(stream, "buffer") else \
            stream.read(limit + 1).encode("utf-8")
        _STDIN_SHA256.append(hashlib.sha256(data).hexdigest())
    else:
        with open(path, "rb") as fh:
            data = fh.read(limit + 1)
    if len(data) > limit:
        raise ValueError(f"larger than {limit // 2 ** 20} MiB; not an input file of this tool")
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ValueError(f"not UTF-8 text (byte 0x{data[exc.start]:02x} at offset "
                         f"{exc.start})") from None


# --- writing ----------------------------------------------------------------------------------
def _direct(path: Path, follow_symlinks: bool = True) -> bool:
    """True for an existing target that is not a regular file (device, FIFO, socket); a
    symbolic link not to be followed is never one (it is replaced)."""
    try:
        mode = os.stat(path, follow_symlinks=follow_symlinks).st_mode
    except OSError:
        return False
    return not (stat.S_ISREG(mode) or stat.S_ISDIR(mode) or stat.S_ISLNK(mode))


@contextmanager
def atomic_output(path: str | os.PathLike, mode: str = "w", *, follow_symlinks: bool = True):
    """A file object whose content replaces ``path`` atomically when the block ends cleanly.

    The data go to a temporary file in the target's directory, are flushed to disk and renamed
    over ``path``; on any error the temporary file is removed and ``path`` is untouched.
    ``follow_symlinks=False`` (files inside an output directory) replaces a symbolic link, FIFO
    or device named ``path`` instead of writing where it points (or blocking on it); with
    ``follow_symlinks`` such a target is refused (OSError), except the null device and a stream
    behind ``/proc`` (``/dev/stdout``), which are written directly.  Errors are :class:`OSError` naming ``path``.
    ``path`` ``-`` is standard output (not atomic: a stream).

    Parameters
    ----------
    path : path
    mode : {"w", "wb"}
        Text (UTF-8, newlines as given) or bytes.

    Examples
    --------
    >>> with atomic_output(tmp / "figure.bin", "wb") as fh:
    ...     n = fh.write(b"figure")
    >>> (tmp / "figure.bin").read_bytes()
    b'figure'
    """
    if mode not in ("w", "wb"):
        raise ValueError(f"mode must be 'w' or 'wb', got {mode!r}")
    if is_stdio(path):                      # '-': standard output, written as it comes
        stream = sys.stdout.buffer if mode == "wb" else sys.stdout
        yield stream
        stream.flush()
        return
    path = Path(path)
    target = Path(os.path.realpath(path)) if follow_symlinks else path
    if target.is_dir() and not target.is_symlink():
        raise IsADirectoryError(errno.EISDIR, os.strerror(errno.EISDIR), str(path))
    text = dict(encoding="utf-8", newline="") if mode == "w" else {}
    proc = follow_symlinks and str(target).startswith("/proc/")
    if follow_symlinks and not proc and special_kind(target):
        # a FIFO would block, a device be written through: never opened (the null device is)
        raise OSError(errno.EINVAL, f"not a regular file ({special_kind(target)})", str(path))
    if follow_symlinks and (_direct(target) or proc):
        # nothing to replace atomically (/dev/null, a pipe behind /dev/stdout)
        try:
            with open(target, mode, **text) as fh:
                yield fh
        except OSError as exc:
            raise OSError(exc.errno, exc.strerror, str(path)) from None
        return
    try:
        make_parents(target)                # the one rule of every output: parents created
        fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp",
                                   dir=target.parent or ".")
    except OSError as exc:              # name the file the user asked for, not the temporary
        raise OSError(exc.errno, exc.strerror, str(path)) from None
    try:
        with os.fdopen(fd, mode, **text) as fh:
            yield fh
            fh.flush()
            os.fsync(fh.fileno())
        os.chmod(tmp, _mode_for(target))
        os.replace(tmp, target)
    except BaseException as exc:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        if isinstance(exc, OSError) and exc.filename != str(path):
            raise OSError(exc.errno, exc.strerror, str(path)) from None
        raise


def _mode_for(target: Path) -> int:
    """The permissions of the file being replaced, or what ``open()`` would give a new one
    (``mkstemp`` makes its files private)."""
    try:
        return stat.S_IMODE(os.stat(target).st_mode)
    except OSError:
        return 0o666 & ~_UMASK


_UMASK = os.umask(0)                    # read once, at import (os.umask is the only getter)
os.umask(_UMASK)


def write_text(path: str | os.PathLike, text: str, *, follow_symlinks: bool = True) -> Path:
    """Write ``text`` to ``path`` atomically (:func:`atomic_output`).

    Examples
    --------
    >>> write_text(tmp / "note.txt", "hello\\n").read_text()
    'hello\\n'
    """
    with atomic_output(path, "w", follow_symlinks=follow_symlinks) as fh:
        fh.write(text)
    return Path(path)


def write_bytes(path: str | os.PathLike, data: bytes, *, follow_symlinks: bool = True) -> Path:
    """Write ``data`` to ``path`` atomically (:func:`atomic_output`)."""
    with atomic_output(path, "wb", follow_symlinks=follow_symlinks) as fh:
        fh.write(data)
    return Path(path)


# --- output paths, checked before the work ----------------------------------------------------
_KINDS = ((stat.S_ISFIFO, "a FIFO (named pipe)"), (stat.S_ISSOCK, "a socket"),
          (stat.S_ISBLK, "a block device"), (stat.S_ISCHR, "a character device"))


def special_kind(path, follow_symlinks: bool = True) -> str | None:
    """What ``path`` is when it exists and is neither a regular file, a directory nor the null
    device (``"a FIFO (named pipe)"`` ...); None otherwise (also for a missing path, a
    symbolic link not followed, and ``os.devnull``).

    Examples
    --------
    >>> special_kind("/dev/null"), special_kind("/nonexistent")
    (None, None)
    """
    try:
        st = os.stat(path, follow_symlinks=follow_symlinks)
    except (OSError, ValueError):
        return None
    if stat.S_ISCHR(st.st_mode):
        try:
            null = os.stat(os.devnull)
        except OSError:
            null = None
        if null is not None and (st.st_dev, st.st_ino) == (null.st_dev, null.st_ino):
            return None
    return next((kind for test, kind in _KINDS if test(st.st_mode)), None)


def refuse_special_output(path, what: str) -> None:
    """Refuse, before any work, an output file that exists and is not a regular file (a FIFO
    would block the run, a device would be written through); the null device is allowed.

    Raises
    ------
    InputError
        One line naming the file and what it is.
    """
    if is_stdio(path) or str(os.path.realpath(path)).startswith("/proc/"):
        return
    kind = special_kind(path)
    if kind:
        raise InputError(f"{path}: cannot write the {what}: it is {kind}, not a "
                         "regular file ('-' writes to standard output)")


def refuse_special_entries(directory, what: str) -> None:
    """Refuse an output directory holding a FIFO, socket or device (not followed symbolic
    links): the files written there replace what has their name, and a name the tool writes
    must not be one of those.  Nothing is written before this check."""
    try:
        entries = list(os.scandir(directory))
    except OSError:
        return
    for entry in sorted(entries, key=lambda e: e.name):
        kind = special_kind(entry.path, follow_symlinks=False)
        if kind:
            raise InputError(f"{directory}: cannot write the {what}: "
                             f"{entry.name!r} in it is {kind}, not a regular file")


def make_parents(path: str | os.PathLike) -> None:
    """Create the missing parent directories of the output file ``path`` (the rule of every
    output: ``--json out/a.json`` creates ``out/`` as ``--plots out/figures`` does).

    Raises
    ------
    OSError
        A parent cannot be created (naming it).
    """
    parent = Path(path).parent
    if str(parent) and not parent.is_dir():
        os.makedirs(parent, exist_ok=True)


def _writable_dir(d: Path, path, what: str) -> None:
    if not d.is_dir():
        raise InputError(f"{path}: cannot write the {what}: {d} is not a directory")
    if not os.access(d, os.W_OK | os.X_OK):
        raise InputError(f"{path}: cannot write the {what}: directory {d} is not writable")


def _creatable_dir(d: Path, path, what: str) -> None:
    """A missing directory ``d`` can be created: its nearest existing ancestor is a writable
    directory that takes a new directory (probed with a temporary one, removed at once: a
    pseudo file system such as ``/proc`` or ``/sys`` refuses it)."""
    ancestor = Path(os.path.abspath(d)).parent
    while not ancestor.exists():
        ancestor = ancestor.parent
    if not ancestor.is_dir():
        raise InputError(f"{path}: cannot create the directory of the {what}: {ancestor} is "
                         "not a directory")
    _writable_dir(ancestor, path, what)
    try:
        os.rmdir(tempfile.mkdtemp(prefix=".selector-probe-", dir=ancestor))
    except OSError as exc:
        raise InputError(f"{path}: cannot create the directory of the {what} in {ancestor}: "
                         f"{exc.strerror or exc}") from None


def check_output_path(path: str | os.PathLike, what: str, *, stdout: bool = False) -> Path:
    """Check, before any work, that the output file ``path`` can be written.

    A missing parent directory is created when the file is written (:func:`make_parents`,
    the rule of every output), so it needs its nearest existing ancestor to take a new
    directory.  ``what`` names the file in the message (``"selection JSON"``, ``"lock file"``
    ...).  ``stdout``: ``-`` (standard output) is allowed for this file; otherwise it is refused
    (``./-`` names a file called ``-``).

    Raises
    ------
    InputError
        One line: the path is a directory, a parent is a file, its directory is not writable
        or cannot be created.

    Examples
    --------
    >>> check_output_path(tmp / "sel.json", "selection JSON").name
    'sel.json'
    >>> check_output_path(tmp / "new" / "sel.json", "selection JSON").parent.name  # made on write
    'new'
    >>> _ = (tmp / "a_file").write_text("")
    >>> check_output_path(tmp / "a_file" / "sel.json", "selection JSON")
    Traceback (most recent call last):
    ...
    selector.errors.InputError: ...a_file...
    """
    if is_stdio(path):
        if not stdout:
            raise InputError(f"-: the {what} cannot go to standard output (name a file; "
                             "./- for a file called '-')")
        return Path(STDIO)
    path = Path(path)
    if not str(path).strip():
        raise InputError(f"empty file name for the {what}")
    target = Path(os.path.realpath(path))
    if target.is_dir():
        raise InputError(f"{path}: cannot write the {what}: it is a directory")
    refuse_special_output(path, what)
    if _direct(target) or str(target).startswith("/proc/"):
        if not os.access(target, os.W_OK):
            raise InputError(f"{path}: cannot write the {what}: permission denied")
        return path
    if target.parent.exists():
        _writable_dir(target.parent, path, what)
    else:
        _creatable_dir(target.parent, path, what)
    if target.exists() and not os.access(target, os.W_OK):
        raise InputError(f"{path}: cannot write the {what}: the file is read-only")
    return path


def check_output_dir(directory: str | os.PathLike, what: str) -> Path:
    """Check, before any work, that the output directory can be created or written into.

    An existing ``directory`` must be a writable directory; a missing one (created when the
    files are written) needs its nearest existing ancestor to take a new directory.

    Raises
    ------
    InputError
        One line naming the directory.

    Examples
    --------
    >>> check_output_dir(tmp / "figures", "figures").name
    'figures'
    """
    d = Path(directory)
    if not str(d).strip():
        raise InputError(f"empty directory name for the {what}")
    if d.exists():
        if not d.is_dir():
            raise InputError(f"{d}: cannot write the {what}: not a directory")
        _writable_dir(d, d, what)
        refuse_special_entries(d, what)
        return d
    _creatable_dir(d, d, what)
    return d


def refuse_overwriting(outputs, inputs=()) -> None:
    """Refuse, before any work, an output file that would overwrite an input or another output.

    ``outputs`` and ``inputs`` are ``(name, path)`` pairs, the name saying in the message what
    the path is (``"--json"``, ``"the engine file"``); standard input or output (``-``) and
    None are passed over.  Two paths are the same file when they resolve to one (symbolic
    links followed) that is a regular file or not there yet.

    Raises
    ------
    InputError
        One line naming both.

    Notes
    -----
    A hard link of an input is no danger (a file is written by a rename over its path: the
    other links keep the old contents), nor a device such as ``/dev/null`` (written directly,
    nothing kept): only a path that resolves to the same one is refused.

    Examples
    --------
    >>> _ = (tmp / "engine.yaml").write_text("")
    >>> refuse_overwriting([("--json", tmp / "sel.json")], [("the engine file", tmp / "engine.yaml")])
    >>> refuse_overwriting([("--json", tmp / "engine.yaml")], [("the engine file", tmp / "engine.yaml")])
    Traceback (most recent call last):
    ...
    selector.errors.InputError: --json .../engine.yaml is the engine file: an output may not overwrite an input
    >>> refuse_overwriting([("--json", tmp / "a.json"), ("--lock", tmp / "a.json")])
    Traceback (most recent call last):
    ...
    selector.errors.InputError: --json and --lock name the same file .../a.json: one would overwrite the other
    """
    def same(a, b) -> bool:
        if os.path.realpath(a) != os.path.realpath(b):
            return False
        try:                               # a device or FIFO: written directly, nothing lost
            return stat.S_ISREG(os.stat(a).st_mode)
        except OSError:                    # not there (yet): a file to be made
            return True

    named = [(n, os.fspath(p)) for n, p in outputs if p is not None and not is_stdio(p)]
    sources = [(n, os.fspath(p)) for n, p in inputs if p is not None and not is_stdio(p)]
    for i, (name, path) in enumerate(named):
        for other, earlier in named[:i]:
            if same(path, earlier):
                raise InputError(f"{other} and {name} name the same file {path}: one would "
                                 "overwrite the other")
        for what, source in sources:
            if same(path, source):
                raise InputError(f"{name} {path} is {what}: an output may not overwrite an input")
