"""``python -m smartposer.cli ...``: the same as ``smartposer ...``."""

from . import main

raise SystemExit(main(prog="python -m smartposer.cli"))
