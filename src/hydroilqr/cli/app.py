"""The ``hydroilqr`` command line.

    hydroilqr solve cart-pole-wall [--modulus 2e6] [--solver default|vanilla] [--output DIR]
    hydroilqr sweep-modulus [--count 9 --min 1e4 --max 1e8 | --moduli 1e5,1e6] [--jobs 2]

Errors are reported as one line on stderr with exit status 2; no partial result file is written.

This module assembles the sub-commands (one module each: solve, sweep, mpc, view, figure,
benchmark, playback; their shared flags in ``parser``) and runs one of them.
"""

from __future__ import annotations

import argparse
import contextlib
import logging
import os
import re
import signal
import sys
import threading
import warnings
from collections.abc import Sequence

from hydroilqr.cli import benchmark, figure, mpc, playback, solve, sweep, view
from hydroilqr.cli.parser import _Parser
from hydroilqr.core.errors import HydroIlqrError, HydroIlqrWarning, InputError, one_line


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of the ``hydroilqr`` command."""
    parser = _Parser(prog="hydroilqr", description=__doc__.split("\n\n")[0])
    parser.add_argument("--debug", action="store_true",
                        help="show the traceback of an unexpected error (or HYDROILQR_DEBUG=1)")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    # The order here is the order --help lists the commands in.
    for command in (solve, sweep, mpc, view, figure, benchmark, playback):
        command.add_parser(sub)
    return parser


def _terminated(signum, frame) -> None:
    # SIGTERM becomes an exception so that `with` blocks shut worker pools down and no file is
    # half written; the exit status stays the conventional 128 + signal number.
    raise SystemExit(128 + signum)


@contextlib.contextmanager
def _sigterm_as_exit():
    """SIGTERM raises SystemExit while a command runs (the caller's handler is restored)."""
    if threading.current_thread() is not threading.main_thread():
        yield  # signal handlers can only be set from the main thread
        return
    previous = signal.signal(signal.SIGTERM, _terminated)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def _line(text) -> str:
    """``text`` on one line: a newline (say, in a file name) is shown as ``\\n``."""
    return str(text).replace("\r", "\\r").replace("\n", "\\n")


def _warning_line(message, category, filename: str, lineno: int) -> str:
    """One ``hydroilqr: warning:`` line; another library's warning (numpy's overflow,
    matplotlib's) also says its kind and where it was raised."""
    if issubclass(category, HydroIlqrWarning):
        return f"hydroilqr: warning: {one_line(message)}"
    parts = os.path.normpath(filename).split(os.sep)
    where = os.sep.join(parts[-2:])  # package/module.py: enough to tell whose it is
    return f"hydroilqr: warning: {one_line(message)} ({category.__name__} in {where}:{lineno})"


@contextlib.contextmanager
def _warnings_as_lines():
    """Every warning as one ``hydroilqr: warning:`` line on stderr, each text once (a numpy
    overflow repeats at every knot)."""
    shown: set[str] = set()

    def show(message, category, filename, lineno, file=None, line=None):
        text = _warning_line(message, category, filename, lineno)
        if text not in shown:
            shown.add(text)
            print(text, file=sys.stderr)

    drake = logging.getLogger("drake")
    handler = _DrakeLines(shown)
    propagate = drake.propagate
    drake.addHandler(handler)
    drake.propagate = False  # else it is printed a second time in logging's default form
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("always", HydroIlqrWarning)
            warnings.showwarning = show
            yield
    finally:
        drake.removeHandler(handler)
        drake.propagate = propagate


class _DrakeLines(logging.Handler):
    """Drake's own warnings (a vendor URDF's inertia, say: a matrix over several lines) as one
    ``hydroilqr: warning: drake:`` line each; a warning that differs only in the file's line
    number (the same unsupported attribute on every joint) is shown once."""

    def __init__(self, shown: set[str]) -> None:
        super().__init__(logging.WARNING)
        self.shown = shown

    def emit(self, record: logging.LogRecord) -> None:
        text = one_line(record.getMessage(), limit=400)
        kind = re.sub(r":\d+: ", ": ", text, count=1)
        if kind not in self.shown:
            self.shown.add(kind)
            print(f"hydroilqr: warning: drake: {text}", file=sys.stderr)


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point; returns the process exit status.

    2 for a user's error (bad input, unreadable or unwritable file: one line on stderr), 1 for
    an unexpected exception (one line; ``--debug`` or ``HYDROILQR_DEBUG=1`` shows the
    traceback), 130 when interrupted.
    """
    parser = build_parser()
    args = parser.parse_args(argv)
    debug = args.debug or os.environ.get("HYDROILQR_DEBUG", "") not in ("", "0")
    # Looked up on each call, so that a test can replace a command module's run.
    commands = {
        "solve": solve.run, "sweep-modulus": sweep.run_modulus, "sweep-kinova": sweep.run_kinova,
        "mpc": mpc.run, "playback": playback.run, "view": view.run,
        "figure": figure.run, "benchmark": benchmark.run,
    }
    try:
        # Every command but figure writes a directory: a file in the way would fail only when
        # the results are written, after the work (figure's -o is the PNG file itself).
        output = getattr(args, "output", None)
        if args.command != "figure" and output is not None:
            from hydroilqr.storage.atomic import check_output_dir

            check_output_dir(output)
        if args.command in commands:
            with _sigterm_as_exit(), _warnings_as_lines():
                return commands[args.command](args)
        raise InputError(f"unknown command {args.command!r}")
    except KeyboardInterrupt:
        print("hydroilqr: interrupted", file=sys.stderr)
        return 130
    except HydroIlqrError as exc:
        if debug:
            raise
        print(f"hydroilqr: error: {_line(exc)}", file=sys.stderr)
        return 2
    except OSError as exc:  # permissions, a full disk, a vanished file: the user's to fix
        if debug:
            raise
        where = f": {exc.filename}" if exc.filename else ""
        print(f"hydroilqr: error: {_line(exc.strerror or one_line(exc))}{_line(where)}",
              file=sys.stderr)
        return 2
    except Exception as exc:  # a bug: say so in one line, never hide it
        if debug:
            raise
        print(f"hydroilqr: internal error: {type(exc).__name__}: {one_line(exc)} (rerun with "
              "--debug or HYDROILQR_DEBUG=1 for the traceback)", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
