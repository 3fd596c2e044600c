"""``smartposer data check|fetch``: parse, call ``smartposer.training.motion_library``, print."""

from __future__ import annotations

import argparse
from pathlib import Path

from smartposer.runtime_ref.errors import EXIT_OK

from .output import say

_SOURCES = ("reactidle", "cmu", "tum_hrc", "hdm05")


def register(sub, common: argparse.ArgumentParser) -> None:
    p = sub.add_parser(
        "data", parents=[common], help="the motion library of real motion capture (docs/motion_library.md)"
    )
    cmds = p.add_subparsers(dest="data_command", required=True, metavar="ACTION")
    c = cmds.add_parser(
        "check",
        parents=[common],
        help="verify a folder of the source archives or of the files against the manifest's sha256",
    )
    c.add_argument("dir", type=Path, metavar="DIR", help="a folder holding cmu.tar.xz, ... or the files")
    c.add_argument("--only", action="append", choices=_SOURCES, metavar="SOURCE", help="one source (repeatable)")
    c.set_defaults(func=_check)
    f = cmds.add_parser("fetch", parents=[common], help="download every file of the library from its repository")
    f.add_argument("--to", type=Path, required=True, metavar="DIR", help="folder for the files (made if missing)")
    f.add_argument(
        "--base-url",
        default="https://raw.githubusercontent.com",
        metavar="URL",
        help="where URL/OWNER/REPO/COMMIT/PATH is served (default https://raw.githubusercontent.com)",
    )
    f.add_argument("--only", action="append", choices=_SOURCES, metavar="SOURCE", help="one source (repeatable)")
    f.set_defaults(func=_fetch)


def _check(args) -> int:
    from smartposer.training.motion_library import check_folder

    counts = check_folder(args.dir, args.only)
    for source, c in counts.items():
        say(f"{source}: {c['files']} files, {c['persons']} persons, {c['bytes'] / 1e6:.1f} MB: sha256 as the manifest")
    return EXIT_OK


def _fetch(args) -> int:
    from smartposer.training.motion_library.fetch import fetch

    c = fetch(args.to, args.base_url, args.only, bar=not args.quiet)
    say(f"{args.to}: {c['fetched']} file(s) fetched, {c['kept']} already there; every sha256 as the manifest")
    return EXIT_OK
