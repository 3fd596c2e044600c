"""Every backend behind two small interfaces, so parity and latency treat them alike.

* window backends: ``run(windows (N, 125, 25)) -> joints (N, 125, 9), distance (N, 125)``
* stream backends: ``reset()`` then ``step(frame (25,)) -> {"joints": (9,), "distance": (), "window_out":
  (125, 25)}`` per pushed frame (``window_out`` where the artifact returns its window); a fresh stream
  starts from the empty (zero) window, whose first frame fills it.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Protocol

import numpy as np

from smartposer.runtime_ref import SmartPoserRuntime, StreamingPoser, layout

from .config import WINDOW_STATE, WINDOW_STATE_LOW

N9 = layout.N_OUTPUTS


class StepBackend(Protocol):
    name: str

    def reset(self) -> None: ...

    def step(self, frame: np.ndarray) -> dict[str, np.ndarray]: ...


def run_stream(backend: StepBackend, frames: np.ndarray) -> dict[str, np.ndarray]:
    """Every output of every step, stacked: {"joints": (T, 9), "distance": (T,), ["window_out": (T, 125, 25)]}.

    A backend with ``run_all(frames)`` replays the whole stream itself (the Core ML interpreter, batched);
    its results are those of stepping, which ``tests/test_coreml_interpreter.py`` checks."""
    backend.reset()
    if hasattr(backend, "run_all"):
        return backend.run_all(frames)
    outs = [backend.step(f) for f in frames]
    return {k: np.stack([np.asarray(o[k]) for o in outs]) for k in outs[0]}


# -- runtime_ref (the reference) -----------------------------------------------------------------------
class RuntimeRefWindow:
    def __init__(self, runtime: SmartPoserRuntime) -> None:
        self.name, self.runtime = "runtime_ref", runtime

    def run(self, windows):
        j, d = self.runtime.predict_windows(windows)
        return j.reshape(len(windows), -1, N9), d


class RuntimeRefStep:
    """Reference stream; during the first pushes (no n-5 frame yet) it reports NaN, which parity skips."""

    def __init__(self, runtime: SmartPoserRuntime) -> None:
        self.name, self.runtime = "runtime_ref", runtime
        self.reset()

    def reset(self) -> None:
        self.stream = StreamingPoser(self.runtime, layout.REPORT_ARM_SPAN_M)

    def step(self, frame):
        out = self.stream.push(frame)
        window = self.stream.current_window()
        if out is None:
            return {"joints": np.full(N9, np.nan), "distance": np.nan, "window_out": window}
        return {
            "joints": out.joints_span.reshape(N9),
            "distance": out.distance_m / self.stream.arm_span,
            "window_out": window,
        }

    def run_all(self, frames: np.ndarray) -> dict[str, np.ndarray]:
        """The stream through ``StreamingPoser.push_many``: the same pushes, the model batched over steps."""
        self.reset()
        windows: list[np.ndarray] = []
        poses = self.stream.push_many(frames, windows_out=windows)
        joints = np.stack([np.full(N9, np.nan) if p is None else p.joints_span.reshape(N9) for p in poses])
        distance = np.array([np.nan if p is None else p.distance_m / self.stream.arm_span for p in poses])
        return {"joints": joints, "distance": distance, "window_out": np.stack(windows)}


# -- torch ---------------------------------------------------------------------------------------------
class TorchWindow:
    def __init__(self, model) -> None:
        self.name, self.model = "torch", model

    def run(self, windows):
        import torch

        with torch.no_grad():
            j, d = self.model(torch.as_tensor(windows, dtype=torch.float32))
        return j.numpy(), d.numpy()


def ort_session(path: Path, threads: int = 1):
    import onnxruntime as ort

    opts = ort.SessionOptions()
    opts.intra_op_num_threads = threads
    opts.inter_op_num_threads = 1
    opts.log_severity_level = 3
    return ort.InferenceSession(str(path), opts, providers=["CPUExecutionProvider"])


class OrtWindow:
    def __init__(self, path: Path, threads: int = 1) -> None:
        self.name = f"onnxruntime ({Path(path).suffix[1:]})"
        self.session = ort_session(path, threads)

    def run(self, windows):
        j, d = self.session.run(["joints", "distance"], {"window": windows.astype(np.float32)})
        return j, d


class OrtStep:
    def __init__(self, path: Path, threads: int = 1) -> None:
        self.name = f"onnxruntime ({Path(path).suffix[1:]})"
        self.session = ort_session(path, threads)
        self.reset()

    def reset(self) -> None:
        self.window = np.zeros((1, layout.WINDOW, layout.N_FEATURES), np.float32)

    def step(self, frame):
        j, d, self.window = self.session.run(
            ["joints", "distance", "window_out"], {"frame": frame[None].astype(np.float32), "window_in": self.window}
        )
        return {"joints": j[0], "distance": float(d[0]), "window_out": self.window[0]}


# -- ONNX reference evaluator (an independent implementation of the ONNX ops) -------------------------
class OnnxReferenceWindow:
    def __init__(self, path: Path) -> None:
        from .onnx_reference import reference_evaluator

        self.name, self.ev = "onnx.reference", reference_evaluator(str(path))

    def run(self, windows):
        j, d = self.ev.run(["joints", "distance"], {"window": windows.astype(np.float32)})
        return j, d


class OnnxReferenceStep(OrtStep):
    def __init__(self, path: Path) -> None:
        from .onnx_reference import reference_evaluator

        self.name, self.session = "onnx.reference", reference_evaluator(str(path))
        self.reset()


# -- Core ML: the program interpreter (every platform) and real Core ML (macOS) --------------------------
class CoreMLInterpreterWindow:
    def __init__(self, path: Path) -> None:
        from .coreml_interpreter import CoreMLProgram

        self.name, self.program = "coreml interpreter", CoreMLProgram(path)

    def run(self, windows):
        outs = [
            self.program.predict_batch({"window": windows[k : k + INTERPRETER_RUNS, None].astype(np.float32)})
            for k in range(0, len(windows), INTERPRETER_RUNS)
        ]
        return (np.concatenate([o["joints"][:, 0] for o in outs]), np.concatenate([o["distance"][:, 0] for o in outs]))


#: runs per interpreter batch: large enough that the per-op Python cost is shared, small enough to bound memory
INTERPRETER_RUNS = 128


class CoreMLInterpreterStep:
    def __init__(self, path: Path) -> None:
        from .coreml_interpreter import CoreMLProgram

        self.name, self.program = "coreml interpreter", CoreMLProgram(path)
        self.stateful = bool(self.program.state_names)
        self.reset()

    def reset(self) -> None:
        self.state = self.program.make_state() if self.stateful else None
        self.window = np.zeros((1, layout.WINDOW, layout.N_FEATURES), np.float32)

    def step(self, frame):
        inputs = {"frame": frame[None].astype(np.float32)}
        if not self.stateful:
            inputs["window_in"] = self.window
        out = self.program.predict(inputs, self.state)
        result = {"joints": out["joints"][0], "distance": float(out["distance"][0])}
        if not self.stateful:
            self.window = out["window_out"]
            result["window_out"] = self.window[0]
        return result

    def _window_dtype(self):
        """What the stateless program's window travels as: fp16 values (in fp32) if any op rounds it, else fp32."""
        frame = np.full((1, layout.N_FEATURES), 1.0 + 2.0**-20, np.float32)  # not an fp16 value
        out = self.program.predict(
            {"frame": frame, "window_in": np.zeros((1, layout.WINDOW, layout.N_FEATURES), np.float32)}
        )
        return np.float32 if np.all(out["window_out"] == frame[0]) else np.float16

    def run_all(self, frames: np.ndarray) -> dict[str, np.ndarray]:
        """The stream replayed in batches of steps, exactly as ``step`` would replay it one by one.

        A step's only dependence on the previous one is the window it carries (the state, or window_in),
        and that window holds frames, not results: before a batch runs, each step's incoming window is
        predicted from the frames (the first frame fills an empty window, then each frame shifts in, in
        the window's dtype). After the batch, every step's outgoing window is compared bit for bit with
        the next step's prediction; at the first mismatch the steps after it are discarded and replayed
        from the true window. So each step always ran on the window stepping would have given it."""
        self.reset()
        frames = np.asarray(frames, np.float32)
        # what each step carries to the next: the state(s), or window_out for the stateless form
        carried = dict(self.state) if self.state is not None else {"window_out": self.window}
        dtype = None if self.stateful else self._window_dtype()
        outs: dict[str, list[np.ndarray]] = {"joints": [], "distance": [], "window_out": []}
        T, t = len(frames), 0
        while t < T:
            end = min(T, t + INTERPRETER_RUNS)
            guesses = self._guesses(frames, dtype, t, end)  # guesses[name][k]: the window after step t + k
            incoming = {n: np.concatenate([carried[n][None], g[:-1, None]]) for n, g in guesses.items()}
            inputs = {"frame": frames[t:end, None]}
            states: dict[str, np.ndarray] = {}
            if self.stateful:
                states = {n: v.copy() for n, v in incoming.items()}
            else:
                inputs["window_in"] = incoming["window_out"]
            out = self.program.predict_batch(inputs, states if self.stateful else None)
            outgoing = states if self.stateful else {"window_out": out["window_out"]}
            same = np.logical_and.reduce([np.all(outgoing[n][:, 0] == g, axis=(1, 2)) for n, g in guesses.items()])
            keep = (
                end - t if same.all() else int(np.argmin(same)) + 1
            )  # steps up to the first mismatch ran on true windows
            outs["joints"].append(out["joints"][:keep, 0])
            outs["distance"].append(out["distance"][:keep, 0])
            if not self.stateful:
                outs["window_out"].append(outgoing["window_out"][:keep, 0])
            carried, t = {n: v[keep - 1] for n, v in outgoing.items()}, t + keep
        result = {k: np.concatenate(v) for k, v in outs.items() if v}
        if self.stateful:  # the stateful model returns no window; its state stays inside
            self.state = {n: v.copy() for n, v in carried.items()}
        else:
            self.window = carried["window_out"]
        return result

    def _guesses(self, frames: np.ndarray, dtype, start: int, stop: int) -> dict[str, np.ndarray]:
        """Per carried array, the window after each step ``start`` .. ``stop - 1`` as the program would hold it:
        the stateless window in ``dtype``; one fp16 state, the frames rounded to fp16; the split state
        (``window`` + ``window_low``), each frame's fp16 rounding and what that rounding lost, in fp16."""
        if not self.stateful:
            return {"window_out": _rolling_windows(frames, dtype, start, stop)}
        names = self.program.state_names
        if set(names) == {WINDOW_STATE.name, WINDOW_STATE_LOW.name}:
            # a frame enters as split(frame); every later step re-splits high + low, which can move a value
            # that rounds to a tie (tiny ones, near fp16's subnormals) once and then holds
            entered = _split(frames)
            held = _split(entered[0].astype(np.float32) + entered[1].astype(np.float32))
            out = {}
            for name, now, later in zip((WINDOW_STATE.name, WINDOW_STATE_LOW.name), entered, held, strict=True):
                w = _rolling_windows(later.astype(np.float32), np.float32, start, stop)
                w[:, -1] = now[start:stop]  # the newest row has not been re-split yet
                if start == 0:  # the first frame fills the empty window: every row is newly entered
                    w[0] = now[0]
                out[name] = w.astype(np.float16)
            return out
        if len(names) != 1:
            from .coreml_interpreter import InterpreterError

            raise InterpreterError(f"{self.program.path.name}: states {names}: the replay knows the window states only")
        dt = self.state[names[0]].dtype  # type: ignore[index]  # stateful: reset made the state
        return {names[0]: _rolling_windows(frames, dt, start, stop).astype(dt)}


def _split(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(high, low) in fp16: ``x`` rounded to fp16 and what that rounding lost, as the stateful model stores it."""
    high = x.astype(np.float16)
    return high, (x - high.astype(np.float32)).astype(np.float16)


def _rolling_windows(frames: np.ndarray, dtype, start: int, stop: int) -> np.ndarray:
    """(stop - start, 125, 25): the window after pushes ``start`` .. ``stop - 1``, frames rounded to ``dtype``;
    the first frame fills it. Built per batch, so a long stream never holds a window per frame."""
    first = max(0, start - layout.WINDOW + 1)
    rounded = frames[first:stop].astype(dtype).astype(np.float32)
    pad = layout.WINDOW - 1 - (start - first)  # copies of frame 0 still in the window at step start
    padded = np.concatenate([np.repeat(rounded[:1], pad, axis=0), rounded]) if pad else rounded
    idx = np.arange(stop - start)[:, None] + np.arange(layout.WINDOW)[None]
    return padded[idx]


def coreml_native_available() -> bool:
    return sys.platform == "darwin"


class CoreMLNativeWindow:
    def __init__(self, path: Path) -> None:
        import coremltools as ct

        self.name, self.model = "coreml (native)", ct.models.MLModel(str(path), compute_units=ct.ComputeUnit.CPU_ONLY)

    def run(self, windows):
        outs = [self.model.predict({"window": w[None].astype(np.float32)}) for w in windows]
        return np.concatenate([o["joints"] for o in outs]), np.concatenate([o["distance"] for o in outs])


class CoreMLNativeStep:
    def __init__(self, path: Path) -> None:
        import coremltools as ct

        self.name, self.model = "coreml (native)", ct.models.MLModel(str(path), compute_units=ct.ComputeUnit.CPU_ONLY)
        self.stateful = bool(self.model.get_spec().description.state)
        self.reset()

    def reset(self) -> None:
        self.state = self.model.make_state() if self.stateful else None
        self.window: np.ndarray = np.zeros((1, layout.WINDOW, layout.N_FEATURES), np.float32)

    def step(self, frame):
        inputs = {"frame": frame[None].astype(np.float32)}
        if self.stateful:
            out = self.model.predict(inputs, state=self.state)
        else:
            inputs["window_in"] = self.window
            out = self.model.predict(inputs)
            self.window = np.asarray(out["window_out"], np.float32)
        result = {"joints": np.asarray(out["joints"])[0], "distance": float(np.asarray(out["distance"])[0])}
        if not self.stateful:
            result["window_out"] = self.window[0]
        return result
