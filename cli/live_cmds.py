"""``smartposer view``, ``serve`` and ``replay``: parse, call ``smartposer.live``, print."""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

from smartposer.runtime_ref.errors import EXIT_OK, UsageError

from .output import say


def register(sub, common: argparse.ArgumentParser) -> None:
    p = sub.add_parser(
        "demo", parents=[common], help="the first run: a simulated session, the shipped model, the viewer page (opened)"
    )
    p.add_argument(
        "--out",
        type=Path,
        default=Path("smartposer-demo"),
        help="folder for the session and the page (default: ./smartposer-demo)",
    )
    p.add_argument("--seconds", type=float, default=30.0, help="length of the simulated session (default 30)")
    p.add_argument("--no-open", action="store_true", help="do not open a browser; just print the page's path")
    p.set_defaults(func=run_demo_cmd)

    p = sub.add_parser(
        "view", parents=[common], help="a self-contained HTML page that plays a recording's predicted (and true) arm"
    )
    p.add_argument("recording", type=Path, help="a recording (.npz, the documented format)")
    p.add_argument("--checkpoint", type=Path, default=None, help="default: the shipped checkpoint")
    p.add_argument("--out", type=Path, default=None, help="the page to write (default: RECORDING with .html)")
    p.set_defaults(func=run_view_cmd)

    p = sub.add_parser(
        "serve", parents=[common], help="live receiver: samples in over TCP JSON lines, the arm on a live page"
    )
    p.add_argument("--port", type=int, default=9000, help="TCP port for samples (the page is on PORT+1; default 9000)")
    p.add_argument(
        "--host",
        default="127.0.0.1",
        help="address to bind, IPv4 or IPv6 (default loopback; 0.0.0.0 or :: for a phone on the same Wi-Fi)",
    )
    p.add_argument("--checkpoint", type=Path, default=None, help="default: the shipped model (numpy, no torch needed)")
    p.add_argument(
        "--token",
        default=None,
        help=f"the token senders and the page must present (default: ${TOKEN_ENV}, else a random one, printed)",
    )
    p.add_argument(
        "--record",
        type=Path,
        default=None,
        metavar="DIR",
        help="write each session's samples, as they arrived, to a new session log in DIR (docs/collect.md)",
    )
    p.set_defaults(func=run_serve_cmd)

    p = sub.add_parser(
        "replay", parents=[common], help="stream a recording to a receiver at real speed, as a phone would"
    )
    p.add_argument("recording", type=Path, help="a recording (.npz)")
    p.add_argument("--to", required=True, help="HOST:PORT of `smartposer serve` ([ADDRESS]:PORT for IPv6)")
    p.add_argument("--speed", type=float, default=1.0, help="times real time (default 1; 0.01 to 1000)")
    p.add_argument(
        "--token",
        default=None,
        help=f"the receiver's token (prefer ${TOKEN_ENV}: a token in the arguments is visible to every user in ps)",
    )
    p.set_defaults(func=run_replay_cmd)
    _register_bench(sub, common)


TOKEN_ENV = "SMARTPOSER_TOKEN"
SHORT_TOKEN = 12  # characters; a shorter token is easy to guess
#: the length of the token serve makes (``live.receiver``: 16 random bytes as hexadecimal)
DEFAULT_TOKEN_CHARS = 32


def _register_bench(sub, common: argparse.ArgumentParser) -> None:
    p = sub.add_parser(
        "bench-live",
        parents=[common],
        help="does the live receiver keep real time with every core busy? (25 Hz over loopback, latency p50/p99)",
    )
    p.add_argument(
        "--seconds", type=float, default=40.0, help="length of the simulated session (default 40; 8 s calibration)"
    )
    p.add_argument(
        "--busy", type=int, default=None, help="spinning processes beside the receiver (default: one per core)"
    )
    p.add_argument("--checkpoint", type=Path, default=None, help="default: the shipped model (numpy)")
    p.add_argument("--json", action="store_true", help="print the figures as one JSON object")
    p.set_defaults(func=run_bench_live_cmd)


def run_bench_live_cmd(args) -> int:
    import json

    from smartposer.live.latency import GOAL_FRACTION, GOAL_P99_S, live_latency

    r = live_latency(_serve_runtime(args.checkpoint), args.seconds, args.busy)
    if args.json:
        say(json.dumps(r))
        return EXIT_OK
    p50, p99 = r["latency_p50_s"], r["latency_p99_s"]
    say(
        f"{r['busy_processes']} busy process(es) on {r['cores']} core(s), {r['seconds']:.0f} s at 25 Hz over loopback: "
        f"{r['poses']} poses of {r['windows_due']} due windows ({100 * r['pose_fraction']:.1f} %; "
        f"{r['skipped_windows']} skipped as stale), latency p50 {1000 * (p50 or 0):.1f} ms, "
        f"p99 {1000 * (p99 or 0):.1f} ms"
    )
    verdict = "met" if r["goal_met"] else "NOT met"
    say(f"goal (>= {100 * GOAL_FRACTION:.0f} % of poses, p99 <= {1000 * GOAL_P99_S:.0f} ms): {verdict}")
    return EXIT_OK


#: replay's --speed range: slower than 1/100 real time is a stalled sender, faster than 1000x floods the receiver
MIN_SPEED, MAX_SPEED = 0.01, 1000.0


def parse_host_port(text: str, option: str = "--to") -> tuple[str, int]:
    """``HOST:PORT`` (``[ADDRESS]:PORT`` for IPv6) with a port in 1-65535 (a usage error otherwise)."""
    host, _, port = text.rpartition(":")
    if host.startswith("[") and host.endswith("]"):
        host = host[1:-1]
    elif ":" in host:
        raise UsageError(f"{option} {text!r}: put an IPv6 address in brackets, e.g. [::1]:9000")
    if not host or not port.isdigit() or not 1 <= int(port) <= 65535:
        raise UsageError(f"{option} {text!r}: expected HOST:PORT with a port in 1-65535")
    return host, int(port)


def run_demo_cmd(args) -> int:
    from smartposer.live.demo import run_demo

    run_demo(args.out, args.seconds, open_browser=not args.no_open)
    return EXIT_OK


def run_view_cmd(args) -> int:
    from smartposer.export.checkpoint import load_runtime
    from smartposer.live.viewer import check_page_out, page_data, write_page
    from smartposer.runtime_ref.recording import load_recording

    out = args.out or args.recording.with_suffix(".html")
    check_page_out(out, args.recording)  # the recording itself, or a file that is not a page: refused first
    rec = load_recording(args.recording)  # a bad recording fails here, before torch is loaded
    seconds = float(rec.phone_t[-1] - rec.phone_t[0]) if len(rec.phone_t) > 1 else 0.0
    say(
        f"[1/2] predicting {args.recording.name} ({seconds:.0f} s) with {args.checkpoint or 'the shipped model'}",
        flush=True,
    )
    runtime = load_runtime(args.checkpoint)
    data = page_data(args.recording, runtime)
    write_page(data, out)
    shown = len(data["t"])
    cut = f"the first {shown} of {data['frames_total']} frames" if data["truncated"] else f"{shown} frames"
    say(f"[2/2] wrote {out} ({cut}); open it in a browser (no network needed)")
    return EXIT_OK


def _serve_runtime(checkpoint: Path | None):
    if checkpoint is None:  # the shipped checkpoint's numpy bundle (package data): no torch to load
        from smartposer.runtime_ref import SmartPoserRuntime

        # float32: the same maths ~1e-6 from float64, and about a third of its time per step (docs/benchmarks.md)
        return SmartPoserRuntime.from_bundle(dtype="float32")
    from smartposer.export.checkpoint import load_runtime

    return load_runtime(checkpoint)


def run_serve_cmd(args) -> int:
    from smartposer.live.receiver import LiveServer

    if not 1 <= args.port <= 65534:
        raise UsageError(f"--port {args.port}: expected 1-65534 (the page takes PORT+1)")
    if not args.host.strip():
        raise UsageError(
            f"--host {args.host!r}: name the address to bind: 127.0.0.1 (this machine), "
            "0.0.0.0 (every IPv4 interface) or :: (every interface)"
        )
    token = args.token if args.token is not None else os.environ.get(TOKEN_ENV) or None
    if token is not None and not token.strip():
        raise UsageError(f"--token / ${TOKEN_ENV}: the token must not be empty or blank")
    recorder = None
    if args.record is not None:
        from smartposer.live.recorder import SessionRecorder

        if args.record.is_symlink() or (args.record.exists() and not args.record.is_dir()):
            raise UsageError(f"--record {args.record}: not a folder")
        recorder = SessionRecorder(args.record)
    runtime = _serve_runtime(args.checkpoint)
    try:
        server = LiveServer(runtime, args.host, args.port, token=token, recorder=recorder).start()
    except OSError as exc:
        raise UsageError(f"--host {args.host} --port {args.port}: cannot listen ({exc.strerror or exc})") from None
    if args.token is not None:
        say(f"note: --token is visible to every user of this machine (ps); prefer {TOKEN_ENV}", file=sys.stderr)
    if recorder is not None:
        say(f"record:  each session to a new session log in {args.record}")
    say(f"samples: {server.sample_url} (JSON lines: smartposer/live/wire.py)")
    say(f"token:   {server.token}")
    say(
        f"senders: {TOKEN_ENV}=<the token> smartposer replay RECORDING --to {server.sample_url[6:]}   "
        f"(the environment, not --token: arguments are visible to every user in ps)"
    )
    if len(server.token) < SHORT_TOKEN:
        say(
            f"note:    a token of {len(server.token)} characters is easy to guess; anyone who can reach the port "
            f"may try (the default is {DEFAULT_TOKEN_CHARS} random hexadecimal characters)"
        )
    say(f"page:    {server.page_url}", flush=True)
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
    if not (math.isfinite(args.speed) and MIN_SPEED <= args.speed <= MAX_SPEED):
        raise UsageError(f"--speed {args.speed}: expected {MIN_SPEED:g} to {MAX_SPEED:g} times real time")
    token = args.token if args.token is not None else os.environ.get(TOKEN_ENV, "")
    if not token:
        raise UsageError(f"replay: no token; set {TOKEN_ENV} to the one `smartposer serve` printed")
    if args.token is not None:
        say(f"note: --token is visible to every user of this machine (ps); prefer {TOKEN_ENV}", file=sys.stderr)
    n = replay(args.recording, host, port, args.speed, token=token)
    say(f"sent {n} lines to {args.to}")
    return EXIT_OK
