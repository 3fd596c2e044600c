"""The streaming step as an ONNX graph written op by op from the model's weights (not traced by torch).

Why not ``torch.onnx.export``: onnxruntime's profiler (``python tools/onnx_step.py --profile``)
showed the traced pruned step spending over a third of its time outside its five ``LSTM`` ops, in ~90 small
nodes: each LSTM's batch-first transposes and its zero initial state rebuilt from ``Shape`` of the dynamic
batch, the gathers and slices that pick frame 119 out of whole output sequences, ``Flip`` for the backward
pass and the bone projection spelled out per joint; and inside the LSTMs, the tiny corrector (8 units) costs
per time step what the pose network does: step overhead, not arithmetic. Its one saving, the top layer's
backward pass over 6 frames instead of 125, was mostly spent on that, so it ran at 0.8-0.95x a naive export.
This graph has 46 nodes:

* the window is made time-major once; every LSTM reads and writes time-major (ONNX's own layout), with no
  initial state (ONNX's default is zeros), and a bidirectional layer's output becomes the next layer's input
  with one transpose and one reshape;
* each corrector layer runs as ONE forward LSTM of twice the width over 125 steps instead of a bidirectional
  one over 2 x 125 (``_paired_layer``: block-diagonal weights, the backward half reading the time-reversed
  input): half the steps for the same arithmetic. Pairing the pose network's layer as well was measured
  slower (1.2x the naive export): at 32 units the doubled input product costs more than the steps it saves;
* the pose network reads the corrector's output and the window in one ``Concat``, its weights zero on the raw
  distance column (which the corrected distance replaces);
* the top pose layer runs forward over frames 0..119 and ``direction="reverse"`` over 119..124, and only its
  final hidden states (``Y_h``) are read: no flip, no gather;
* the projection works on the (B, 3, 3) joints at once: both segments in one subtraction, one norm, and the
  chain ``s, s + d0, s + d0 + d1`` as one product with a constant 3x2 matrix.

The function is the same as ``wrappers.StatelessStreaming`` (roll in, pruned network, projection); the export's
parity gate checks the file against runtime_ref like any other artifact.
"""

from __future__ import annotations

import numpy as np
import onnx
from onnx import TensorProto, helper, numpy_helper

from smartposer.runtime_ref import layout

from .config import ONNX_OPSET, ArtifactSpec
from .model import SmartPoser


def _onnx_gates(w: np.ndarray) -> np.ndarray:
    """torch's gate order (i, f, g, o) along axis 0 -> ONNX's (i, o, f, c)."""
    i, f, g, o = np.split(w, 4, axis=0)
    return np.concatenate([i, o, f, g], axis=0)


class _Graph:
    def __init__(self) -> None:
        self.nodes: list[onnx.NodeProto] = []
        self.inits: list[onnx.TensorProto] = []
        self._n = 0

    def const(self, name: str, value) -> str:
        self.inits.append(numpy_helper.from_array(np.asarray(value), name=name))
        return name

    def op(self, op_type: str, inputs: list[str], name: str, outputs: list[str] | None = None, **attrs) -> str:
        """Add a node; returns its first output's name (``name`` unless ``outputs`` are given)."""
        outs = outputs or [name]
        self.nodes.append(helper.make_node(op_type, inputs, outs, name=name, **attrs))
        return outs[0]


def _lstm_weights(
    g: _Graph,
    sd: dict,
    prefix: str,
    layer: int,
    directions: tuple[str, ...],
    scope: str,
    cols: list[int] | None = None,
    n_in: int | None = None,
) -> list[str]:
    """W, R, B initializers of one layer for the given directions ("", "_reverse"), ONNX layout; with ``cols``
    the layer reads a wider input (``n_in`` columns), its own input being columns ``cols`` (zero weights elsewhere)."""
    ws, rs, bs = [], [], []
    for d in directions:
        sfx = f"_l{layer}{d}"
        w = _onnx_gates(sd[f"{prefix}.weight_ih{sfx}"])
        if cols is not None:
            wide = np.zeros((w.shape[0], n_in or max(cols) + 1))
            wide[:, cols] = w
            w = wide
        ws.append(w)
        rs.append(_onnx_gates(sd[f"{prefix}.weight_hh{sfx}"]))
        bs.append(
            np.concatenate([_onnx_gates(sd[f"{prefix}.bias_ih{sfx}"]), _onnx_gates(sd[f"{prefix}.bias_hh{sfx}"])])
        )
    return [
        g.const(f"{scope}.W", np.stack(ws).astype(np.float32)),
        g.const(f"{scope}.R", np.stack(rs).astype(np.float32)),
        g.const(f"{scope}.B", np.stack(bs).astype(np.float32)),
    ]


def _bidirectional(
    g: _Graph,
    x: str,
    sd: dict,
    prefix: str,
    layer: int,
    hidden: int,
    scope: str,
    cols: list[int] | None = None,
    n_in: int | None = None,
) -> str:
    """One bidirectional layer, time-major (T, B, in) -> (T, B, 2H)."""
    w, r, b = _lstm_weights(g, sd, prefix, layer, ("", "_reverse"), scope, cols, n_in)
    y = g.op("LSTM", [x, w, r, b], f"{scope}.Y", hidden_size=hidden, direction="bidirectional")  # (T, 2, B, H)
    y = g.op("Transpose", [y], f"{scope}.Y_tbdh", perm=[0, 2, 1, 3])
    return g.op("Reshape", [y, "shape.T_B_minus1"], f"{scope}.out")


_INT64_MIN = np.iinfo(np.int64).min


def _reversed_in_time(g: _Graph, x: str, name: str) -> str:
    """``x`` (T, ...) with its time axis reversed (a ``Slice`` of step -1)."""
    if "time.rev_starts" not in {i.name for i in g.inits}:
        g.const("time.rev_starts", np.array([-1], np.int64))
        g.const("time.rev_ends", np.array([_INT64_MIN], np.int64))
        g.const("time.rev_steps", np.array([-1], np.int64))
    return g.op("Slice", [x, "time.rev_starts", "time.rev_ends", "axes.0", "time.rev_steps"], name)


def _paired_layer(
    g: _Graph,
    x: str,
    cols_now: list[int],
    cols_rev: list[int],
    n_in: int,
    sd: dict,
    prefix: str,
    layer: int,
    hidden: int,
    scope: str,
) -> str:
    """One bidirectional layer run as ONE forward LSTM of twice the width over T steps instead of 2T.

    ``x`` (T, B, n_in) holds, at step t, the layer's input at frame t (columns ``cols_now``) and at frame
    T-1-t (``cols_rev``). The forward direction's weights read the first, the backward direction's the second
    (block-diagonal weights: the halves never mix), so step t advances the forward pass over frame t and the
    backward pass over frame T-1-t at once. Output (T, B, 4H): [h_fwd(t), h_bwd(T-1-t), h_fwd(T-1-t), h_bwd(t)],
    so the next layer (or head) finds the frame-t input at columns 0:H and 3H:4H, the frame T-1-t one at 2H:3H and H:2H.
    """
    H = hidden
    W = np.zeros((1, 8 * H, n_in))
    R = np.zeros((1, 8 * H, 2 * H))
    Bias = np.zeros((1, 16 * H))
    for half, (d, cols) in enumerate((("", cols_now), ("_reverse", cols_rev))):
        sfx = f"_l{layer}{d}"
        w, r = _onnx_gates(sd[f"{prefix}.weight_ih{sfx}"]), _onnx_gates(sd[f"{prefix}.weight_hh{sfx}"])
        bw, br = _onnx_gates(sd[f"{prefix}.bias_ih{sfx}"]), _onnx_gates(sd[f"{prefix}.bias_hh{sfx}"])
        for gate in range(4):
            rows = slice(gate * 2 * H + half * H, gate * 2 * H + (half + 1) * H)
            src = slice(gate * H, (gate + 1) * H)
            W[0, rows][:, cols] = w[src]
            R[0, rows, half * H : (half + 1) * H] = r[src]
            Bias[0, rows] = bw[src]
            Bias[0, 8 * H + rows.start : 8 * H + rows.stop] = br[src]
    ws = [
        g.const(f"{scope}.W", W.astype(np.float32)),
        g.const(f"{scope}.R", R.astype(np.float32)),
        g.const(f"{scope}.B", Bias.astype(np.float32)),
    ]
    y = g.op("LSTM", [x, *ws], f"{scope}.Y", hidden_size=2 * H, direction="forward")  # (T, 1, B, 2H)
    y = g.op("Squeeze", [y, "axes.1"], f"{scope}.Y_tbh")
    return g.op("Concat", [y, _reversed_in_time(g, y, f"{scope}.Y_reversed")], f"{scope}.out", axis=2)


def _paired_cols(hidden: int) -> tuple[list[int], list[int]]:
    """Where a paired layer's output holds frame t's and frame T-1-t's [h_fwd, h_bwd]."""
    H = hidden
    return list(range(0, H)) + list(range(3 * H, 4 * H)), list(range(2 * H, 3 * H)) + list(range(H, 2 * H))


def streaming_graph(model: SmartPoser, spec: ArtifactSpec) -> onnx.ModelProto:
    """``spec`` (the stateless streaming artifact) as a hand-written ONNX model, weights from ``model``."""
    cfg = model.config
    sd = {k: v.detach().cpu().numpy().astype(np.float64) for k, v in model.state_dict().items()}
    T, i = cfg.window, cfg.output_index
    g = _Graph()
    g.const("shape.T_B_minus1", np.array([0, 0, -1], np.int64))
    # roll in: drop the oldest frame, append the new one; an empty window (zero phone rotation) is filled with it
    frame_1 = g.op("Unsqueeze", ["frame", g.const("axes.1", np.array([1], np.int64))], "roll.frame_1")  # (B, 1, F)
    older = g.op(
        "Slice",
        [
            "window_in",
            g.const("roll.starts", np.array([1], np.int64)),
            g.const("roll.ends", np.array([T], np.int64)),
            "axes.1",
        ],
        "roll.older",
    )
    shifted = g.op("Concat", [older, frame_1], "roll.shifted", axis=1)
    rot = g.op(
        "Slice",
        [
            "window_in",
            g.const("roll.rot_starts", np.array([0, layout.PHONE_ROT.start], np.int64)),
            g.const("roll.rot_ends", np.array([1, layout.PHONE_ROT.stop], np.int64)),
            g.const("axes.1_2", np.array([1, 2], np.int64)),
        ],
        "roll.oldest_rot",
    )
    norm2 = g.op("ReduceSumSquare", [rot], "roll.rot_norm2", axes=[2], keepdims=1)  # (B, 1, 1)
    empty = g.op("Less", [norm2, g.const("roll.half", np.array(0.5, np.float32))], "roll.empty")
    g.op("Where", [empty, frame_1, shifted], "roll.window", outputs=["window_out"])
    x = g.op("Transpose", ["window_out"], "window_tm", perm=[1, 0, 2])  # (T, B, F)
    # the corrector in full, each bidirectional layer as one paired forward pass (see _paired_layer)
    F, Hc, Hp = cfg.n_features, cfg.corrector_hidden, cfg.pose_hidden
    axes0 = g.const("axes.0", np.array([0], np.int64))
    xc = g.op("Concat", [x, _reversed_in_time(g, x, "window_tm_reversed")], "corrector.in", axis=2)  # frames t, T-1-t
    cols_now, cols_rev, n_in = list(range(F)), list(range(F, 2 * F)), 2 * F
    h = xc
    for k in range(cfg.corrector_layers):
        h = _paired_layer(g, h, cols_now, cols_rev, n_in, sd, "corrector.lstm", k, Hc, f"corrector.lstm.l{k}")
        (cols_now, cols_rev), n_in = _paired_cols(Hc), 4 * Hc
    head = np.zeros((n_in, 2))
    head[cols_now, 0] = sd["corrector.head.weight"][0]
    head[cols_rev, 1] = sd["corrector.head.weight"][0]
    dist = g.op("MatMul", [h, g.const("corrector.head.weight_t", head.astype(np.float32))], "corrector.head.mm")
    dist = g.op(
        "Add",
        [dist, g.const("corrector.head.bias", sd["corrector.head.bias"].astype(np.float32))],
        "corrector.distance",
    )  # (T, B, 2): frame t's corrected distance, and frame T-1-t's
    # the pose network reads the corrected distance in place of the raw one: zero weights on the raw column
    last = cfg.pose_layers - 1
    h = g.op("Concat", [dist, x], "pose_in", axis=2)  # (T, B, 2 + F)
    cols, n_in = [0] + list(range(3, 2 + F)), 2 + F
    for k in range(last):
        h = _bidirectional(
            g, h, sd, "pose.lstm", k, Hp, f"pose.lstm.l{k}", cols if k == 0 else None, n_in if k == 0 else None
        )
    # the top layer: forward over frames 0..i, backward over T-1..i; only the final states are needed
    upto = g.op(
        "Slice",
        [
            h,
            g.const("top.fwd_starts", np.array([0], np.int64)),
            g.const("top.fwd_ends", np.array([i + 1], np.int64)),
            axes0,
        ],
        "top.fwd_in",
    )
    after = g.op(
        "Slice",
        [
            h,
            g.const("top.bwd_starts", np.array([i], np.int64)),
            g.const("top.bwd_ends", np.array([T], np.int64)),
            axes0,
        ],
        "top.bwd_in",
    )
    states = []
    for d, x_in, direction in (("", upto, "forward"), ("_reverse", after, "reverse")):
        scope = f"pose.lstm.l{last}{'.reverse' if d else ''}"
        w, r, b = _lstm_weights(g, sd, "pose.lstm", last, (d,), scope)
        # Y is named though unused: onnx's and onnxruntime's shape inference leave Y_h untyped without it
        g.op(
            "LSTM",
            [x_in, w, r, b],
            scope,
            outputs=[f"{scope}.Y", f"{scope}.Y_h"],
            hidden_size=cfg.pose_hidden,
            direction=direction,
        )
        states.append(f"{scope}.Y_h")  # (1, B, H)
    top = g.op("Concat", states, "top.state", axis=2)
    top = g.op("Squeeze", [top, axes0], "top.state_2d")
    raw = g.op(
        "Gemm",
        [
            top,
            g.const("pose.head.weight", sd["pose.head.weight"].astype(np.float32)),
            g.const("pose.head.bias", sd["pose.head.bias"].astype(np.float32)),
        ],
        "pose.head",
        transB=1,
    )
    if cfg.project_bones:
        j = g.op("Reshape", [raw, g.const("shape.B_3_3", np.array([0, 3, 3], np.int64))], "bones.joints")
        ax1 = g.const("axes.1b", np.array([1], np.int64))
        distal = g.op(
            "Slice",
            [j, g.const("bones.one", np.array([1], np.int64)), g.const("bones.three", np.array([3], np.int64)), ax1],
            "bones.distal",
        )
        proximal = g.op(
            "Slice",
            [j, g.const("bones.zero", np.array([0], np.int64)), g.const("bones.two", np.array([2], np.int64)), ax1],
            "bones.proximal",
        )
        seg = g.op("Sub", [distal, proximal], "bones.segments")  # (B, 2, 3): upper arm, forearm
        n2 = g.op("ReduceSumSquare", [seg], "bones.norm2", axes=[2], keepdims=1)
        norm = g.op(
            "Sqrt",
            [g.op("Add", [n2, g.const("bones.eps2", np.array(layout.BONE_EPS**2, np.float32))], "bones.norm2_eps")],
            "bones.norm",
        )
        lengths = np.array([[layout.UPPER_ARM_PER_SPAN], [layout.FOREARM_PER_SPAN]], np.float32)
        scale = g.op("Div", [g.const("bones.lengths", lengths), norm], "bones.scale")
        bone = g.op("Mul", [seg, scale], "bones.bones")
        chain = np.array([[0, 0], [1, 0], [1, 1]], np.float32)  # shoulder, shoulder + upper arm, + forearm
        offsets = g.op("MatMul", [g.const("bones.chain", chain), bone], "bones.offsets")  # (B, 3, 3)
        shoulder = g.op("Slice", [j, "bones.zero", "bones.one", ax1], "bones.shoulder")
        out = g.op("Add", [shoulder, offsets], "bones.projected")
        g.op(
            "Reshape", [out, g.const("shape.B_9", np.array([0, cfg.n_outputs], np.int64))], "joints", outputs=["joints"]
        )
    else:
        g.op("Identity", [raw], "joints", outputs=["joints"])
    d_i = g.op("Gather", [dist, g.const("index.output", np.array(i, np.int64))], "distance.frame", axis=0)  # (B, 2)
    g.op("Gather", [d_i, g.const("index.zero", np.array(0, np.int64))], "distance", outputs=["distance"], axis=1)

    def value(t) -> onnx.ValueInfoProto:
        return helper.make_tensor_value_info(t.name, TensorProto.FLOAT, list(t.shape))

    graph = helper.make_graph(
        g.nodes, "smartposer_streaming", [value(t) for t in spec.inputs], [value(t) for t in spec.outputs], g.inits
    )
    return helper.make_model(graph, opset_imports=[helper.make_opsetid("", ONNX_OPSET)], ir_version=8)
