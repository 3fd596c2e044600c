"""``python -m smartposer.export [options]``: the same as ``smartposer export [options]``.

An entry point, not library code: it is the one module under ``export/`` that reaches the CLI above it
(the layering test exempts ``__main__`` modules, which nothing imports).
"""

import sys

from smartposer.cli import main

raise SystemExit(main(["export", *sys.argv[1:]], prog="python -m smartposer.export"))
