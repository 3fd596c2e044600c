"""What the command line shows: results through ``say`` (hidden by ``-q``), the library's progress through
``logging`` (its loggers live under ``smartposer``; ``-v`` adds debug records and the converters' own logs)."""

from __future__ import annotations

import logging
import sys
from typing import Any

_state = {"quiet": False}


def configure_output(verbose: bool = False, quiet: bool = False) -> None:
    """One handler on stdout for the ``smartposer`` loggers: info by default, warnings only with ``-q``,
    debug with ``-v``. Errors are printed by ``cli.main`` on stderr whatever the level."""
    _state["quiet"] = quiet
    handler = logging.StreamHandler(sys.stdout)
    handler.setFormatter(logging.Formatter("%(message)s"))
    root = logging.getLogger("smartposer")
    root.handlers[:] = [handler]
    root.setLevel(logging.DEBUG if verbose else logging.WARNING if quiet else logging.INFO)
    root.propagate = False


def say(*args: Any, **kwargs: Any) -> None:
    """``print`` for a command's results; nothing under ``-q``."""
    if not _state["quiet"]:
        print(*args, **kwargs)
