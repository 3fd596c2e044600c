"""Execute a saved Core ML ``.mlpackage`` (mlprogram) with NumPy, op by op.

Why: Core ML cannot predict off macOS (``MLModel.predict`` raises on Linux), yet CI must prove that the
saved program computes what the checkpoint computes. coremltools' own loaders work on Linux: the spec
(protobuf) and the weight blob are read by ``coremltools.converters.mil.frontend.milproto.load`` into a
MIL ``Program``, whose ops this module runs.

Precision: every op's result is produced in the dtype the program declares for it. fp16 ops take their
(already fp16) inputs, compute in float32 and round the result to float16; the ``lstm`` op, when declared
fp16, also rounds its hidden and cell state to float16 after every step. fp32 ops compute in float32.
Casts are executed as the program contains them. This models Core ML's fp16 arithmetic with fp32
accumulation; the real runtime may round differently inside an op, which is why fp16 tolerances come from
measurement with margin, and why macOS CI also checks real Core ML.

States (``read_state``, ``coreml_update_state``) live in a ``dict`` that the caller keeps between calls, so
a stream can be replayed step by step (``CoreMLProgram.make_state``).

Batches of runs (``predict_batch``): R independent predictions of the same program at once, each value
carrying a leading run axis. The program's own batch dimension is untouched; ops whose arguments name axes
(transpose, slice, concat, reduce, reshape, tile, ...) are shifted by one, and the ``lstm`` carries the runs,
so one Python loop over 125 time steps serves R runs: what makes ``validate`` affordable. Products are
summed in an order that does not depend on the batch (``_dot``), so every run computes bit for bit what
``predict`` computes for it alone (tested).

An op this module does not know raises ``UnsupportedOpError`` naming it: never a silent skip.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import numpy as np

from smartposer.runtime_ref.errors import SmartPoserError


class UnsupportedOpError(SmartPoserError):
    """The program holds an op the interpreter has no semantics for."""


class InterpreterError(SmartPoserError):
    """The program could not be loaded or run (missing input, bad shape, unreadable package)."""


_NP_DTYPES = {
    "fp16": np.float16,
    "fp32": np.float32,
    "fp64": np.float64,
    "int32": np.int32,
    "int64": np.int64,
    "bool": np.bool_,
    "int8": np.int8,
    "uint8": np.uint8,
    "int16": np.int16,
}


def _dtype_of(var) -> Any:
    """numpy dtype a MIL var is declared with (its tensor element type, or its scalar type)."""
    from coremltools.converters.mil.mil import types

    t = var.sym_type
    elem = t.get_primitive() if types.is_tensor(t) else t
    if types.is_state(t):
        elem = t.wrapped_type().get_primitive()
    name = types.builtin_to_string(elem)
    if name not in _NP_DTYPES:
        raise UnsupportedOpError(f"var {var.name!r}: unsupported dtype {name!r}")
    return _NP_DTYPES[name]


def _act(name: str) -> Callable[[np.ndarray], np.ndarray]:
    acts = {
        "sigmoid": lambda x: 1.0 / (1.0 + np.exp(-x)),
        "tanh": np.tanh,
        "linear": lambda x: x,
        "relu": lambda x: np.maximum(x, 0),
    }
    if name not in acts:
        raise UnsupportedOpError(f"lstm activation {name!r}")
    return acts[name]  # type: ignore[return-value]  # lambdas of one argument


def _index(shape, a: Mapping[str, Any]) -> tuple:
    """The numpy index of a ``slice_by_index`` / ``slice_update`` op's arguments over ``shape``."""
    return _slices(
        shape, a["begin"], a["end"], a.get("stride"), a.get("begin_mask"), a.get("end_mask"), a.get("squeeze_mask")
    )


def _float32(args: dict[str, Any]) -> dict[str, Any]:
    """An op's arguments with fp16 arrays (also inside a list, as concat's ``values``) as float32: ops
    compute in float32 and round to their declared dtype afterwards."""

    def up(v):
        return v.astype(np.float32) if isinstance(v, np.ndarray) and v.dtype == np.float16 else v

    return {k: [up(x) for x in v] if isinstance(v, list) else up(v) for k, v in args.items()}


def _slices(shape, begin, end, stride, begin_mask, end_mask, squeeze_mask):
    rank = len(shape)
    stride = np.ones(rank, int) if stride is None else np.asarray(stride)
    begin_mask = np.zeros(rank, bool) if begin_mask is None else np.asarray(begin_mask)
    end_mask = np.zeros(rank, bool) if end_mask is None else np.asarray(end_mask)
    squeeze_mask = np.zeros(rank, bool) if squeeze_mask is None else np.asarray(squeeze_mask)
    index = []
    for i in range(rank):
        if squeeze_mask[i]:
            index.append(int(begin[i]))
            continue
        b = None if begin_mask[i] else int(begin[i])
        e = None if end_mask[i] else int(end[i])
        index.append(slice(b, e, int(stride[i])))  # type: ignore[arg-type]  # ints and slices
    return tuple(index)


def _dot(x: np.ndarray, w_t: np.ndarray) -> np.ndarray:
    """``x @ w_t`` over the last axis, each output element summed in the same order whatever the leading
    shape: numpy's einsum loop (not BLAS, whose blocking changes with the number of rows), so a value
    computed for one run equals, bit for bit, the same value computed in a batch of runs. ``w_t`` is
    (in, out), contiguous: einsum's inner loop then runs along memory (1.4-1.8x faster here)."""
    return np.einsum("...i,io->...o", x, w_t)


def _t(w: np.ndarray) -> np.ndarray:
    return np.ascontiguousarray(np.asarray(w, np.float32).T)


def _lstm(args: Mapping[str, Any], out_dtype, runs: bool = False) -> list[np.ndarray]:
    """MIL ``lstm``: x (s, b, I); gates stacked [i, f, o, z]; bias = b_ih + b_hh; outputs (seq, h, c).

    ``runs``: x is (R, s, b, I) and initial_h/c (R, b, H), R independent runs. Each run's products keep
    the single run's summation order (``_dot``), so a batch of runs computes bit for bit what each run does
    alone."""
    if args.get("peephole") is not None and np.any(args["peephole"]):
        raise UnsupportedOpError("lstm with peephole weights")
    x = args["x"].astype(np.float32)
    x = x if runs else x[None]
    h0, c0 = (args["initial_h"], args["initial_c"]) if runs else (args["initial_h"][None], args["initial_c"][None])
    direction = str(args.get("direction", "forward"))
    rec = _act(str(args.get("recurrent_activation", "sigmoid")))
    cell = _act(str(args.get("cell_activation", "tanh")))
    act = _act(str(args.get("activation", "tanh")))
    clip = args.get("clip")
    fp16 = out_dtype == np.float16

    def run(w_ih, w_hh, bias, h, c, order):
        H = w_hh.shape[1]
        w_ih, w_hh = _t(w_ih), _t(w_hh)
        bias = np.zeros(4 * H, np.float32) if bias is None else bias.astype(np.float32)
        proj = _dot(x, w_ih) + bias  # (R, s, b, 4H); w_ih, w_hh are transposed: (in, 4H)
        h = np.broadcast_to(h.astype(np.float32), (x.shape[0], x.shape[2], H))
        c = np.broadcast_to(c.astype(np.float32), (x.shape[0], x.shape[2], H))
        outs = np.empty((x.shape[0], x.shape[1], x.shape[2], H), np.float32)
        for t in order:
            g = proj[:, t] + _dot(h, w_hh)
            if fp16:
                g = g.astype(np.float16).astype(np.float32)
            ifo = rec(g[..., : 3 * H])  # one call for the three sigmoid gates
            i, f, o, z = ifo[..., :H], ifo[..., H : 2 * H], ifo[..., 2 * H :], cell(g[..., 3 * H :])
            c = f * c + i * z
            if clip is not None:
                c = np.clip(c, -float(clip), float(clip))
            h = o * act(c)
            if fp16:
                h, c = h.astype(np.float16).astype(np.float32), c.astype(np.float16).astype(np.float32)
            outs[:, t] = h
        return outs, h, c

    s = x.shape[1]
    fwd_order, bwd_order = range(s), range(s - 1, -1, -1)
    if direction == "bidirectional":
        H = args["weight_hh"].shape[1]
        of, hf, cf = run(args["weight_ih"], args["weight_hh"], args.get("bias"), h0[..., :H], c0[..., :H], fwd_order)
        ob, hb, cb = run(
            args["weight_ih_back"], args["weight_hh_back"], args.get("bias_back"), h0[..., H:], c0[..., H:], bwd_order
        )
        seq, h, c = np.concatenate([of, ob], -1), np.concatenate([hf, hb], -1), np.concatenate([cf, cb], -1)
    elif direction in ("forward", "reverse"):
        order = fwd_order if direction == "forward" else bwd_order
        seq, h, c = run(args["weight_ih"], args["weight_hh"], args.get("bias"), h0, c0, order)
    else:
        raise UnsupportedOpError(f"lstm direction {direction!r}")
    if not bool(args.get("output_sequence", False)):
        seq = h[:, None]
    return [seq, h, c] if runs else [seq[0], h[0], c[0]]


def _binary(fn):
    return lambda a: fn(a["x"], a["y"])


# op type -> function(args) -> result or list of results (computed in float32 for float ops)
_OPS: dict[str, Callable[[dict[str, Any]], Any]] = {
    "cast": lambda a: a["x"],  # the declared output dtype does the cast
    "transpose": lambda a: np.transpose(a["x"], a["perm"]),
    "slice_by_index": lambda a: a["x"][_index(a["x"].shape, a)],
    "concat": lambda a: np.concatenate(a["values"], axis=int(a["axis"])) if not a.get("interleave") else _interleave(a),
    "linear": lambda a: _dot(a["x"], _t(a["weight"])) + (0 if a.get("bias") is None else a["bias"]),
    "matmul": lambda a: np.einsum(  # einsum, not BLAS: see _dot
        "...ij,...jk->...ik",
        np.swapaxes(a["x"], -1, -2) if a.get("transpose_x") else a["x"],
        np.swapaxes(a["y"], -1, -2) if a.get("transpose_y") else a["y"],
    ),
    "expand_dims": lambda a: np.expand_dims(a["x"], tuple(int(v) for v in a["axes"])),
    "squeeze": lambda a: np.squeeze(a["x"], None if a.get("axes") is None else tuple(int(v) for v in a["axes"])),
    "reshape": lambda a: np.reshape(a["x"], tuple(int(v) for v in a["shape"])),
    "tile": lambda a: np.tile(a["x"], tuple(int(v) for v in a["reps"])),
    "reverse": lambda a: np.flip(a["x"], None if a.get("axes") is None else tuple(int(v) for v in a["axes"])),
    "reduce_sum": lambda a: np.sum(
        a["x"],
        axis=None if a.get("axes") is None else tuple(int(v) for v in a["axes"]),
        keepdims=bool(a.get("keep_dims", False)),
    ),
    "select": lambda a: np.where(a["cond"], a["a"], a["b"]),
    "mul": _binary(np.multiply),
    "add": _binary(np.add),
    "sub": _binary(np.subtract),
    "real_div": _binary(np.divide),
    "less": _binary(np.less),
    "greater": _binary(np.greater),
    "equal": _binary(np.equal),
    "sigmoid": lambda a: 1.0 / (1.0 + np.exp(-a["x"])),
    "tanh": lambda a: np.tanh(a["x"]),
    "identity": lambda a: a["x"],
    "sqrt": lambda a: np.sqrt(a["x"]),
    "rsqrt": lambda a: 1.0 / np.sqrt(a["x"] + (1e-12 if a.get("epsilon") is None else a["epsilon"])),
    "square": lambda a: a["x"] * a["x"],
}


def _interleave(a: dict[str, Any]) -> np.ndarray:
    values, axis = a["values"], int(a["axis"])
    stacked = np.stack(values, axis=axis + 1 if axis >= 0 else axis)
    shape = list(values[0].shape)
    shape[axis] *= len(values)
    return stacked.reshape(shape)


SUPPORTED_OPS = frozenset(_OPS) | {"const", "lstm", "read_state", "coreml_update_state", "slice_update"}


def _shift_axes(axes, rank: int | None = None):
    """Axes of a per-run value, as axes of the batched value (a leading run axis): non-negative ones move up
    by one; negative ones count from the end and stay. ``None`` (all axes) becomes every per-run axis."""
    if axes is None:
        if rank is None:
            raise UnsupportedOpError("reduction over all axes of a value of unknown rank")
        return tuple(range(1, rank + 1))
    return tuple(int(a) + 1 if int(a) >= 0 else int(a) for a in np.atleast_1d(axes))


def _batched_args(kind: str, a: dict[str, Any], batched: set[str], rank: dict[str, int]) -> dict[str, Any]:
    """Rewrite one op's arguments for values with a leading run axis (``batched`` names the arguments that
    have it; the others broadcast). Only ops whose semantics name axes or shapes need rewriting."""
    a = dict(a)
    if kind == "transpose":
        a["perm"] = (0, *(int(p) + 1 for p in a["perm"]))
    elif kind == "expand_dims":
        a["axes"] = _shift_axes(a["axes"])
    elif kind == "reverse":
        a["axes"] = _shift_axes(a.get("axes"), rank["x"])
    elif kind == "squeeze":  # no axes: every size-1 axis of a run, never the run axis itself
        axes = a.get("axes")
        a["axes"] = (
            _shift_axes(axes) if axes is not None else tuple(i + 1 for i, d in enumerate(a["x"].shape[1:]) if d == 1)
        )
    elif kind == "reduce_sum":
        a["axes"] = _shift_axes(a.get("axes"), rank["x"])
    elif kind == "reshape":
        a["shape"] = (a["x"].shape[0], *(int(v) for v in a["shape"]))
    elif kind == "tile":
        a["reps"] = (1, *(int(v) for v in a["reps"]))
    elif kind == "concat":
        axis = int(a["axis"])
        a["axis"] = axis + 1 if axis >= 0 else axis
        runs = next(v.shape[0] for k, v in enumerate(a["values"]) if f"values[{k}]" in batched)
        a["values"] = [
            v if f"values[{k}]" in batched else np.broadcast_to(v, (runs, *np.shape(v)))
            for k, v in enumerate(a["values"])
        ]
    return a


class CoreMLProgram:
    """A saved ``.mlpackage`` loaded for execution; ``predict(inputs, state)`` mirrors ``MLModel.predict``."""

    def __init__(self, path: str | os.PathLike, function: str = "main") -> None:
        self.path = Path(path)
        try:
            import coremltools as ct
            from coremltools.converters.mil.frontend.milproto.load import load as milproto_load
        except ImportError as exc:
            raise InterpreterError(f"coremltools is needed to read {self.path}: {exc}") from None
        if not self.path.exists():
            raise InterpreterError(f"{self.path}: no such .mlpackage")
        try:
            model = ct.models.MLModel(str(self.path), skip_model_load=True)
            spec = model.get_spec()
            self.spec = spec
            self.metadata = dict(spec.description.metadata.userDefined)
            self.program = milproto_load(spec, spec.specificationVersion, model.weights_dir)
        except Exception as exc:  # noqa: BLE001
            raise InterpreterError(
                f"{self.path}: cannot load the Core ML program: {type(exc).__name__}: {exc}"
            ) from None
        if function not in self.program.functions:
            raise InterpreterError(f"{self.path}: no function {function!r} (has {sorted(self.program.functions)})")
        self.function = self.program.functions[function]
        unknown = sorted({op.op_type for op in self._ops() if op.op_type not in SUPPORTED_OPS})
        if unknown:
            raise UnsupportedOpError(f"{self.path}: ops the interpreter does not implement: {unknown}")
        from coremltools.converters.mil.mil import types

        self.state_names = [n for n, v in self.function.inputs.items() if types.is_state(v.sym_type)]
        self.input_names = [n for n in self.function.inputs if n not in self.state_names]
        self.output_names = [v.name for v in self.function.outputs]

    def _ops(self):
        return list(self.function.operations)

    def op_types(self) -> dict[str, set[str]]:
        """op type -> the dtypes of its outputs, over the whole program."""
        out: dict[str, set[str]] = {}
        for op in self._ops():
            if op.op_type == "const":
                continue
            for v in op.outputs:
                out.setdefault(op.op_type, set()).add(np.dtype(_dtype_of(v)).name)
        return out

    def make_state(self) -> dict[str, np.ndarray]:
        """Fresh states, zero-filled (as ``MLModel.make_state`` starts them)."""
        states = {}
        for name in self.state_names:
            var = self.function.inputs[name]
            shape = tuple(int(d) for d in var.sym_type.wrapped_type().get_shape())
            states[name] = np.zeros(shape, _dtype_of(var))
        return states

    def _inputs(self, inputs: Mapping[str, np.ndarray], runs: bool) -> dict[str, Any]:
        """Every declared input, checked against its declared shape (after a leading run axis, the same
        length for all, when ``runs``) and cast to its declared dtype."""
        env: dict[str, Any] = {}
        count = None
        for name in self.input_names:
            if name not in inputs:
                raise InterpreterError(f"{self.path.name}: missing input {name!r}")
            var = self.function.inputs[name]
            arr = np.asarray(inputs[name])
            want = tuple(int(d) for d in var.shape)
            if runs:
                if arr.shape[1:] != want or (count is not None and arr.shape[0] != count):
                    raise InterpreterError(
                        f"{self.path.name}: input {name!r} has shape {arr.shape}, expected (runs, *{want})"
                    )
                count = arr.shape[0]
            elif arr.shape != want:
                raise InterpreterError(f"{self.path.name}: input {name!r} has shape {arr.shape}, expected {want}")
            env[name] = arr.astype(_dtype_of(var))
        return env

    def _store(self, op, results: list, env: dict[str, Any], runs: bool) -> None:
        """An op's results into ``env`` in their declared dtypes, each checked against its declared shape
        (per run, when ``runs``)."""
        if len(results) != len(op.outputs):
            raise InterpreterError(
                f"op {op.name!r}: produced {len(results)} outputs, program declares {len(op.outputs)}"
            )
        for var, value in zip(op.outputs, results):
            arr = np.asarray(value).astype(_dtype_of(var))
            got = arr.shape[1:] if runs else arr.shape
            want = tuple(int(d) for d in var.shape) if var.shape is not None else got
            if got != want:
                raise InterpreterError(
                    f"op {op.name!r} ({op.op_type}): computed shape {got}{' per run' if runs else ''}, program "
                    f"declares {want}"
                )
            env[var.name] = arr

    def predict(
        self, inputs: Mapping[str, np.ndarray], state: dict[str, np.ndarray] | None = None
    ) -> dict[str, np.ndarray]:
        env = self._inputs(inputs, runs=False)
        if self.state_names:
            if state is None:
                raise InterpreterError(f"{self.path.name}: stateful program; pass state=program.make_state()")
            for name in self.state_names:
                env[name] = state  # a state var resolves to the caller's dict
        for op in self._ops():
            self._run(op, env, state)
        return {name: np.asarray(env[name]) for name in self.output_names}

    def predict_batch(
        self, inputs: Mapping[str, np.ndarray], states: dict[str, np.ndarray] | None = None
    ) -> dict[str, np.ndarray]:
        """R independent ``predict`` calls at once: every input (and state) carries a leading run axis of
        length R; outputs do too. ``states`` (name -> (R, *state shape)) is updated in place, run by run, as
        R separate ``predict`` calls would update R separate states."""
        env = self._inputs(inputs, runs=True)
        batched: set[str] = set(env)
        runs = len(next(iter(env.values()))) if env else None
        if self.state_names:
            if states is None or any(states.get(n) is None or len(states[n]) != runs for n in self.state_names):
                raise InterpreterError(f"{self.path.name}: stateful program; pass states with {runs} runs each")
        for op in self._ops():
            self._run_batched(op, env, batched, states)
        return {name: np.asarray(env[name]) for name in self.output_names}

    def _run_batched(self, op, env: dict[str, Any], batched: set[str], states) -> None:
        kind = op.op_type
        if kind == "const":
            env[op.outputs[0].name] = op.outputs[0].val
            return
        if kind == "read_state":
            env[op.outputs[0].name] = states[op.inputs["input"].name].copy()
            batched.add(op.outputs[0].name)
            return
        if kind == "coreml_update_state":
            name = op.inputs["state"].name
            value = self._value(op.inputs["value"], env).astype(states[name].dtype)
            if op.inputs["value"].name not in batched:
                value = np.broadcast_to(value, states[name].shape)
            states[name] = value.copy()
            env[op.outputs[0].name] = value
            batched.add(op.outputs[0].name)
            return
        args = self._args(op, env)
        arg_batched: set[str] = set()
        rank: dict[str, int] = {}
        for key, value in op.inputs.items():
            if isinstance(value, (list, tuple)):
                arg_batched |= {f"{key}[{k}]" for k, v in enumerate(value) if v.name in batched}
                if any(v.name in batched for v in value):
                    arg_batched.add(key)
            elif value.name in batched:
                arg_batched.add(key)
                rank[key] = np.ndim(args[key]) - 1
        if not arg_batched:  # a function of constants only: the same for every run
            self._run(op, env, None)
            return
        float_in = _float32(args)
        if kind == "lstm":
            results = self._lstm_batched(float_in, arg_batched, _dtype_of(op.outputs[0]))
        elif kind == "slice_update":
            x = (
                float_in["x"]
                if "x" in arg_batched
                else np.broadcast_to(float_in["x"], (len(float_in["update"]), *np.shape(float_in["x"])))
            )
            x = np.array(x, copy=True)
            idx = _index(x.shape[1:], float_in)
            update = float_in["update"]
            target = x[(slice(None), *idx)]
            x[(slice(None), *idx)] = np.reshape(update, target.shape if "update" in arg_batched else target.shape[1:])
            results = [x]
        elif kind == "slice_by_index":
            x = float_in["x"]
            results = [x[(slice(None), *_index(x.shape[1:], float_in))]]
        elif kind in _OPS:
            if kind in ("linear", "matmul") and "x" not in arg_batched:
                raise UnsupportedOpError(f"{self.path.name}: op {kind!r} ({op.name}) with batched weights")
            results = [_OPS[kind](_batched_args(kind, float_in, arg_batched, rank))]
        else:
            raise UnsupportedOpError(f"{self.path.name}: op {kind!r} ({op.name}) is not implemented")
        self._store(op, results, env, runs=True)
        batched.update(v.name for v in op.outputs)

    @staticmethod
    def _lstm_batched(a: dict[str, Any], arg_batched: set[str], out_dtype) -> list[np.ndarray]:
        if any(k in arg_batched for k in a if k not in ("x", "initial_h", "initial_c")):
            raise UnsupportedOpError("lstm with per-run weights")
        runs = len(next(a[k] for k in ("x", "initial_h", "initial_c") if k in arg_batched))
        a = dict(a)
        for k in ("x", "initial_h", "initial_c"):
            if k not in arg_batched:
                a[k] = np.broadcast_to(a[k], (runs, *np.shape(a[k])))
        return _lstm(a, out_dtype, runs=True)

    def _args(self, op, env) -> dict[str, Any]:
        args: dict[str, Any] = {}
        for key, value in op.inputs.items():
            if isinstance(value, (list, tuple)):
                args[key] = [self._value(v, env) for v in value]
            else:
                args[key] = self._value(value, env)
        return args

    @staticmethod
    def _value(var, env):
        if var.name in env:
            return env[var.name]
        if var.val is not None:
            return var.val
        raise InterpreterError(f"var {var.name!r} used before it was computed")

    def _run(self, op: Any, env: dict[str, Any], state: dict[str, np.ndarray] | None) -> None:
        kind = op.op_type
        if kind in ("read_state", "coreml_update_state") and state is None:
            raise UnsupportedOpError(f"{kind} in a program run without state")
        if kind == "const":
            env[op.outputs[0].name] = op.outputs[0].val
            return
        if kind == "read_state":
            name = op.inputs["input"].name
            env[op.outputs[0].name] = state[name].copy()  # type: ignore[index]  # checked above
            return
        if kind == "coreml_update_state":
            name = op.inputs["state"].name
            value = self._value(op.inputs["value"], env).astype(state[name].dtype)  # type: ignore[index]
            state[name] = value.copy()  # type: ignore[index]
            env[op.outputs[0].name] = value
            return
        float_in = _float32(self._args(op, env))
        if kind == "lstm":
            results = _lstm(float_in, _dtype_of(op.outputs[0]))
        elif kind == "slice_update":
            x = np.array(float_in["x"], copy=True)
            idx = _index(x.shape, float_in)
            x[idx] = np.reshape(float_in["update"], x[idx].shape)
            results = [x]
        elif kind in _OPS:
            results = [_OPS[kind](float_in)]
        else:
            raise UnsupportedOpError(f"{self.path.name}: op {kind!r} ({op.name}) is not implemented")
        self._store(op, results, env, runs=False)
