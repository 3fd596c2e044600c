"""``smartposer fixtures``: parse, call ``smartposer.ios_bridge.fixtures``, print."""

from __future__ import annotations

import argparse
from pathlib import Path

from smartposer.runtime_ref.errors import EXIT_OK

from .output import say


def register(sub, common: argparse.ArgumentParser) -> None:
    from smartposer.ios_bridge.fixtures import add_coreml_flags

    p = sub.add_parser(
        "fixtures",
        parents=[common],
        help="write the Swift package's golden fixtures (swift test reads them)",
    )
    p.add_argument("out", type=Path, help="folder for the fixtures (swift test reads .build/smartposer-fixtures)")
    p.add_argument("--checkpoint", type=Path, default=None, help="default: the shipped checkpoint")
    add_coreml_flags(p)
    p.set_defaults(func=run_fixtures_cmd)


def run_fixtures_cmd(args) -> int:
    from smartposer.ios_bridge.fixtures import write_fixtures

    for path in write_fixtures(args.out, args.checkpoint, with_coreml=args.coreml):
        say(f"wrote {path}")
    return EXIT_OK
