"""``smartposer import``: parse, call ``smartposer.live.session_import``, print."""

from __future__ import annotations

import argparse
from pathlib import Path

from smartposer.runtime_ref.errors import EXIT_OK

from .output import say


def register(sub, common: argparse.ArgumentParser) -> None:
    p = sub.add_parser(
        "import",
        parents=[common],
        help="a session log (serve --record, SessionRecorder) -> a recording; with --mocap, ground truth from an "
        "aligned take",
    )
    p.add_argument("session", type=Path, metavar="SESSION", help="a session log (.jsonl; docs/collect.md)")
    p.add_argument(
        "--mocap",
        type=Path,
        default=None,
        metavar="TAKE",
        help="the motion-capture take of the session (.bvh or .npz, docs/motion_format.md): aligned from the data, "
        "its joints become the ground truth",
    )
    p.add_argument(
        "--out", type=Path, required=True, metavar="DIR", help="folder for the recording (SESSION's name, .npz)"
    )
    p.add_argument(
        "--wearer", default="", help="the wearer's id (default: the session's, else the file name); one per person"
    )
    p.add_argument(
        "--family",
        choices=["daily", "gross", "idle"],
        default="daily",
        help="with --mocap: what the session's motion after the T-pose is, for the per-family figures (default daily)",
    )
    p.add_argument("--partial", action="store_true", help="import a session log that was cut short (no end line)")
    p.add_argument("--force", action="store_true", help="replace a recording of the same name in DIR (nothing else)")
    p.set_defaults(func=run_import_cmd)


def run_import_cmd(args) -> int:
    from smartposer.live.session_import import import_session

    res = import_session(args.session, args.out, args.mocap, args.wearer, args.family, args.partial, args.force)
    log, rec = res.log, res.recording
    bad = sum(log.dropped.values())
    dropped = f"; {bad} bad lines dropped ({dict(log.dropped)}; first {log.first_bad})" if bad else ""
    say(
        f"read {args.session}: {len(log.phone)} phone, {len(log.watch)} watch, {len(log.uwb)} UWB samples{dropped}"
        + ("" if log.complete else "; cut short (--partial)")
        + (f"; {log.over_limit} samples dropped at the recorder's size limit (--partial)" if log.over_limit else "")
    )
    if res.alignment is not None:
        say(f"aligned with {args.mocap}: {res.alignment.describe()}")
        if res.cropped_s > 0:
            say(f"the take ends {res.cropped_s:.1f} s before the session: that part is left out")
    seconds = float(rec.phone_t[-1] - rec.phone_t[0])
    truth = (
        "ground truth from the take"
        if rec.gt_joints_m is not None
        else "no ground truth (pass --mocap TAKE for train/evaluate)"
    )
    say(f"wrote {res.path}: {seconds:.1f} s, wearer {rec.wearer!r}, {truth}")
    return EXIT_OK
