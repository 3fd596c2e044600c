"""The streaming ONNX step against a naive export of the same model, op by op and as a ratio of times.

``python tools/onnx_step.py [--checkpoint CKPT] [--rounds 6] [--steps 600] [--profile]`` (a maintainer's
script, not installed: the evidence for ``export.onnx_streaming``'s hand-built graph) builds, side by side
in a temporary folder, from the same weights:

* ``ours``: the shipped streaming step (``export.onnx_export``, the graph of ``export.onnx_streaming``),
* ``traced``: the pruned step as ``torch.onnx.export`` traces it (the form shipped before it; for reference),
* ``naive``: a plain streaming export: roll the window in, run the whole network over it (both directions
  of every layer, every frame, every output), keep frame 119; traced and tidied the same way,

each as ``.onnx`` and as ``.ort`` (onnxruntime's converter), checks that they agree, then times one
streaming step of each on one thread, interleaved (round 1: every model, round 2: every model, ...), and
prints each model's best p50 over the rounds and its ratio to the naive export's. ``--profile`` adds
onnxruntime's profiler: per model the share of each op type and the costliest nodes. A benchmark, never a
test: it prints figures and never fails because a machine is slow or busy.
"""

from __future__ import annotations

import argparse
import collections
import io
import json
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np

from smartposer.runtime_ref.synthetic import random_frames


def naive_module(model):
    """roll_in + the whole network over the window + frame 119's outputs: what a plain export does."""
    import torch

    from smartposer.export.wrappers import roll_in

    class NaiveStreaming(torch.nn.Module):
        def __init__(self) -> None:
            super().__init__()
            self.model = model
            self.index = model.config.output_index

        def forward(self, frame, window_in):
            window = roll_in(window_in, frame)
            joints, distance = self.model(window)
            return joints[:, self.index], distance[:, self.index], window

    return NaiveStreaming().eval()


def _export_traced(module, spec, out: Path) -> Path:
    import onnx
    import torch

    from smartposer.export.config import ONNX_OPSET
    from smartposer.export.onnx_export import _dynamic_axes, _example_inputs
    from smartposer.export.onnx_tidy import fold_constants, name_initializers

    buf = io.BytesIO()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        torch.onnx.export(
            module,
            _example_inputs(spec),
            buf,  # type: ignore[arg-type]  # torch's stub names paths only; a file object works (and is documented)
            input_names=[t.name for t in spec.inputs],
            output_names=[t.name for t in spec.outputs],
            dynamic_axes=_dynamic_axes(spec),
            opset_version=ONNX_OPSET,
            do_constant_folding=True,
            dynamo=False,
        )
    proto = onnx.load_from_string(buf.getvalue())
    fold_constants(proto)
    name_initializers(proto)
    onnx.save(proto, out)
    return out


def build(model, sha256: str, folder: Path) -> dict[str, Path]:
    """ours / traced / naive, each as .onnx and .ort, in ``folder``."""
    from smartposer.export.config import ONNX_STREAMING
    from smartposer.export.onnx_export import convert_to_ort, export_onnx
    from smartposer.export.wrappers import StatelessStreaming

    onnx_files = {
        "ours": export_onnx(model, ONNX_STREAMING, folder / "ours.onnx", sha256),
        "traced": _export_traced(StatelessStreaming(model).eval(), ONNX_STREAMING, folder / "traced.onnx"),
        "naive": _export_traced(naive_module(model), ONNX_STREAMING, folder / "naive.onnx"),
    }
    files: dict[str, Path] = {}
    for name, path in onnx_files.items():
        files[f"{name}.onnx"] = path
        files[f"{name}.ort"] = convert_to_ort(path, folder / f"{name}.ort")
    return files


def _session(path: Path, profile_prefix: str | None = None):
    import onnxruntime as ort

    opts = ort.SessionOptions()
    opts.intra_op_num_threads = 1
    opts.inter_op_num_threads = 1
    opts.log_severity_level = 3
    if profile_prefix:
        opts.enable_profiling = True
        opts.profile_file_prefix = profile_prefix
    return ort.InferenceSession(str(path), opts, providers=["CPUExecutionProvider"])


def _stream(session, frames: np.ndarray, clock=time.perf_counter) -> tuple[np.ndarray, list[float]]:
    """Every step's joints and its time in ms on ``clock``."""
    window = np.zeros((1, 125, frames.shape[1]), np.float32)
    joints, times = [], []
    for f in frames:
        t0 = clock()
        j, _, window = session.run(["joints", "distance", "window_out"], {"frame": f[None], "window_in": window})
        times.append((clock() - t0) * 1e3)
        joints.append(j[0])
    return np.asarray(joints), times


#: the clocks every step is timed on: wall time, and the calling thread's CPU time (with one intra-op thread
#: onnxruntime runs every kernel on the caller's thread), which a busy machine's descheduling does not inflate
CLOCKS = {"wall": time.perf_counter, "cpu": time.thread_time}


def node_counts(path: Path) -> int:
    import onnx

    return len(onnx.load(str(path)).graph.node)


def profile(path: Path, frames: np.ndarray, folder: Path, top: int = 8) -> str:
    """onnxruntime's profiler over a stream: kernel time per op type and the costliest nodes."""
    session = _session(path, str(folder / f"profile_{path.stem}_{path.suffix[1:]}"))
    _stream(session, frames)
    events = json.loads(Path(session.end_profiling()).read_text())
    by_node: dict[tuple[str, str], float] = collections.defaultdict(float)
    for e in events:
        if e.get("cat") == "Node" and e["name"].endswith("_kernel_time"):
            by_node[(e["args"]["op_name"], e["name"].removesuffix("_kernel_time"))] += e["dur"]
    total = sum(by_node.values()) or 1.0
    by_op: dict[str, float] = collections.defaultdict(float)
    for (op, _), d in by_node.items():
        by_op[op] += d
    n = len(frames)
    lines = [
        f"{path.name}: {len(by_node)} nodes run, kernel time {total / n:.0f} us a step (profiled, so slower than timed)"
    ]
    lines.append(
        "  by op type: "
        + ", ".join(f"{op} {100 * d / total:.0f}%" for op, d in sorted(by_op.items(), key=lambda x: -x[1])[:top])
    )
    for (op, name), d in sorted(by_node.items(), key=lambda x: -x[1])[:top]:
        lines.append(f"    {op:<16} {name[:60]:<60} {d / n:7.1f} us  {100 * d / total:4.1f}%")
    return "\n".join(lines)


def run(
    checkpoint: Path | None = None, rounds: int = 6, steps: int = 600, warmup: int = 100, show_profile: bool = False
) -> dict:
    import torch

    from smartposer.export.checkpoint import DEFAULT_CHECKPOINT, load_checkpoint
    from smartposer.validation.bench import machine

    torch.set_num_threads(1)
    ck = load_checkpoint(checkpoint or DEFAULT_CHECKPOINT)
    frames = random_frames(np.random.default_rng(0), steps + warmup).astype(np.float32)
    with tempfile.TemporaryDirectory() as tmp:
        files = build(ck.model, ck.sha256, Path(tmp))
        sessions = {name: _session(path) for name, path in files.items()}
        reference, _ = _stream(sessions["naive.onnx"], frames)
        agree = {
            name: float(np.abs(_stream(s, frames[:200])[0] - reference[:200]).max()) for name, s in sessions.items()
        }
        p50s: dict[str, dict[str, list[float]]] = {c: {name: [] for name in files} for c in CLOCKS}
        for _ in range(rounds):
            for c, clock in CLOCKS.items():
                for name, s in sessions.items():
                    p50s[c][name].append(float(np.percentile(_stream(s, frames, clock)[1][warmup:], 50)))
        best = {c: {name: min(v) for name, v in by.items()} for c, by in p50s.items()}
        info = machine()
        print(
            f"machine: {info['cpu']}, {info['cores']} cores, {info['platform']}; onnxruntime "
            f"{info['versions']['onnxruntime']}"
        )
        print(
            f"one streaming step, 1 thread, {steps} timed steps after {warmup}, {rounds} interleaved rounds per clock; "
            "best p50 of the rounds"
        )
        ratios: dict[str, dict[str, float]] = {}
        for c in CLOCKS:
            print(f"{c} time:")
            print(
                f"  {'model':<12} {'nodes':>5} {'max |joints - naive|':>21} {'best p50 ms':>12} {'vs naive':>9}  p50 "
                f"per round (ms)"
            )
            for name in files:
                fmt = files[name].suffix[1:]
                ratio = best[c][name] / best[c][f"naive.{fmt}"]
                nodes = node_counts(files[name.replace(".ort", ".onnx")])
                print(
                    f"  {name:<12} {nodes:5d} {agree[name]:21.2e} {best[c][name]:12.3f} {ratio:8.2f}x  "
                    + " ".join(f"{x:.3f}" for x in p50s[c][name])
                )
            ratios[c] = {fmt: best[c][f"ours.{fmt}"] / best[c][f"naive.{fmt}"] for fmt in ("onnx", "ort")}
        for c, r in ratios.items():
            print(f"ours / naive, best p50 ({c} time): .onnx {r['onnx']:.2f}x, .ort {r['ort']:.2f}x")
        if show_profile:
            for name in ("ours.onnx", "traced.onnx", "naive.onnx"):
                print(profile(files[name], frames[:300], Path(tmp)))
    return {"best_p50_ms": best, "p50_ms": p50s, "ratio_to_naive": ratios, "max_abs_vs_naive": agree}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python tools/onnx_step.py", description=__doc__.splitlines()[0])
    p.add_argument("--checkpoint", type=Path, default=None, help="checkpoint (default: the shipped one)")
    p.add_argument("--rounds", type=int, default=6, help="interleaved rounds (default 6)")
    p.add_argument("--steps", type=int, default=600, help="timed steps per model and round (default 600)")
    p.add_argument("--warmup", type=int, default=100, help="untimed steps before them (default 100)")
    p.add_argument("--profile", action="store_true", help="add onnxruntime's op-by-op profile of each model")
    args = p.parse_args(argv)
    run(args.checkpoint, args.rounds, args.steps, args.warmup, args.profile)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
