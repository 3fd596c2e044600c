"""The live receiver as a user runs it: ``smartposer serve`` in a fresh interpreter, optionally with a
deliberately slowed model (its predictions wait for a gate file), and helpers to talk to it."""

from __future__ import annotations

import json
import signal
import socket
import subprocess
import sys
import time
import urllib.error
import urllib.request
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path

import pytest

#: ``smartposer serve`` behind a model whose predictions wait until the file GATE exists (if given)
BOOT = """
import os, sys, time
gate = sys.argv.pop(1)
if gate:
    from smartposer.runtime_ref.runtime import BatchedRuntime
    real = BatchedRuntime.predict_at_output
    def slowed(self, *args, **kwargs):
        while not os.path.exists(gate):
            time.sleep(0.01)
        return real(self, *args, **kwargs)
    BatchedRuntime.predict_at_output = slowed
from smartposer.cli import main
sys.exit(main(["serve", *sys.argv[1:]]))
"""


def poll_until(check: Callable[[], bool], what: str | Callable[[], str], guard_s: float = 120.0) -> None:
    """Poll ``check`` until it holds. ``guard_s`` only turns a hang into a failure: the outcome never depends on
    how fast the machine is. ``what`` names the awaited event (a callable: made when it is needed)."""
    end = time.monotonic() + guard_s
    while not check():
        assert time.monotonic() < end, f"never: {what() if callable(what) else what}"
        time.sleep(0.05)


@pytest.fixture
def until() -> Callable[..., None]:
    """``until(check, what)``: ``poll_until``, for a test that watches an in-process receiver."""
    return poll_until


def free_port_pair(host: str = "127.0.0.1") -> int:
    """A port P with P and P + 1 free just now (serve takes both)."""
    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    for _ in range(50):
        with socket.socket(family) as a:
            a.bind((host, 0))
            port = a.getsockname()[1]
            if port >= 65534:
                continue
            with socket.socket(family) as b:
                try:
                    b.bind((host, port + 1))
                except OSError:
                    continue
            return port
    raise AssertionError("no free port pair")


@dataclass
class Served:
    """A running ``smartposer serve``: its process, the token and ports it printed."""

    proc: subprocess.Popen
    host: str
    port: int
    http_port: int
    token: str
    printed: list[str] = field(default_factory=list)
    gate: Path | None = None
    output: str = ""

    @property
    def to(self) -> str:
        return f"[{self.host}]:{self.port}" if ":" in self.host else f"{self.host}:{self.port}"

    def get(self, path: str, token: str | None = None, host_header: str | None = None) -> tuple[int, bytes]:
        host = f"[{self.host}]" if ":" in self.host else self.host
        url = f"http://{host}:{self.http_port}{path}?token={self.token if token is None else token}"
        req = urllib.request.Request(url, headers={"Host": host_header} if host_header else {})
        try:
            with urllib.request.urlopen(req, timeout=30) as r:
                return r.status, r.read()
        except urllib.error.HTTPError as e:
            return e.code, e.read()

    def stats(self) -> dict:
        code, body = self.get("/stats")
        assert code == 200, (code, body)
        return json.loads(body)

    def wait_for(self, cond: Callable[[dict], bool], what: str, guard_s: float = 120.0) -> dict:
        """Poll ``/stats`` until ``cond`` holds (``poll_until``)."""
        last: list[dict] = [{}]

        def met() -> bool:
            last[0] = self.stats()
            return cond(last[0])

        poll_until(met, lambda: f"{what}; last /stats: {last[0]}", guard_s)
        return last[0]

    def open_gate(self) -> None:
        if self.gate is not None:
            self.gate.write_text("open")

    def threads(self) -> int:
        status = Path(f"/proc/{self.proc.pid}/status").read_text()
        return int(next(ln.split()[1] for ln in status.splitlines() if ln.startswith("Threads:")))

    def stop(self) -> str:
        """Ctrl-C, as a user stops it; returns everything it printed (stdout and stderr)."""
        if self.proc.poll() is None:
            self.open_gate()
            self.proc.send_signal(signal.SIGINT)
            try:
                out, err = self.proc.communicate(timeout=60)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                out, err = self.proc.communicate()
            self.output = "\n".join(self.printed) + "\n" + out + err
        return self.output


@pytest.fixture
def serve(repo, tmp_path) -> Iterator[Callable[..., Served]]:
    """``serve(*args, env=None, slowed=False, host="127.0.0.1")``: start ``smartposer serve`` and wait for the
    lines it prints; ``slowed``: its model's predictions wait until ``Served.open_gate()``. Stopped after
    the test."""
    started: list[Served] = []

    def start(*args: str, env: dict | None = None, slowed: bool = False, host: str = "127.0.0.1") -> Served:
        import os

        gate = tmp_path / f"gate{len(started)}" if slowed else None
        full_env = {k: v for k, v in os.environ.items() if k != "SMARTPOSER_TOKEN"}
        full_env.update(env or {})
        for _ in range(3):  # a port taken between the probe and the bind: try another
            port = free_port_pair(host)
            argv = [sys.executable, "-c", BOOT, str(gate or ""), "--host", host, "--port", str(port), *args]
            proc = subprocess.Popen(
                argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=repo, env=full_env
            )
            printed = []
            for line in proc.stdout:
                printed.append(line.rstrip("\n"))
                if line.startswith("page:"):
                    break
            if printed and printed[-1].startswith("page:"):
                token = next(ln.split()[1] for ln in printed if ln.startswith("token:"))
                served = Served(proc, host, port, port + 1, token, printed, gate)
                started.append(served)
                return served
            err = proc.communicate(timeout=60)[1]
            if "cannot listen" not in err:
                raise AssertionError(f"serve did not start: {printed} {err}")
        raise AssertionError("serve: no free port")

    yield start
    for s in started:
        s.stop()


@pytest.fixture(scope="session")
def recording_file(tmp_path_factory) -> Path:
    """A 20 s simulated session (8 s of calibration, then live) as a recording file."""
    from smartposer.training.simulator.procedural import simulate_session

    return simulate_session(3004, 20.0).save(tmp_path_factory.mktemp("live-rec") / "session.npz")


@pytest.fixture(scope="session")
def hello() -> Callable[..., bytes]:
    """``hello(token, span=1.7)``: a hello line."""

    def make(token: str, span: float = 1.7) -> bytes:
        return json.dumps({"type": "hello", "arm_span": span, "token": token}).encode() + b"\n"

    return make
