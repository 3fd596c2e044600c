"""What the command line shows: results through ``say`` (hidden by ``-q``), the library's progress through
``logging`` (its loggers live under ``smartposer``; ``-v`` adds debug records and the converters' own logs)."""

from __future__ import annotations

import logging
import os
import sys
from typing import Any

_state = {"quiet": False}


def stdout_gone() -> None:
    """The reader of stdout went away (``smartposer verify EXP | head``): what is left to print goes to
    ``/dev/null`` and the command carries on to its end (a training run still writes its checkpoint and
    ``recipe_run.json``) and its own exit code; a broken pipe is not an error of the command."""
    if _state.get("gone"):
        return
    _state["gone"] = True
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        os.close(devnull)
    except (OSError, ValueError, AttributeError):  # no real fd (a captured stream): drop its buffer instead
        pass
    try:
        sys.stdout.flush()  # the buffer now goes to /dev/null
    except (OSError, ValueError):
        pass


class _PipeSafeHandler(logging.StreamHandler):
    """stdout's log handler: a broken pipe silences stdout (``stdout_gone``) instead of printing logging's
    "--- Logging error ---" traceback on every record."""

    def handleError(self, record: logging.LogRecord) -> None:  # noqa: N802 - logging's name
        if isinstance(sys.exc_info()[1], BrokenPipeError):
            stdout_gone()
            return
        super().handleError(record)


def configure_output(verbose: bool = False, quiet: bool = False) -> None:
    """One handler on stdout for the ``smartposer`` loggers: info by default, warnings only with ``-q``,
    debug with ``-v``. Errors are printed by ``cli.main`` on stderr whatever the level."""
    _state["quiet"] = quiet
    handler = _PipeSafeHandler(sys.stdout)
    handler.setFormatter(logging.Formatter("%(message)s"))
    root = logging.getLogger("smartposer")
    root.handlers[:] = [handler]
    root.setLevel(logging.DEBUG if verbose else logging.WARNING if quiet else logging.INFO)
    root.propagate = False


def printable(text: str, keep_newlines: bool = False) -> str:
    """``text`` safe for a terminal: control characters (an escape sequence in a file name or a manifest
    field could move the cursor, recolour or retitle the terminal) shown as ``\\x1b``-style escapes, and
    undecodable bytes of a file name (surrogate escapes) as ``\\udcXX``. ``keep_newlines``: for a message
    of several lines (a parity table)."""
    out = []
    for ch in text:
        code = ord(ch)
        if keep_newlines and ch == "\n":
            out.append(ch)
        elif code < 0x20 or 0x7F <= code < 0xA0 or 0xD800 <= code < 0xE000 or code in (0x2028, 0x2029):
            out.append(f"\\x{code:02x}" if code < 0x100 else f"\\u{code:04x}")
        else:
            out.append(ch)
    return "".join(out)


def say(*args: Any, **kwargs: Any) -> None:
    """``print`` for a command's results; nothing under ``-q``."""
    if not _state["quiet"]:
        try:
            try:
                print(*args, **kwargs)
            except UnicodeEncodeError:  # a terminal in the C locale: show what it cannot encode as escapes
                stream = kwargs.pop("file", None) or sys.stdout
                enc = getattr(stream, "encoding", None) or "ascii"
                text = kwargs.get("sep", " ").join(map(str, args))
                kwargs.pop("sep", None)
                print(text.encode(enc, "backslashreplace").decode(enc), file=stream, **kwargs)
        except BrokenPipeError:
            stdout_gone()
