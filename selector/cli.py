"""Command line: ``select-approximants [COMMAND] ...``.

The CLI only parses arguments and calls the library.  Each command lives in
``selector.commands.<name>`` and provides ``DESCRIPTION``, ``add_arguments(parser)`` and
``run(args) -> int``.  Without a command name the first argument is an engine file and the
``select`` command runs (``select-approximants engines/staged_combustion.yaml --fmax 50``).
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys

from .errors import SelectorError, SettingError

PROG = "select-approximants"
COMMANDS = {
    "select": "selector.commands.select",
    "table": "selector.commands.table",
    "show": "selector.commands.show",
    "batch": "selector.commands.batch",
}


def _usage() -> str:
    lines = [f"usage: {PROG} [COMMAND] ...", "", "commands:"]
    for name, modname in COMMANDS.items():
        try:
            desc = importlib.import_module(modname).DESCRIPTION
        except ImportError:
            continue
        lines.append(f"  {name:8s} {desc}")
    lines += ["", f"Without COMMAND, '{PROG} ENGINE ...' runs 'select'. "
              f"'{PROG} COMMAND --help' tells more."]
    return "\n".join(lines)


def _single_threaded_blas() -> None:
    """Use one BLAS thread unless the user chose otherwise.

    The hot paths solve many small (N <= ~100) systems in batches; BLAS threads only add
    contention there (25x slower batched solves seen on a loaded 2-core machine).  Must run
    before numpy is imported, which is why the CLI imports no numpy at module level.
    """
    for var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ.setdefault(var, "1")


def main(argv: list[str] | None = None) -> int:
    """Run ``select-approximants`` on ``argv`` (default ``sys.argv[1:]``); returns the exit code."""
    _single_threaded_blas()
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] in ("-h", "--help"):
        print(_usage())
        return 0 if argv else 2
    name = argv.pop(0) if argv[0] in COMMANDS else "select"
    module = importlib.import_module(COMMANDS[name])
    parser = argparse.ArgumentParser(
        prog=f"{PROG} {name}" if name != "select" else PROG, description=module.DESCRIPTION)
    module.add_arguments(parser)
    args = parser.parse_args(argv)
    try:
        return int(module.run(args) or 0)
    except SettingError as exc:
        # a setting given by no file came from a flag: name the flag the user typed (imported
        # here, like every command module, only after the BLAS threads are set)
        from .commands.common import FLAGS
        if exc.file is None and exc.field in FLAGS:
            print(f"{PROG}: error: {FLAGS[exc.field]}: {exc.problem}", file=sys.stderr)
        else:
            print(f"{PROG}: error: {exc}", file=sys.stderr)
        return exc.exit_code
    except SelectorError as exc:
        print(f"{PROG}: error: {exc}", file=sys.stderr)
        return exc.exit_code
    except KeyboardInterrupt:
        print(f"{PROG}: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        # stdout closed early (`| head`): stay quiet, like other Unix tools
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 141
    except OSError as exc:
        if exc.filename is None:
            raise
        # an output (or input) path the user gave cannot be used (missing, a directory, a file
        # where a directory is wanted, no permission): one line, no traceback
        print(f"{PROG}: error: {exc.filename}: {exc.strerror or exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
