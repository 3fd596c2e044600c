"""A day at 25 Hz through runtime_ref's streaming path (a benchmark, not a test).

``smartposer bench --soak [DIR] [--frames 2160000]`` pushes frames from a repeating simulated recording (so
the stream looks like motion) and reports resident memory at the start and the end, the wall time, and
whether the pose at every sampled step is identical to a fresh prediction of the same 125-frame window
(no state drift). It fails (exit 1) on a mismatch or on memory growth beyond ``--max-growth-mib``.
"""

from __future__ import annotations

import logging
import resource
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from smartposer.runtime_ref import PoseRuntime, SmartPoserRuntime, StreamingPoser, layout

logger = logging.getLogger(__name__)

DAY_FRAMES = int(24 * 3600 * layout.RATE_HZ)
SOAK_BACKENDS = ("numpy", "onnxruntime")


@dataclass(frozen=True)
class SoakReport:
    frames: int
    seconds: float
    rss_start_mib: float
    rss_end_mib: float
    checked: int  # sampled steps compared with a fresh prediction
    mismatches: int

    @property
    def growth_mib(self) -> float:
        return self.rss_end_mib - self.rss_start_mib

    def failed(self, max_growth_mib: float) -> bool:
        """Drift (a sampled pose differs from a fresh window's) or memory grown beyond ``max_growth_mib``."""
        return bool(self.mismatches) or self.growth_mib > max_growth_mib


def rss_mib() -> float:
    """Current resident set size (Linux /proc; elsewhere the peak from getrusage)."""
    try:
        pages = int(Path("/proc/self/statm").read_text().split()[1])
        return pages * resource.getpagesize() / 2**20
    except OSError:
        return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def soak(
    runtime: PoseRuntime, frames: np.ndarray, n: int, sample_every: int, log: Callable[[str], None] = logger.info
) -> SoakReport:
    """Push ``n`` frames (``frames`` repeated) through a ``StreamingPoser``; every ``sample_every``-th full
    window, compare its pose with a fresh prediction of the same window."""
    stream = StreamingPoser(runtime, layout.REPORT_ARM_SPAN_M)
    W = layout.WINDOW
    mismatches, checked = 0, 0
    start_rss = rss_mib()
    t0 = time.perf_counter()
    T = len(frames)
    for k in range(n):
        out = stream.push(frames[k % T], timestamp=k / layout.RATE_HZ)
        if k >= W - 1 and k % sample_every == 0:
            idx = np.arange(k - W + 1, k + 1) % T
            j, d = runtime.predict_at_output(frames[idx][None])  # fresh prediction, same window
            checked += 1
            fresh = (
                out is not None and out.frame_index == k - layout.OUTPUT_LAG and np.array_equal(out.joints_span, j[0])
            )
            if not fresh:
                mismatches += 1
        if k and k % (n // 10 or 1) == 0:
            log(f"  {k:>9,} frames, {time.perf_counter() - t0:7.1f} s, RSS {rss_mib():.1f} MiB")
    return SoakReport(
        frames=n,
        seconds=time.perf_counter() - t0,
        rss_start_mib=start_rss,
        rss_end_mib=rss_mib(),
        checked=checked,
        mismatches=mismatches,
    )


#: a soak's largest run: a week at 25 Hz (a day is 2.16 M frames)
MAX_SOAK_FRAMES = 7 * DAY_FRAMES


def run_soak(
    frames: int = DAY_FRAMES,
    sample_every: int = 10_000,
    checkpoint: Path | None = None,
    export_dir: Path | None = None,
    backend: str = "numpy",
    log: Callable[[str], None] = logger.info,
) -> SoakReport:
    """``soak`` on the runtime of ``export_dir`` (verified; ``backend`` numpy or onnxruntime) or of
    ``checkpoint`` (default: the shipped one), over a 120 s simulated session repeated to ``frames``."""
    from smartposer.export.checkpoint import load_runtime
    from smartposer.runtime_ref.errors import UsageError
    from smartposer.runtime_ref.recording_pipeline import process_recording
    from smartposer.training.simulator.procedural import simulate_session

    if not 1 <= frames <= MAX_SOAK_FRAMES:
        raise UsageError(f"--frames {frames}: 1 to {MAX_SOAK_FRAMES:,} (a week at 25 Hz)")
    if sample_every < 1:
        raise UsageError(f"--sample-every {sample_every}: needs to be at least 1")
    if backend not in SOAK_BACKENDS:
        raise UsageError(f"--backend {backend!r}: one of {', '.join(SOAK_BACKENDS)}")
    if backend != "numpy" and export_dir is None:
        raise UsageError(f"--backend {backend} runs an export's ONNX models: give the export folder (DIR)")
    if export_dir is not None and checkpoint is not None:
        raise UsageError("--soak runs either an export folder (DIR) or --checkpoint, not both")
    runtime: PoseRuntime = (
        SmartPoserRuntime.from_export(export_dir, backend=backend) if export_dir else load_runtime(checkpoint)
    )
    features = process_recording(simulate_session(5000, 120.0)).features
    return soak(runtime, features, frames, sample_every, log)
