"""``smartposer bench-live``: does the receiver keep real time on a starved CPU?

A simulated session is streamed at real speed (25 Hz) over loopback by a sender in its own process (a
phone's stand-in, ``replay``), to a ``LiveServer`` in this one, while ``busy`` other processes spin (by
default one per core: both cores of a 2-core laptop busy). The answer is the receiver's own ``/stats``:
the share of due windows that got a pose (the rest were skipped as stale, the newest-window policy) and the
latency from a sample's arrival to its pose, p50 and p99. The goal: >= 90 % of the poses, p99 <= 0.2 s.
"""

from __future__ import annotations

import logging
import multiprocessing
import os
import signal
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

from smartposer.runtime_ref.errors import UsageError

from .receiver import LiveServer
from .replay import replay

logger = logging.getLogger(__name__)

GOAL_FRACTION = 0.9
GOAL_P99_S = 0.2


def _start_held(process: Any) -> None:
    """``process.start()`` with SIGINT and SIGTERM held back until it returns, then delivered. A spawned child
    reads its start-up data from a pipe that ``start`` writes; an interrupt raised in the middle of that write
    left the child reading half of it (``EOFError`` and a traceback on the shared stderr) and, its pid not yet
    known, outside the ``finally`` that stops the children. Python runs signal handlers in the main thread only,
    so this holds them there; elsewhere it just starts."""
    if threading.current_thread() is not threading.main_thread():
        process.start()
        return
    held: list[int] = []

    def hold(signum: int, _frame: object) -> None:
        held.append(signum)

    previous = {sig: signal.signal(sig, hold) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        process.start()
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
        for signum in dict.fromkeys(held):  # each once, in the order they came: the restored handler acts on it
            signal.raise_signal(signum)


def _child_signals() -> None:
    """In a child: Ctrl-C (sent to the whole process group) and SIGTERM are the parent's to handle (it stops
    its children in its ``finally``): no second traceback from each child."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)


def _spin(parent: int) -> None:
    """A busy loop: one core's worth of competition, ending when ``parent`` (its pid, given by the parent: a
    child that starts after its parent died sees the re-parenting at once) is gone, even by SIGKILL."""
    _child_signals()
    while os.getppid() == parent:
        for _ in range(200_000):
            pass


def _send(recording: str, port: int, token: str) -> None:
    _child_signals()
    try:
        replay(Path(recording), "127.0.0.1", port, 1.0, token=token)
    except (OSError, ValueError) as exc:  # the receiver went away (the parent stopped): one line, exit 1
        print(f"bench-live sender: {exc}", file=sys.stderr)
        sys.exit(1)


def live_latency(runtime: Any, seconds: float = 40.0, busy: int | None = None, seed: int = 0) -> dict[str, Any]:
    """Run one real-time session against a receiver with ``busy`` spinning processes; its figures."""
    from smartposer.training.simulator.procedural import simulate_session

    if not 15 <= seconds <= 600:
        raise UsageError(f"--seconds {seconds}: choose 15-600 (the first 8 s are calibration)")
    busy = (os.cpu_count() or 1) if busy is None else busy
    if not 0 <= busy <= 64:
        raise UsageError(f"--busy {busy}: choose 0-64 spinning processes")
    ctx = multiprocessing.get_context("spawn")
    with tempfile.TemporaryDirectory(prefix="smartposer-bench-live-") as tmp:
        rec = simulate_session(seed, seconds).save(Path(tmp) / "session.npz")
        server = LiveServer(runtime, "127.0.0.1", 0, http_port=0).start()
        spinners = [ctx.Process(target=_spin, args=(os.getpid(),), daemon=True) for _ in range(busy)]
        sender = None
        try:
            for p in spinners:
                _start_held(p)
            logger.info(
                "streaming %.0f s at 25 Hz over loopback with %d busy process(es) on %d core(s)",
                seconds,
                busy,
                os.cpu_count() or 1,
            )
            t0 = time.perf_counter()
            sender = ctx.Process(target=_send, args=(str(rec), server.port, server.token))
            _start_held(sender)
            sender.join()
            conn = server.current
            if sender.exitcode != 0 or conn is None:
                raise UsageError(f"bench-live: the sender failed (exit {sender.exitcode})")
            conn.drained.wait()
            wall = time.perf_counter() - t0
            stats = conn.stats()
        finally:  # also on Ctrl-C and SIGTERM (cli.main turns it into an interrupt): no process left behind
            children = [p for p in [*spinners, sender] if p is not None and p.pid is not None]
            for p in children:
                p.terminate()
            for p in children:
                p.join(timeout=10)
                if p.is_alive():
                    p.kill()
                    p.join()
            server.stop()
    due = stats["windows_due"]
    fraction = stats["poses"] / due if due else 0.0
    p99 = stats["latency"]["p99_s"]
    return {
        "seconds": seconds,
        "busy_processes": busy,
        "cores": os.cpu_count(),
        "wall_s": round(wall, 2),
        "windows_due": due,
        "poses": stats["poses"],
        "skipped_windows": stats["skipped_windows"],
        "pose_fraction": round(fraction, 4),
        "latency_p50_s": stats["latency"]["p50_s"],
        "latency_p99_s": p99,
        "goal_met": bool(fraction >= GOAL_FRACTION and p99 is not None and p99 <= GOAL_P99_S),
        "lines": stats["lines"],
        "dropped": stats["dropped"],
    }
