"""``smartposer view``, ``serve`` and ``replay``: parse, call ``smartposer.live``, print."""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from smartposer.runtime_ref.errors import EXIT_OK, UsageError

from .output import say


def register(sub, common: argparse.ArgumentParser) -> None:
    p = sub.add_parser("demo", parents=[common], help="the first run: a simulated session, the shipped model, the viewer page (opened)")
    p.add_argument("--out", type=Path, default=Path("smartposer-demo"), help="folder for the session and the page (default: ./smartposer-demo)")
    p.add_argument("--seconds", type=float, default=30.0, help="length of the simulated session (default 30)")
    p.add_argument("--no-open", action="store_true", help="do not open a browser; just print the page's path")
    p.set_defaults(func=run_demo_cmd)

    p = sub.add_parser("view", parents=[common], help="a self-contained HTML page that plays a recording's predicted (and true) arm")
    p.add_argument("recording", type=Path, help="a recording (.npz, the documented format)")
    p.add_argument("--checkpoint", type=Path, default=None, help="default: the shipped checkpoint")
    p.add_argument("--out", type=Path, default=None, help="the page to write (default: RECORDING with .html)")
    p.set_defaults(func=run_view_cmd)

    p = sub.add_parser("serve", parents=[common], help="live receiver: samples in over TCP JSON lines, the arm on a live page")
    p.add_argument("--port", type=int, default=9000, help="TCP port for samples (the page is on PORT+1; default 9000)")
    p.add_argument("--host", default="127.0.0.1", help="address to bind (default loopback; 0.0.0.0 for a phone on the same Wi-Fi)")
    p.add_argument("--checkpoint", type=Path, default=None, help="default: the shipped checkpoint")
    p.add_argument("--token", default=None, help="the token senders and the page must present (default: a random one, printed)")
    p.add_argument("--record", type=Path, default=None, metavar="DIR",
                   help="write each session's samples, as they arrived, to a new session log in DIR (docs/collect.md)")
    p.set_defaults(func=run_serve_cmd)

    p = sub.add_parser("replay", parents=[common], help="stream a recording to a receiver at real speed, as a phone would")
    p.add_argument("recording", type=Path, help="a recording (.npz)")
    p.add_argument("--to", required=True, help="HOST:PORT of `smartposer serve`")
    p.add_argument("--speed", type=float, default=1.0, help="times real time (default 1; > 0)")
    p.add_argument("--token", default=None, help="the receiver's token (default: $SMARTPOSER_TOKEN)")
    p.set_defaults(func=run_replay_cmd)


def parse_host_port(text: str, option: str = "--to") -> tuple[str, int]:
    """``HOST:PORT`` with a port in 1-65535 (a usage error otherwise)."""
    host, _, port = text.rpartition(":")
    if not host or not port.isdigit() or not 1 <= int(port) <= 65535:
        raise UsageError(f"{option} {text!r}: expected HOST:PORT with a port in 1-65535")
    return host, int(port)


def run_demo_cmd(args) -> int:
    from smartposer.live.demo import run_demo

    run_demo(args.out, args.seconds, open_browser=not args.no_open)
    return EXIT_OK


def run_view_cmd(args) -> int:
    from smartposer.export.checkpoint import load_runtime
    from smartposer.live.viewer import page_data, write_page
    from smartposer.runtime_ref.recording import load_recording

    rec = load_recording(args.recording)  # a bad recording fails here, before torch is loaded
    seconds = float(rec.phone_t[-1] - rec.phone_t[0]) if len(rec.phone_t) > 1 else 0.0
    say(f"[1/2] predicting {args.recording.name} ({seconds:.0f} s) with {args.checkpoint or 'the shipped model'}", flush=True)
    runtime = load_runtime(args.checkpoint)
    out = args.out or args.recording.with_suffix(".html")
    data = page_data(args.recording, runtime)
    write_page(data, out)
    say(f"[2/2] wrote {out} ({len(data['t'])} frames); open it in a browser (no network needed)")
    return EXIT_OK


def run_serve_cmd(args) -> int:
    from smartposer.export.checkpoint import load_runtime
    from smartposer.live.receiver import LiveServer

    if not 1 <= args.port <= 65534:
        raise UsageError(f"--port {args.port}: expected 1-65534 (the page takes PORT+1)")
    recorder = None
    if args.record is not None:
        from smartposer.live.recorder import SessionRecorder

        if args.record.is_symlink() or (args.record.exists() and not args.record.is_dir()):
            raise UsageError(f"--record {args.record}: not a folder")
        recorder = SessionRecorder(args.record)
    try:
        server = LiveServer(load_runtime(args.checkpoint), args.host, args.port, recorder=recorder).start()
    except OSError as exc:
        raise UsageError(f"--host {args.host} --port {args.port}: cannot listen ({exc.strerror or exc})") from None
    if recorder is not None:
        say(f"record:  each session to a new session log in {args.record}")
    say(f"samples: tcp://{args.host}:{server.port} (JSON lines: smartposer/live/wire.py)")
    say(f"token:   {server.token}   (senders: smartposer replay --token ..., or SMARTPOSER_TOKEN)")
    say(f"page:    {server.page_url}")
    try:
        while True:
            time.sleep(5)
            conn = server.current
            say(f"stats: {conn.stats() if conn else 'no session yet'}; refused: {dict(server.refused)}", flush=True)
    finally:
        server.stop()
        if recorder is not None:
            recorder.close()
            say(f"recorded {len(recorder.written)} session(s): {', '.join(str(p) for p in recorder.written) or 'none'}")


def run_replay_cmd(args) -> int:
    import math

    from smartposer.live.replay import replay

    host, port = parse_host_port(args.to)
    if not (math.isfinite(args.speed) and args.speed > 0):
        raise UsageError(f"--speed {args.speed}: expected a positive number")
    import os

    token = args.token if args.token is not None else os.environ.get("SMARTPOSER_TOKEN", "")
    if not token:
        raise UsageError("replay: no token; pass --token (printed by `smartposer serve`) or set SMARTPOSER_TOKEN")
    n = replay(args.recording, host, port, args.speed, token=token)
    say(f"sent {n} lines to {args.to}")
    return EXIT_OK
