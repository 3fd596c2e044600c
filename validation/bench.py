"""The latency benchmark: one streaming step per backend, p50/p99/max against the 40 ms budget.

A benchmark, never a test: it prints figures and never fails because a machine is slow. Run it as
``smartposer bench`` (runtime_ref and torch on the shipped checkpoint) or ``smartposer bench DIR`` (adds every
artifact of an export). It measures, per backend:

* one streaming step over ``--steps`` steps after ``--warmup`` (one thread; ONNX Runtime also all threads),
* the model load time,
* the window model's offline throughput (windows per second) at a few batch sizes,

records machine, versions and artifact hashes in ``bench.json`` and saves ``bench.png``.
"""

from __future__ import annotations

import logging
import os
import platform
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from smartposer.runtime_ref import SmartPoserRuntime, StreamingPoser, layout
from smartposer.runtime_ref.files import check_fixed_output, json_with_keys, matplotlib_png, write_json, write_plot
from smartposer.runtime_ref.synthetic import random_frames, random_windows

from .timing import BUDGET_MS, Latency, format_table, time_calls

logger = logging.getLogger(__name__)


def bench_runtime_ref(runtime, frames: np.ndarray, warmup: int) -> Latency:
    """runtime_ref's StreamingPoser over a runtime: numpy (float64 or float32) or the onnxruntime backend."""
    stream = StreamingPoser(runtime, layout.REPORT_ARM_SPAN_M)
    kind = getattr(runtime, "dtype", None) or f"{runtime.backend} backend"
    return time_calls(f"runtime_ref streaming step ({kind})", stream.push, list(frames), warmup)


def bench_torch_eager(model, frames: np.ndarray, warmup: int) -> Latency:
    """torch eager re-running the whole 125-frame window per frame (what a plain PyTorch app does)."""
    import torch

    buf = torch.as_tensor(np.repeat(frames[:1], layout.WINDOW, axis=0), dtype=torch.float32)[None].clone()

    def step(frame: np.ndarray) -> None:
        buf[0, :-1] = buf[0, 1:].clone()
        buf[0, -1] = torch.as_tensor(frame, dtype=torch.float32)
        with torch.no_grad():
            model(buf)

    return time_calls("torch eager, full window per step", step, list(frames), warmup)


def bench_ort_stream(path: Path, frames: np.ndarray, warmup: int, threads: int) -> tuple[Latency, float]:
    """One step of the stateless streaming model through the same backend the parity checks use."""
    from smartposer.export.backends import OrtStep

    t0 = time.perf_counter()
    backend = OrtStep(path, threads)
    load_s = time.perf_counter() - t0
    label = f"onnxruntime {path.name}, {'1 thread' if threads == 1 else f'{threads} threads'}"
    return time_calls(label, backend.step, list(frames), warmup), load_s


def throughput(run, windows: np.ndarray, batch: int, seconds: float = 1.5) -> float:
    """Windows per second for ``run(batch of windows)``, over at least ``seconds``."""
    x = windows[:batch]
    run(x)
    n, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        run(x)
        n += len(x)
    return n / (time.perf_counter() - t0)


DAY_FRAMES = 24 * 3600 * 25


def offline_recording(runtime, frames: np.ndarray, chunk: int = 256) -> dict[str, float]:
    """Frames per second of ``predict_recording`` (the pruned frame-119 path, batched across windows) and,
    on the same frames, of what it did before: the full network over every window, frame 119 kept."""
    from smartposer.runtime_ref.windows import recording_windows

    t0 = time.perf_counter()
    pruned_j, _ = runtime.predict_recording(frames, chunk=chunk)
    pruned_s = time.perf_counter() - t0
    views = recording_windows(frames, runtime.config)
    idx = runtime.config.output_index
    t0 = time.perf_counter()
    # .copy(): a slice of each chunk's (chunk, 125, 3, 3) result would keep the whole result alive (20 GB for a day)
    full_j = np.concatenate(
        [
            runtime.predict_windows(np.ascontiguousarray(views[k : k + chunk]), check=False)[0][:, idx].copy()
            for k in range(0, len(views), chunk)
        ]
    )
    full_s = time.perf_counter() - t0
    if not np.allclose(full_j.reshape(pruned_j.shape), pruned_j, atol=1e-5, rtol=0):
        raise AssertionError("predict_recording differs from the full network's frame 119")
    return {
        "frames": float(len(frames)),
        "full_network_fps": len(frames) / full_s,
        "predict_recording_fps": len(frames) / pruned_s,
    }


def machine() -> dict:
    import importlib.metadata as md

    versions: dict[str, str | None] = {}
    for pkg in ("numpy", "torch", "onnxruntime", "onnx", "coremltools"):
        try:
            versions[pkg] = md.version(pkg)
        except md.PackageNotFoundError:
            versions[pkg] = None
    cpu = platform.processor()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return {
        "platform": platform.platform(),
        "machine": platform.machine(),
        "cpu": cpu,
        "cores": os.cpu_count(),
        "python": platform.python_version(),
        "versions": versions,
    }


BENCH_JSON, BENCH_PNG = "bench.json", "bench.png"
#: an earlier ``bench.json``, by its fields: the only file of that name bench replaces
BENCH_RECOGNISER = json_with_keys("machine", "budget_ms", "streaming_step")


def _plot(rows: list[Latency], out: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8, 0.6 * len(rows) + 1.5))
    ax.boxplot([r.samples_ms for r in rows], vert=False, showfliers=False, whis=(1, 99))
    ax.set_yticks(range(1, len(rows) + 1), [r.name for r in rows])  # boxplot's labels= is deprecated in 3.9
    ax.set_xscale("log")
    ax.axvline(BUDGET_MS, color="r", ls="--", label="40 ms budget (25 Hz)")
    ax.axvline(BUDGET_MS / 10, color="orange", ls=":", label="1/10 of the budget")
    ax.set_xlabel("one streaming step (ms, log scale; whiskers p1-p99)")
    ax.legend(loc="lower right")
    fig.tight_layout()
    try:
        write_plot(fig, out, dpi=110)
    finally:
        plt.close(fig)


DEFAULT_OUT = Path("smartposer-bench")  # ignored by git: benchmark outputs are never tracked


def run(
    export_dir: Path | None = None,
    checkpoint: Path | None = None,
    steps: int = 2000,
    warmup: int = 200,
    out: Path | None = None,
    recording_frames: int = 1500,
    throughput_seconds: float = 1.5,
    log: Callable[[str], None] = logger.info,
) -> dict:
    """Benchmark every backend here; print the tables, write ``bench.json`` and ``bench.png`` to ``out``.

    ``export_dir`` adds its ONNX / .ort artifacts; ``out`` defaults to ``./smartposer-bench``.
    ``recording_frames``: length of the offline ``predict_recording`` run per backend (0 to skip);
    ``throughput_seconds``: how long each window-throughput figure is measured. ``log`` gets one line per
    stage while it runs (a full run takes minutes).
    """
    import torch

    from smartposer.export.checkpoint import DEFAULT_CHECKPOINT, load_checkpoint, to_bundle

    out_dir = Path(out) if out else DEFAULT_OUT
    check_fixed_output(out_dir / BENCH_JSON, BENCH_RECOGNISER, "bench report")  # before minutes of timing
    check_fixed_output(out_dir / BENCH_PNG, matplotlib_png, "plot")
    if export_dir:  # a wrong export folder is refused before the minutes of timing too, not after them
        from smartposer.runtime_ref.manifest import Manifest

        Manifest.read(export_dir)
    torch.set_num_threads(1)
    ckpt = load_checkpoint(checkpoint or DEFAULT_CHECKPOINT)
    t0 = time.perf_counter()
    runtime = SmartPoserRuntime(to_bundle(ckpt))
    loads = {"runtime_ref (from checkpoint)": time.perf_counter() - t0}
    frames = random_frames(np.random.default_rng(0), steps + warmup)
    runtime32 = SmartPoserRuntime(to_bundle(ckpt), dtype="float32")
    log(f"[1/4] streaming steps: runtime_ref float64, torch eager, runtime_ref float32 ({steps} timed steps each)")
    rows = [
        bench_runtime_ref(runtime, frames, warmup),
        bench_torch_eager(ckpt.model, frames, warmup),
        bench_runtime_ref(runtime32, frames, warmup),
    ]
    hashes = {}
    windows = random_windows(np.random.default_rng(1), 512).astype(np.float32)
    log(
        f"[2/4] window throughput: runtime_ref{' and the export' if export_dir else ''} ({throughput_seconds:g} s per "
        f"figure)"
    )
    tput: dict[str, dict[int, float]] = {
        "runtime_ref": {
            b: throughput(lambda x: runtime.predict_at_output(x, check=False), windows, b, throughput_seconds)
            for b in (1, 64, 512)
        },
    }
    if export_dir:
        from smartposer.export.backends import ort_session
        from smartposer.runtime_ref.manifest import Manifest, verified_path

        manifest = Manifest.read(export_dir)
        log(f"[3/4] the export's ONNX and .ort artifacts: {export_dir}")
        if manifest.entry("smartposer_streaming.onnx") and manifest.entry("smartposer.onnx"):
            rows.append(
                bench_runtime_ref(SmartPoserRuntime.from_export(export_dir, backend="onnxruntime"), frames, warmup)
            )
        for entry in manifest.artifacts:
            hashes[entry.file] = entry.sha256
            if entry.format not in ("onnx", "ort"):
                continue
            path = verified_path(export_dir, entry.file, manifest)
            if entry.kind == "streaming_stateless":
                for threads in (1, os.cpu_count() or 1):
                    lat, load_s = bench_ort_stream(path, frames, warmup, threads)
                    rows.append(lat)
                    loads[f"onnxruntime {entry.file}"] = load_s
            else:
                s = ort_session(path, 1)
                tput[f"onnxruntime {entry.file}"] = {
                    b: throughput(lambda x, s=s: s.run(None, {"window": x}), windows, b, throughput_seconds)
                    for b in (1, 64, 512)
                }
    offline: dict[str, dict[str, float]] = {}
    if recording_frames:
        log(f"[4/4] offline predict_recording over {recording_frames:,} frames, pruned and full network")
        rec = random_frames(np.random.default_rng(2), recording_frames)
        offline["runtime_ref numpy float64"] = offline_recording(runtime, rec)
        if export_dir and manifest.entry("smartposer_streaming.onnx") and manifest.entry("smartposer.onnx"):
            offline["runtime_ref onnxruntime backend"] = offline_recording(
                SmartPoserRuntime.from_export(export_dir, backend="onnxruntime"), rec
            )
    info = machine()
    log(f"machine: {info['cpu']}, {info['cores']} cores, {info['platform']}; budget {BUDGET_MS:.0f} ms per frame")
    log("one streaming step, one thread unless stated:")
    log(format_table(rows))
    base = rows[1]  # torch eager
    for r in rows:
        log(f"  {r.name}: p50 {r.p50 / base.p50:.2f}x the time of torch eager's full-window step (same run)")
    log("model load (s): " + ", ".join(f"{k} {v:.3f}" for k, v in loads.items()))
    log("window-model throughput, one thread (windows/s; runtime_ref computes frame 119 only):")
    for name, by_batch in tput.items():
        log(f"  {name}: " + ", ".join(f"batch {b}: {v:,.0f}" for b, v in by_batch.items()))
    if offline:
        log(f"offline predict_recording, one thread ({recording_frames:,} frames; a day is {DAY_FRAMES:,}):")
        for name, o in offline.items():
            log(
                f"  {name}: {o['predict_recording_fps']:,.0f} frames/s (a day in "
                f"{DAY_FRAMES / o['predict_recording_fps'] / 60:,.1f} min); "
                f"full network per window {o['full_network_fps']:,.0f} frames/s "
                f"({o['predict_recording_fps'] / o['full_network_fps']:.1f}x)"
            )
    report = {
        "machine": info,
        "checkpoint_sha256": ckpt.sha256,
        "artifact_sha256": hashes,
        "budget_ms": BUDGET_MS,
        "streaming_step": {r.name: r.summary() for r in rows},
        "load_seconds": loads,
        "throughput_windows_per_s": {k: {str(b): v for b, v in d.items()} for k, d in tput.items()},
        "offline_recording": offline,
    }
    write_json(out_dir / BENCH_JSON, report, BENCH_RECOGNISER, "bench report")
    _plot(rows, out_dir / BENCH_PNG)
    log(f"wrote {out_dir / 'bench.json'} and {out_dir / 'bench.png'}")
    return report
