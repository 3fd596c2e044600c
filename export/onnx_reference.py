"""The ONNX reference evaluator (``onnx.reference``), an implementation of the ONNX ops independent of
onnxruntime, extended where its ``LSTM`` stops short.

onnx 1.18's reference ``LSTM`` runs one direction only, ignores ``direction="reverse"`` and returns no
``Y_c``. Our ``LSTM`` keeps onnx's own per-step maths (``CommonLSTM._step``) and adds the rest
from the operator's specification: the reverse direction runs over the time-reversed sequence and its
outputs are flipped back to input order; ``Y`` is (seq, num_directions, batch, hidden) and ``Y_h``/``Y_c``
are the last step of each direction (the first frame, for the reverse one).
"""

from __future__ import annotations

import numpy as np
from onnx.reference import ReferenceEvaluator
from onnx.reference.ops.op_lstm import LSTM as _OnnxLSTM


class LSTM(_OnnxLSTM):
    """Replaces onnx's reference LSTM (the evaluator matches new ops by class name)."""

    op_domain = ""

    def _one(self, X, W, R, B, h0, c0, reverse: bool):
        H = R.shape[-1]
        batch = X.shape[1]
        B = np.zeros(8 * H, np.float32) if B is None else B
        h0 = np.zeros((batch, H), np.float32) if h0 is None else h0
        c0 = np.zeros((batch, H), np.float32) if c0 is None else c0
        xs = X[::-1] if reverse else X
        # CommonLSTM._step returns Y and Y_h only; we need the cell state too, so step here with its maths
        h, c = h0, c0
        ys = []
        for x in xs:
            gates = x @ W.T + h @ R.T + np.add(*np.split(B, 2))
            i, o, f, g = np.split(gates, 4, -1)  # ONNX gate order: i, o, f, c
            i, f, o, g = self.f(i), self.f(f), self.f(o), self.g(g)
            c = f * c + i * g
            h = o * self.h(c)
            ys.append(h)
        Y = np.stack(ys[::-1] if reverse else ys)
        return Y, h, c

    def _run(
        self,
        X,
        W,
        R,
        B=None,
        sequence_lens=None,
        initial_h=None,
        initial_c=None,
        P=None,
        activation_alpha=None,
        activation_beta=None,
        activations=None,
        clip=None,
        direction=None,
        hidden_size=None,
        input_forget=None,
        layout=None,
    ):
        if sequence_lens is not None or (P is not None and np.any(P)) or clip is not None or input_forget:
            raise NotImplementedError("LSTM with sequence_lens, peepholes, clip or input_forget")
        if activations is not None and [a.decode() if isinstance(a, bytes) else a for a in activations] not in (
            ["Sigmoid", "Tanh", "Tanh"],
            ["Sigmoid", "Tanh", "Tanh"] * 2,
        ):
            raise NotImplementedError(f"LSTM activations {activations}")
        if (getattr(self, "layout", 0) or 0) != 0:
            raise NotImplementedError("LSTM layout=1")
        direction = direction.decode() if isinstance(direction, bytes) else (direction or "forward")
        dirs = {"forward": [False], "reverse": [True], "bidirectional": [False, True]}[direction]
        Ys, hs, cs = [], [], []
        for k, reverse in enumerate(dirs):
            Y, h, c = self._one(
                X,
                W[k],
                R[k],
                None if B is None else B[k],
                None if initial_h is None else initial_h[k],
                None if initial_c is None else initial_c[k],
                reverse,
            )
            Ys.append(Y)
            hs.append(h)
            cs.append(c)
        Y = np.stack(Ys, axis=1).astype(X.dtype)
        outs = (Y, np.stack(hs).astype(X.dtype), np.stack(cs).astype(X.dtype))
        return outs[: self.n_outputs]


def reference_evaluator(path: str) -> ReferenceEvaluator:
    return ReferenceEvaluator(path, new_ops=[LSTM])
