"""Bidirectional LSTM layers in NumPy, laid out for speed on tiny recurrent steps.

Why this layout: one streaming step is ~500 recurrent steps of a tiny LSTM, so the cost is per-call numpy
overhead, not arithmetic. Each layer therefore

* projects the whole window's inputs for both directions in one matrix product (``x @ W_x``),
* runs the forward and backward directions together: one ``(B, 2H) @ (2H, 8H)`` block matrix per step,
* computes all gates with a single ``tanh``, using sigmoid(x) = (1 + tanh(x / 2)) / 2: the columns of the
  sigmoid gates (i, f, o) are pre-scaled by 1/2 when the weights are packed,
* reuses preallocated buffers (``out=``), so a step makes no new arrays.

Gate columns are packed as ``[i, f, o, g]`` blocks, each block holding the directions side by side. The
maths is torch's ``nn.LSTM`` (gate order i, f, g, o; ``c' = f*c + i*g``, ``h' = o*tanh(c')``) exactly.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

# torch's order of the four gate blocks in weight_ih / weight_hh / biases
_TORCH_GATES = {"i": 0, "f": 1, "g": 2, "o": 3}
_PACKED_ORDER = ("o", "i", "f", "g")  # sigmoid gates first (one slice covers them); i, f next to g, c


@dataclass(frozen=True)
class DirectionWeights:
    """One direction of one layer, as torch stores it."""

    w_ih: np.ndarray  # (4H, in)
    w_hh: np.ndarray  # (4H, H)
    b: np.ndarray  # (4H,) = bias_ih + bias_hh


@dataclass(frozen=True)
class PackedLayer:
    """Several directions of one layer packed for joint stepping (see module docstring)."""

    hidden: int
    n_dirs: int
    w_x: np.ndarray  # (in, 4 * n_dirs * H)
    b: np.ndarray  # (4 * n_dirs * H,)
    w_h: np.ndarray  # (n_dirs * H, 4 * n_dirs * H), block diagonal over directions


def pack(directions: list[DirectionWeights], dtype: np.dtype[Any] | type[np.floating[Any]] = np.float64) -> PackedLayer:
    """Pack the given directions (forward first) into one stepping layout, in ``dtype``."""
    H = directions[0].w_hh.shape[1]
    n = len(directions)
    n_in = directions[0].w_ih.shape[1]
    w_x = np.zeros((n_in, 4 * n * H), dtype)
    w_h = np.zeros((n * H, 4 * n * H), dtype)
    b = np.zeros(4 * n * H, dtype)
    for pos, gate in enumerate(_PACKED_ORDER):
        scale = 1.0 if gate == "g" else 0.5
        rows = slice(_TORCH_GATES[gate] * H, (_TORCH_GATES[gate] + 1) * H)
        for d, weights in enumerate(directions):
            cols = slice((pos * n + d) * H, (pos * n + d + 1) * H)
            w_x[:, cols] = scale * weights.w_ih[rows].T
            w_h[d * H : (d + 1) * H, cols] = scale * weights.w_hh[rows].T
            b[cols] = scale * weights.b[rows]
    return PackedLayer(hidden=H, n_dirs=n, w_x=w_x, b=b, w_h=w_h)


def _recur(z: np.ndarray, layer: PackedLayer, h0: np.ndarray, c0: np.ndarray, out: np.ndarray) -> None:
    """Run the recurrence over time-major pre-projected gates ``z`` (T, B, G).

    ``out[t]`` receives the hidden state after step t; ``c0`` is updated in place to the final cell state.
    One buffer holds ``[o | i | f | g | c]`` so that ``[i, f] * [g, c]`` is a single multiply; every view
    is made once, outside the loop: a step is nine numpy calls.
    """
    nH = layer.n_dirs * layer.hidden
    B = z.shape[1]
    w_h = layer.w_h
    dt = z.dtype
    big = np.empty((B, 5 * nH), dt)
    gates, sig = big[:, : 4 * nH], big[:, : 3 * nH]
    go, i_f, g_c, c = big[:, :nH], big[:, nH : 3 * nH], big[:, 3 * nH :], big[:, 4 * nH :]
    prod = np.empty((B, 2 * nH), dt)
    ig, fc = prod[:, :nH], prod[:, nH:]
    tmp = np.empty((B, nH), dt)
    c[:] = c0
    mm = np.dot if B == 1 else np.matmul  # np.dot is the cheaper call for a single row
    h = h0
    for z_t, h_out in zip(z, out):
        mm(h, w_h, out=gates)
        gates += z_t
        np.tanh(gates, out=gates)
        sig *= 0.5
        sig += 0.5
        np.multiply(i_f, g_c, out=prod)
        np.add(ig, fc, out=c)
        np.tanh(c, out=tmp)
        np.multiply(go, tmp, out=h_out)
        h = h_out
    c0[:] = c


def _project(x: np.ndarray, layer: PackedLayer) -> np.ndarray:
    """Time-major (T, B, G) input projections of batch-major x (B, T, in)."""
    return np.matmul(x.transpose(1, 0, 2), layer.w_x) + layer.b


def _reverse_backward_half(z: np.ndarray, H: int) -> np.ndarray:
    """Make step t of the packed gates hold the backward direction's frame T-1-t."""
    T, B, G = z.shape
    zz = z.reshape(T, B, 4, 2, H).copy()
    zz[:, :, :, 1, :] = zz[::-1, :, :, 1, :]
    return zz.reshape(T, B, G)


def bilstm_layer(x: np.ndarray, layer: PackedLayer) -> np.ndarray:
    """Full bidirectional layer: x (B, T, in) -> (B, T, 2H), [forward, backward] per frame as torch."""
    H = layer.hidden
    B, T, _ = x.shape
    z = _reverse_backward_half(_project(x, layer), H)
    dt = z.dtype
    out = np.empty((T, B, 2 * H), dt)
    _recur(z, layer, np.zeros((B, 2 * H), dt), np.zeros((B, 2 * H), dt), out)
    result = np.empty((B, T, 2 * H), dt)
    result[:, :, :H] = out[:, :, :H].transpose(1, 0, 2)
    result[:, :, H:] = out[::-1, :, H:].transpose(1, 0, 2)
    return result


def bilstm_layer_at(
    x: np.ndarray, both: PackedLayer, forward: PackedLayer, backward: PackedLayer, index: int
) -> np.ndarray:
    """The bidirectional layer's output at frame ``index`` only: x (B, T, in) -> (B, 2H).

    Exact, not an approximation: the forward direction at ``index`` depends on frames 0..index, the
    backward direction on frames index..T-1. Both run together for the shorter of the two, then the
    longer one goes on alone.
    """
    H = both.hidden
    B, T, _ = x.shape
    n_fwd, n_bwd = index + 1, T - index
    joint = min(n_fwd, n_bwd)
    xt = x.transpose(1, 0, 2)
    z = np.matmul(np.concatenate([xt[:joint], xt[T - joint :]]), both.w_x) + both.b
    z = _reverse_backward_half(z, H)[:joint]
    dt = z.dtype
    h = np.zeros((B, 2 * H), dt)
    c = np.zeros((B, 2 * H), dt)
    out = np.empty((joint, B, 2 * H), dt)
    _recur(z, both, h, c, out)
    result = np.empty((B, 2 * H), dt)
    result[:, :H] = out[joint - 1, :, :H]
    result[:, H:] = out[joint - 1, :, H:]
    if n_fwd > joint:
        rest = np.matmul(xt[joint:n_fwd], forward.w_x) + forward.b
        outf = np.empty((n_fwd - joint, B, H), dt)
        _recur(rest, forward, np.ascontiguousarray(out[joint - 1, :, :H]), np.ascontiguousarray(c[:, :H]), outf)
        result[:, :H] = outf[-1]
    elif n_bwd > joint:
        rest = np.matmul(xt[index : T - joint][::-1], backward.w_x) + backward.b
        outb = np.empty((n_bwd - joint, B, H), dt)
        _recur(rest, backward, np.ascontiguousarray(out[joint - 1, :, H:]), np.ascontiguousarray(c[:, H:]), outb)
        result[:, H:] = outb[-1]
    return result
