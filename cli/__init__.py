"""The ``smartposer`` command: the top floor. It parses arguments, calls one typed function of the package
that owns the work, and prints; exit codes come from the error classes (``runtime_ref.errors``).

One module per command group: ``export_cmds`` (export, bundle, verify), ``validation_cmds`` (validate,
bench), ``training_cmds`` (simulate, train, evaluate, check-sensors, coverage), ``live_cmds`` (view, serve, replay),
``collect_cmds`` (import), ``ios_cmds`` (fixtures), ``data_cmds`` (data check, data fetch).
``--debug`` (anywhere on the line) shows the traceback of an error.
"""

from __future__ import annotations

import argparse
import os
import signal
import sys
import threading
import traceback
from collections.abc import Callable
from types import FrameType
from typing import Any

from smartposer.runtime_ref.errors import EXIT_INTERNAL, EXIT_INTERRUPTED, exit_code_of, install_hint

from . import collect_cmds, data_cmds, export_cmds, ios_cmds, live_cmds, training_cmds, validation_cmds
from .output import configure_output, printable

GROUPS = (export_cmds, validation_cmds, training_cmds, live_cmds, collect_cmds, ios_cmds, data_cmds)


def _version() -> str:
    try:
        from importlib.metadata import version

        return version("smartposer-deploy")
    except Exception:  # noqa: BLE001 - not installed as a distribution (run from a checkout)
        from smartposer.export import __version__

        return __version__


def interrupted_line(exc: KeyboardInterrupt) -> str:
    """The last line of an interrupted command, true to what it had written (``files.WRITTEN``): the
    output in progress is never left behind, but earlier ones of the same run are kept."""
    from smartposer.runtime_ref.files import WRITTEN

    how = str(exc) or "interrupted"
    if not WRITTEN:
        return f"{how}; nothing was written"
    return (
        f"{how}; {len(WRITTEN)} output(s) written before it are kept (the last: {WRITTEN[-1]}); "
        "the one in progress was not written"
    )


def build_parser(prog: str = "smartposer") -> argparse.ArgumentParser:
    common = argparse.ArgumentParser(add_help=False)
    common.add_argument("--debug", action="store_true", default=argparse.SUPPRESS, help="show tracebacks of errors")
    common.add_argument(
        "-v",
        "--verbose",
        action="store_true",
        default=argparse.SUPPRESS,
        help="show the converters' own logs and progress bars (hidden by default)",
    )
    common.add_argument("-q", "--quiet", action="store_true", default=argparse.SUPPRESS, help="print only errors")
    parser = argparse.ArgumentParser(
        prog=prog,
        parents=[common],
        description="SmartPoser Deploy: export, validate, benchmark and try SmartPoser models",
    )
    parser.add_argument("--version", action="version", version=f"%(prog)s {_version()}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for group in GROUPS:
        group.register(sub, common)
    return parser


def main(argv: list[str] | None = None, prog: str = "smartposer") -> int:
    parser = build_parser(prog)
    args = parser.parse_args(argv)
    debug = getattr(args, "debug", False)
    args.verbose, args.quiet = getattr(args, "verbose", False), getattr(args, "quiet", False)
    configure_output(verbose=args.verbose, quiet=args.quiet)
    try:
        from smartposer.export.quiet import configure
    except ModuleNotFoundError:  # the core install: no converters to quiet
        pass
    else:
        configure(verbose=args.verbose)
    previous = _sigterm_interrupts()
    try:
        return args.func(args)
    except KeyboardInterrupt as exc:
        print(interrupted_line(exc), file=sys.stderr)
        return EXIT_INTERRUPTED
    except Exception as exc:  # noqa: BLE001 - the one place that turns errors into a line and an exit code
        code = exit_code_of(exc)
        if debug or code is None:
            traceback.print_exc()
        if code is None:
            print(
                f"error: unexpected {type(exc).__name__}: {exc} (a bug: please report it with --debug output)",
                file=sys.stderr,
            )
            return EXIT_INTERNAL
        hint = f"; install it: {install_hint(exc)}" if isinstance(exc, ModuleNotFoundError) else ""
        print(printable(f"error: {exc}{hint}", keep_newlines=True), file=sys.stderr)
        return code
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)


_MAIN_PID: list[int] = []  # the process whose command SIGTERM interrupts


def _on_sigterm(signum: int, frame: object) -> None:
    if _MAIN_PID and os.getpid() != _MAIN_PID[0]:  # a forked worker (a Pool's, terminated): die as it would have
        signal.signal(signal.SIGTERM, signal.SIG_DFL)
        os.kill(os.getpid(), signal.SIGTERM)
        return
    raise KeyboardInterrupt("terminated (SIGTERM)")


def _sigterm_interrupts() -> signal.Handlers | Callable[[int, FrameType | None], Any] | int | None:
    """SIGTERM, anywhere in a command, ends it as an interrupt does: ``finally`` clauses run (child processes
    stopped, temporaries removed), the last line says what was written, the exit code is the documented 130
    (not 143, a kill the command never saw). Returns the previous handler, restored when the command ends."""
    if threading.current_thread() is not threading.main_thread():
        return None
    _MAIN_PID[:] = [os.getpid()]
    return signal.signal(signal.SIGTERM, _on_sigterm)
