"""``python -m export [options]``: the same as ``smartposer export [options]``."""

import sys

from .cli import main

raise SystemExit(main(["export", *sys.argv[1:]], prog="python -m export"))
