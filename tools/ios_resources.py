"""Rewrite the Swift package's bundled default model from the shipped checkpoint (a maintainer's script).

``python tools/ios_resources.py [FOLDER] [--checkpoint CKPT] [--no-coreml]`` writes
``ios_bridge/Sources/SmartPoserKit/Resources/DefaultModel/`` (``ios_bridge.resources.write_package_resources``:
``weights.json`` and the two streaming Core ML packages). Rerun it whenever the shipped checkpoint or the
model's output changes, then commit the folder (``tests/ios_bridge/test_ios_resources.py`` fails until then).
"""

from __future__ import annotations

import argparse
from pathlib import Path


def main(argv: list[str] | None = None) -> int:
    from smartposer.ios_bridge.resources import DEFAULT_FOLDER, write_package_resources

    p = argparse.ArgumentParser(prog="python tools/ios_resources.py", description=__doc__.splitlines()[0])
    p.add_argument("folder", type=Path, nargs="?", default=None, help=f"default: {DEFAULT_FOLDER}")
    p.add_argument("--checkpoint", type=Path, default=None, help="default: the shipped checkpoint")
    p.add_argument("--no-coreml", action="store_true", help="only weights.json (skip the streaming .mlpackages)")
    args = p.parse_args(argv)
    from smartposer.export.quiet import configure

    configure(verbose=False)  # converter logs and progress bars off, as in the CLI
    for path in write_package_resources(args.folder, args.checkpoint, with_coreml=not args.no_coreml):
        print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
