"""Command line: ``select-approximants [COMMAND] ...``.

The CLI only parses arguments and calls the library.  Each command lives in
``selector.commands.<name>`` and provides ``DESCRIPTION``, ``add_arguments(parser)`` and
``run(args) -> int``.  Without a command name the first argument is an engine file and the
``select`` command runs (``select-approximants engines/staged_combustion.yaml --fmax 50``).
"""

from __future__ import annotations

import argparse
import contextlib
import errno
import gc
import importlib
import math
import os
import signal
import sys
import threading
import time
import traceback
import warnings

from ._version import __version__
from .errors import EXIT_INPUT, EXIT_INTERNAL, InputError, SelectorError, SettingError, \
    printable

PROG = "select-approximants"
COMMANDS = {
    "select": "selector.commands.select",
    "table": "selector.commands.table",
    "show": "selector.commands.show",
    "batch": "selector.commands.batch",
    "map": "selector.commands.map",
}


def _usage() -> str:
    from tabulate import tabulate          # no numpy: safe before the BLAS threads are set
    rows = []
    for name, modname in COMMANDS.items():
        try:
            rows.append(["", name, importlib.import_module(modname).DESCRIPTION])
        except ImportError:
            continue
    lines = [f"usage: {PROG} [COMMAND] ...", "", "commands:",
             tabulate(rows, tablefmt="plain", disable_numparse=True)]
    lines += ["", f"Without COMMAND, '{PROG} ENGINE ...' runs 'select'. "
              f"'{PROG} COMMAND --help' tells more.",
              "--debug (with any command): the traceback of an internal error; --version: "
              "the tool's version; -q/--quiet: only the headline and errors; -v/--verbose: "
              "also the time of each phase.",
              "Conventions: fractions as 0.05 or 5% (a bare number >= 1 is refused); '-' as "
              "the engine file reads it from stdin, '--json -' writes the JSON to stdout (the "
              "text report then goes to stderr); warnings, notes and progress on stderr.",
              "Exit codes: 0 ok; 1 infeasible, or the lock check failed; 2 bad input; "
              "3 numerical trouble; 4 internal error."]
    return "\n".join(lines)


def _single_threaded_blas() -> None:
    """Use one BLAS thread unless the user chose otherwise.

    The hot paths solve many small (N <= ~100) systems in batches; BLAS threads only add
    contention there (25x slower batched solves seen on a loaded 2-core machine).  Must run
    before numpy is imported, which is why the CLI imports no numpy at module level.
    """
    for var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ.setdefault(var, "1")


#: Errors of a stream without a file name that mean "the output cannot be written" (the tool
#: names every file it writes, so these come from standard output).
_OUTPUT_ERRNOS = {errno.EPIPE, errno.ENOSPC, errno.EDQUOT, errno.EFBIG, errno.EIO}


def _stdout_broken() -> bool:
    """True when standard output cannot take the text printed (closed pipe, full device)."""
    if sys.stdout is None:
        return False
    try:
        sys.stdout.flush()
    except (OSError, ValueError):
        return True
    return False


def _silence_stdout() -> None:
    """Send what is left in the stdout buffer to /dev/null, so the interpreter's last flush at
    exit cannot fail again (and print 'Exception ignored ...')."""
    try:
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
    except (OSError, ValueError, AttributeError):
        pass                               # no file descriptor (captured output): nothing to do


def _internal(exc: BaseException, debug: bool) -> int:
    """Anything unexpected: a bug.  One line asking for a report; the traceback with --debug."""
    if debug:
        traceback.print_exception(exc, file=sys.stderr)
    text = printable(" ".join(str(exc).split()))
    text = text if len(text) <= 160 else text[:157] + "..."
    print(f"{PROG}: internal error ({type(exc).__name__}{': ' + text if text else ''}); please "
          f"report it with the command line and input files"
          + ("" if debug else " (run again with --debug for the traceback)"), file=sys.stderr)
    return EXIT_INTERNAL


class _Parser(argparse.ArgumentParser):
    """argparse with one-line usage errors (exit 2), like every other error of the tool."""

    def __init__(self, *args, **kwargs):
        # no prefix matching: '--step' must never be read as '--step-tol' (or any flag added
        # later), and a typo is an error naming the flag, not a silent other option
        kwargs.setdefault("allow_abbrev", False)
        super().__init__(*args, **kwargs)

    def error(self, message: str):
        _error(f"{' '.join(message.split())} (usage: {self.prog} --help)")
        raise SystemExit(EXIT_INPUT)


def _show_warning(message, category, filename, lineno, file=None, line=None) -> None:
    """Python warnings (numpy, scipy, a library ``warnings.warn``): one line on stderr."""
    print(f"warning: {printable(' '.join(str(message).split()))}", file=sys.stderr)


def _error(message) -> None:
    """The one line of an error on stderr, control characters escaped (:func:`printable`)."""
    print(f"{PROG}: error: {printable(message)}", file=sys.stderr)


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised in the main thread like Ctrl-C: every ``finally`` and cleanup that an
    interrupt runs (temporary files of atomic writes, cache directories, worker pools) runs."""


#: ``(signal, monotonic time)`` of the interrupts of the command running (SIGINT, SIGTERM).
_RECEIVED: list = []

#: Seconds after an interrupt during which another SIGINT or SIGTERM is ignored: `timeout` and
#: a terminal's Ctrl-C (sent to the whole process group) signal twice at once, and the second
#: must not cut the cleanup (it ends the worker processes, which keep SIGINT blocked).  One
#: after that ends the process at once: the user insists on a cleanup or a shutdown that hangs.
GRACE_S = 2.0


def _first(signum) -> None:
    _RECEIVED.append((signum, time.monotonic()))
    signal.signal(signal.SIGINT, _again)
    signal.signal(signal.SIGTERM, _again)


def _again(signum, frame):
    if time.monotonic() - _RECEIVED[0][1] < GRACE_S:
        return
    terminated = _RECEIVED[0][0] == signal.SIGTERM
    print(f"{PROG}: {'terminated' if terminated else 'interrupted'} again: ended at once "
          "(temporary files or worker processes may remain)", file=sys.stderr, flush=True)
    os._exit(143 if terminated else 130)


def _on_sigterm(signum, frame):
    _first(signum)
    raise Terminated()


def _on_sigint(signum, frame):
    _first(signum)
    raise KeyboardInterrupt()


def _redeliver(hook):
    """An ``sys.unraisablehook`` that delivers again an interrupt Python had to ignore.

    A signal's handler runs wherever the main thread is; when that is a finalizer or a weakref
    callback (matplotlib's transforms have some), the ``Terminated`` or ``KeyboardInterrupt``
    it raises cannot propagate: Python prints "Exception ignored" and the run went on, to exit
    0.  The signal is sent again instead, from another thread, a millisecond after this hook
    is done, so that it lands once the finalizer and the hook have returned (again, should it
    land in another).  One that lands in the hook itself (the thread slow to start on a busy
    machine: a fresh clone's test run lost one so) is caught there and sent again too."""
    def unraisable(arg):
        if not isinstance(arg.exc_value, KeyboardInterrupt):
            hook(arg)
            return
        signum = signal.SIGTERM if isinstance(arg.exc_value, Terminated) else signal.SIGINT
        main = threading.main_thread().ident
        while True:
            done, sent, started = threading.Event(), threading.Event(), False

            def again(done=done, sent=sent):
                done.wait()
                time.sleep(1e-3)
                sent.set()
                signal.pthread_kill(main, signum)
            try:
                # the handler ignores a second one: it is put back for this one
                signal.signal(signum, _on_sigterm if signum == signal.SIGTERM else _on_sigint)
                threading.Thread(target=again, daemon=True).start()
                started = True
                done.set()
                return
            except KeyboardInterrupt:           # one landed here
                done.set()
                if started and not sent.is_set():
                    return                      # this thread's is still to come
    return unraisable


@contextlib.contextmanager
def _sigterm_as_interrupt():
    """SIGTERM handled like SIGINT while the command runs, a second of either ignored while
    the first one's cleanup runs, neither lost in a finalizer (:func:`_redeliver`); the main
    thread only, the previous handlers and hook restored afterwards (``main`` also runs inside
    tests)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    old, hook = signal.signal(signal.SIGTERM, _on_sigterm), sys.unraisablehook
    old_int = signal.signal(signal.SIGINT, _on_sigint)
    sys.unraisablehook = _redeliver(hook)
    try:
        yield
    finally:
        sys.unraisablehook = hook
        _PREVIOUS[:] = [(signal.SIGTERM, old), (signal.SIGINT, old_int)]
        if not _RECEIVED:
            _restore()
        # interrupted: the second-interrupt handler stays until ``main`` returns (one landing
        # as the previous handler came back killed the process by SIGINT)


#: The handlers :func:`_sigterm_as_interrupt` replaced, while an interrupted command ends.
_PREVIOUS: list = []


def _restore() -> None:
    for signum, handler in _PREVIOUS:
        signal.signal(signum, handler)
    _PREVIOUS.clear()


def _interrupted(terminated: bool, command: bool) -> int:
    """The one line and exit code of an interrupted command (130 Ctrl-C, 143 SIGTERM).  The
    process's own command ends now: another SIGINT or SIGTERM is handled as during the cleanup
    (:data:`GRACE_S`; loky joins its threads at exit, and one cut there printed a traceback)."""
    if command and threading.current_thread() is threading.main_thread() and not _RECEIVED:
        _first(signal.SIGTERM if terminated else signal.SIGINT)    # not from a signal
    print(f"{PROG}: " + ("terminated (SIGTERM): temporary files removed" if terminated
                         else "interrupted"), file=sys.stderr)
    return 143 if terminated else 130


def main(argv: list[str] | None = None) -> int:
    """Run ``select-approximants`` on ``argv`` (default ``sys.argv[1:]``); returns the exit code.

    Exit codes (:data:`selector.errors.EXIT_CODES`): 0 ok, 1 infeasible or lock check failed,
    2 bad input, 3 numerical trouble, 4 internal error.  ``--debug`` anywhere in ``argv`` shows
    the traceback of an internal error.
    """
    _single_threaded_blas()
    command = argv is None                 # the process's own command (tests pass argv)
    _RECEIVED.clear()
    argv = list(sys.argv[1:] if argv is None else argv)
    debug = "--debug" in argv
    argv = [a for a in argv if a != "--debug"]
    try:
        code = _main(argv, command, debug)
    finally:
        if not command:                    # a call from Python (tests): its handlers back
            _restore()
    if command and _RECEIVED:
        # interrupted, its cleanup done: the process ends now, without waiting at exit for
        # threads still running a task (a thread pool's, up to its deadline) and without a
        # window in which a second signal finds the default handler back (status -2)
        for stream in (sys.stdout, sys.stderr):
            try:
                stream.flush()
            except (OSError, ValueError, AttributeError):
                pass
        os._exit(code)
    return code


def _main(argv: list[str], command: bool, debug: bool) -> int:
    """:func:`main` once its arguments are read: the command, its errors as exit codes."""
    try:
        with _sigterm_as_interrupt():
            code = _run(argv)
        if sys.stdout is not None:
            sys.stdout.flush()             # a full device or a closed pipe shows here
        return code
    except SettingError as exc:
        # a setting given by no file came from a flag: name the flag the user typed (imported
        # here, like every command module, only after the BLAS threads are set)
        from .commands.common import FLAGS
        if exc.file is None and exc.field in FLAGS:
            _error(f"{FLAGS[exc.field]}: {exc.problem}")
        else:
            _error(exc)
        return exc.exit_code
    except SelectorError as exc:
        _error(exc)
        return exc.exit_code
    except KeyboardInterrupt as exc:      # Ctrl-C, or SIGTERM (Terminated)
        return _interrupted(isinstance(exc, Terminated), command)
    except OSError as exc:
        if exc.filename is None and (exc.errno in _OUTPUT_ERRNOS or _stdout_broken()):
            # stdout closed early (`| head`): stay quiet, like other Unix tools; a full device
            # or another fault: one line
            _silence_stdout()
            if isinstance(exc, BrokenPipeError) or exc.errno == errno.EPIPE:
                return 141
            _error(f"cannot write to standard output: {exc.strerror or exc}")
            return EXIT_INPUT
        if exc.filename is None:
            return _internal(exc, debug)
        # an output (or input) path the user gave cannot be used (missing, a directory, a file
        # where a directory is wanted, no permission, a full disk): one line, no traceback
        _error(f"{exc.filename}: {exc.strerror or exc}")
        return EXIT_INPUT
    except Exception as exc:              # a bug (MemoryError and RecursionError included)
        if _RECEIVED and not debug:
            # raised by a library cleaning up after the interrupt (an interrupted thread
            # start: "cannot join thread before it is started"): the run was interrupted
            return _interrupted(_RECEIVED[0][0] == signal.SIGTERM, command)
        return _internal(exc, debug)


def _load(modname: str):
    """The command's module, loaded with the garbage collector paused (a fast start, issue 22).

    Loading it (numpy, scipy and the tool) creates some 75,000 objects the collector tracks,
    nearly all of them kept for the whole run: it would walk them again at every pass while
    they load (20-30 ms of CPU) and find nothing to free.  Once loaded they are frozen out of
    later passes (``gc.freeze``).
    """
    if modname in sys.modules or not gc.isenabled():   # loaded already, or the caller's choice
        return importlib.import_module(modname)
    gc.disable()
    try:
        return importlib.import_module(modname)
    finally:
        gc.freeze()
        gc.enable()


def _run(argv: list[str]) -> int:
    """Parse ``argv`` and run the command (argparse's own exit, e.g. ``--help``, is returned)."""
    if not argv or argv[0] in ("-h", "--help"):
        # asked for: the help on stdout; no arguments at all: a usage error, on stderr
        print(_usage(), file=sys.stdout if argv else sys.stderr)
        return 0 if argv else EXIT_INPUT
    if argv[0] == "--version":
        print(f"{PROG} {__version__}")
        return 0
    name = argv.pop(0) if argv[0] in COMMANDS else "select"
    module = _load(COMMANDS[name])
    parser = _Parser(prog=f"{PROG} {name}" if name != "select" else PROG,
                     description=module.DESCRIPTION)
    module.add_arguments(parser)
    from .commands.common import add_verbosity_arguments
    parser.add_argument("--version", action="version", version=f"{PROG} {__version__}")
    add_verbosity_arguments(parser)
    parser.add_argument("--memory", type=float, metavar="MB", default=None,
                        help="working memory of one block of frequencies or points, MB "
                             "(default 256, or $SELECTOR_MEMORY_MB): the solves over many "
                             "frequencies stream in blocks sized to it")
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:             # usage error (2) or --help (0), already printed
        return exc.code if isinstance(exc.code, int) else EXIT_INPUT
    if args.memory is not None and not (math.isfinite(args.memory) and args.memory > 0):
        raise InputError(f"--memory must be a positive number of MB, got {args.memory:g}")
    from .linalg import memory_budget      # after the BLAS thread count is set (numpy loads)
    with warnings.catch_warnings(), memory_budget(args.memory), _environment(
            SELECTOR_MEMORY_MB=None if args.memory is None else f"{args.memory:g}"):
        warnings.showwarning = _show_warning   # (the variable: for batch worker processes)
        if args.quiet:
            warnings.simplefilter("ignore")
        return int(module.run(args) or 0)


@contextlib.contextmanager
def _environment(**values):
    """Set environment variables (None: leave as is) for the enclosed code, then restore."""
    old = {k: os.environ.get(k) for k, v in values.items() if v is not None}
    try:
        for k in old:
            os.environ[k] = values[k]
        yield
    finally:
        for k, v in old.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


if __name__ == "__main__":
    sys.exit(main())
