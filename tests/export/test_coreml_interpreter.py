"""The Core ML program interpreter, checked op by op against each op's documented semantics on small
programs built with coremltools' MIL builder, then on our models against torch (fp32 program)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

ct = pytest.importorskip("coremltools")  # a core dependency; never missing in CI
from coremltools.converters.mil import Builder as mb  # noqa: E402
from coremltools.converters.mil.mil import types  # noqa: E402

from smartposer.export.coreml_interpreter import CoreMLProgram, UnsupportedOpError  # noqa: E402


def _save(prog, tmp_path, name, target=ct.target.iOS16):
    model = ct.convert(
        prog,
        convert_to="mlprogram",
        minimum_deployment_target=target,
        compute_precision=ct.precision.FLOAT32,
        skip_model_load=True,
    )
    path = tmp_path / f"{name}.mlpackage"
    model.save(str(path))
    return CoreMLProgram(path)


def _sigmoid(x):
    return 1 / (1 + np.exp(-x))


def test_elementwise_and_shape_ops(tmp_path):
    rng = np.random.default_rng(0)
    xv = rng.standard_normal((2, 3, 4)).astype(np.float32)

    @mb.program(input_specs=[mb.TensorSpec(shape=(2, 3, 4))], opset_version=ct.target.iOS16)
    def prog(x):
        t = mb.transpose(x=x, perm=[2, 0, 1], name="t")
        s = mb.slice_by_index(x=x, begin=[0, 1, 0], end=[2, 3, 4], stride=[1, 1, 2], name="s")
        sq = mb.slice_by_index(x=x, begin=[1, 0, 0], end=[2, 3, 4], squeeze_mask=[True, False, False], name="sq")
        c = mb.concat(values=[x, x], axis=-1, name="c")
        e = mb.expand_dims(x=sq, axes=[0], name="e")
        ti = mb.tile(x=e, reps=[2, 1, 1], name="ti")
        m = mb.mul(x=x, y=ti, name="m")
        r = mb.reduce_sum(x=m, axes=[-1], keep_dims=False, name="r")
        lt = mb.less(x=r, y=0.0, name="lt")
        sel = mb.select(cond=mb.expand_dims(x=lt, axes=[-1]), a=x, b=mb.mul(x=x, y=-1.0), name="sel")
        rev = mb.reverse(x=x, axes=[1], name="rev")
        lin = mb.linear(
            x=x,
            weight=np.arange(8, dtype=np.float32).reshape(2, 4) / 10,
            bias=np.array([1.0, -1.0], np.float32),
            name="lin",
        )
        cast = mb.cast(x=mb.cast(x=x, dtype="fp16"), dtype="fp32", name="cast")
        sqrt = mb.sqrt(x=mb.add(x=mb.mul(x=x, y=x), y=1e-6), name="sqrt")  # the bone projection's norm
        rsqrt = mb.rsqrt(x=mb.mul(x=x, y=x), epsilon=1e-3, name="rsqrt")
        div = mb.real_div(x=x, y=sqrt, name="div")
        return t, s, sq, c, ti, r, sel, rev, lin, cast, sqrt, rsqrt, div

    p = _save(prog, tmp_path, "ops")
    out = p.predict({"x": xv})
    got = [out[n] for n in p.output_names]
    sq = xv[1]
    r = (xv * np.stack([sq, sq])).sum(-1)
    want = [
        xv.transpose(2, 0, 1),
        xv[0:2, 1:3, 0:4:2],
        xv[1],
        np.concatenate([xv, xv], -1),
        np.stack([sq, sq]),
        r,
        np.where((r < 0)[..., None], xv, -xv),
        xv[:, ::-1],
        xv @ (np.arange(8).reshape(2, 4) / 10).T + [1, -1],
        xv.astype(np.float16).astype(np.float32),
        np.sqrt(xv * xv + 1e-6),
        1 / np.sqrt(xv * xv + 1e-3),
        xv / np.sqrt(xv * xv + 1e-6),
    ]
    for name, g, w in zip(p.output_names, got, want):
        np.testing.assert_allclose(g, w, rtol=1e-6, atol=1e-6, err_msg=name)
    _batch_equals_runs(p, {"x": np.stack([xv, -xv, 2 * xv])})

    @mb.program(input_specs=[mb.TensorSpec(shape=(2, 1, 4))], opset_version=ct.target.iOS16)
    def prog2(x):  # the ops above leave out, for the batched path's axis and shape rewriting
        sq = mb.squeeze(x=x, axes=[1], name="sq")
        sq_all = mb.squeeze(x=x, name="sq_all")
        rs = mb.reshape(x=x, shape=[4, 2], name="rs")
        mm = mb.matmul(x=sq, y=np.arange(12, dtype=np.float32).reshape(4, 3) / 7, transpose_x=False, name="mm")
        mmt = mb.matmul(x=sq, y=sq, transpose_y=True, name="mmt")
        act = mb.add(x=mb.sigmoid(x=x), y=mb.tanh(x=mb.square(x=x)), name="act")
        cmp = mb.select(cond=mb.greater(x=x, y=0.0), a=x, b=mb.identity(x=x), name="cmp")
        red = mb.reduce_sum(x=x, name="red")
        return sq, sq_all, rs, mm, mmt, act, cmp, red

    p2 = _save(prog2, tmp_path, "ops2")
    x2 = rng.standard_normal((2, 1, 4)).astype(np.float32)
    got2 = p2.predict({"x": x2})
    want2 = [
        x2[:, 0],
        x2[:, 0],
        x2.reshape(4, 2),
        x2[:, 0] @ (np.arange(12).reshape(4, 3) / 7),
        x2[:, 0] @ x2[:, 0].T,
        _sigmoid(x2) + np.tanh(x2 * x2),
        x2,
        np.sum(x2),
    ]
    for name, w in zip(p2.output_names, want2):
        np.testing.assert_allclose(got2[name], w, rtol=1e-5, atol=1e-6, err_msg=name)
    _batch_equals_runs(p2, {"x": np.stack([x2, -x2, 0.5 * x2, x2[::-1]])})


def _batch_equals_runs(p: CoreMLProgram, inputs: dict, states: dict | None = None) -> None:
    """predict_batch over R runs gives, bit for bit, what R predict calls give (outputs and states)."""
    before = {k: v.copy() for k, v in (states or {}).items()}
    batch = p.predict_batch(inputs, states)
    for r in range(len(next(iter(inputs.values())))):
        state = {k: v[r].copy() for k, v in before.items()} or None
        single = p.predict({k: v[r] for k, v in inputs.items()}, state)
        for name in p.output_names:
            np.testing.assert_array_equal(batch[name][r], single[name], err_msg=f"run {r}: {name}")
        for name in state or {}:
            np.testing.assert_array_equal(states[name][r], state[name], err_msg=f"run {r}: state {name}")


@pytest.mark.parametrize("direction", ["forward", "reverse", "bidirectional"])
def test_lstm_op_semantics(tmp_path, direction):
    rng = np.random.default_rng(1)
    T, B, I, H = 7, 2, 5, 3  # noqa: E741 - the LSTM literature's names
    d = 2 if direction == "bidirectional" else 1
    w = {
        k: rng.standard_normal(s).astype(np.float32) * 0.5
        for k, s in [
            ("wih", (4 * H, I)),
            ("whh", (4 * H, H)),
            ("b", (4 * H,)),
            ("wihb", (4 * H, I)),
            ("whhb", (4 * H, H)),
            ("bb", (4 * H,)),
        ]
    }
    xv = rng.standard_normal((T, B, I)).astype(np.float32)
    h0 = rng.standard_normal((B, d * H)).astype(np.float32) * 0.1
    c0 = rng.standard_normal((B, d * H)).astype(np.float32) * 0.1

    @mb.program(input_specs=[mb.TensorSpec(shape=(T, B, I))], opset_version=ct.target.iOS16)
    def prog(x):
        kw = dict(weight_ih_back=w["wihb"], weight_hh_back=w["whhb"], bias_back=w["bb"]) if d == 2 else {}
        return mb.lstm(
            x=x,
            initial_h=h0,
            initial_c=c0,
            weight_ih=w["wih"],
            weight_hh=w["whh"],
            bias=w["b"],
            direction=direction,
            output_sequence=True,
            **kw,
        )

    p = _save(prog, tmp_path, f"lstm_{direction}")
    seq, h, c = (p.predict({"x": xv})[n] for n in p.output_names)

    def ref(wih, whh, b, hh, cc, order):  # documented semantics: gates stacked [i, f, o, z]
        outs = np.zeros((T, B, H))
        for t in order:
            g = xv[t] @ wih.T + hh @ whh.T + b
            i, f, o, z = (
                _sigmoid(g[:, :H]),
                _sigmoid(g[:, H : 2 * H]),
                _sigmoid(g[:, 2 * H : 3 * H]),
                np.tanh(g[:, 3 * H :]),
            )
            cc = f * cc + i * z
            hh = o * np.tanh(cc)
            outs[t] = hh
        return outs, hh, cc

    fwd = range(T) if direction != "reverse" else range(T - 1, -1, -1)
    o1, h1, c1 = ref(w["wih"], w["whh"], w["b"], h0[:, :H], c0[:, :H], fwd)
    if d == 2:
        o2, h2, c2 = ref(w["wihb"], w["whhb"], w["bb"], h0[:, H:], c0[:, H:], range(T - 1, -1, -1))
        o1, h1, c1 = np.concatenate([o1, o2], -1), np.concatenate([h1, h2], -1), np.concatenate([c1, c2], -1)
    np.testing.assert_allclose(seq, o1, atol=1e-5)
    np.testing.assert_allclose(h, h1, atol=1e-5)
    np.testing.assert_allclose(c, c1, atol=1e-5)
    _batch_equals_runs(p, {"x": np.stack([xv, xv[::-1], 0.5 * xv, -xv])})


def test_state_ops_replay_a_stream(tmp_path):
    @mb.program(
        input_specs=[
            mb.TensorSpec(shape=(1, 3), dtype=types.fp16),
            mb.StateTensorSpec(shape=(1, 4, 3), dtype=types.fp16),
        ],
        opset_version=ct.target.iOS18,
    )
    def prog(x, buffer):
        buf = mb.read_state(input=buffer)
        shifted = mb.concat(
            values=[mb.slice_by_index(x=buf, begin=[0, 1, 0], end=[1, 4, 3]), mb.expand_dims(x=x, axes=[1])], axis=1
        )
        new = mb.slice_update(x=buf, update=shifted, begin=[0, 0, 0], end=[1, 4, 3])
        mb.coreml_update_state(state=buffer, value=new)
        return mb.reduce_sum(x=new, axes=[1], name="total")

    model = ct.convert(prog, convert_to="mlprogram", minimum_deployment_target=ct.target.iOS18, skip_model_load=True)
    path = tmp_path / "state.mlpackage"
    model.save(str(path))
    p = CoreMLProgram(path)
    state = p.make_state()
    frames = np.arange(18, dtype=np.float16).reshape(6, 1, 3)
    for k, f in enumerate(frames):
        total = p.predict({"x": f}, state)["total"]
        window = frames[max(0, k - 3) : k + 1, 0]
        np.testing.assert_allclose(total[0], window.sum(0), atol=1e-2)
    assert state["buffer"].shape == (1, 4, 3)
    np.testing.assert_array_equal(state["buffer"][0], frames[2:, 0])
    _batch_equals_runs(
        p,
        {"x": frames[:3]},
        {"buffer": np.stack([state["buffer"], state["buffer"] * 2, np.zeros_like(state["buffer"])])},
    )


def test_unknown_op_is_an_error_naming_it(tmp_path):
    @mb.program(input_specs=[mb.TensorSpec(shape=(2, 2))], opset_version=ct.target.iOS16)
    def prog(x):
        return mb.relu(x=mb.mul(x=x, y=2.0))

    model = ct.convert(prog, convert_to="mlprogram", minimum_deployment_target=ct.target.iOS16, skip_model_load=True)
    model.save(str(tmp_path / "relu.mlpackage"))
    with pytest.raises(UnsupportedOpError, match=r"\['relu'\]"):
        CoreMLProgram(tmp_path / "relu.mlpackage")


def test_our_models_at_fp32_match_torch(torch_predict, tmp_path, model, windows):

    from smartposer.export.config import COREML_STATELESS, COREML_WINDOW
    from smartposer.export.coreml_export import convert_coreml, save_coreml
    from smartposer.export.wrappers import StatelessStreaming
    from smartposer.runtime_ref.synthetic import random_frames

    p = CoreMLProgram(save_coreml(convert_coreml(model, COREML_WINDOW, "fp32", "x"), tmp_path / "w.mlpackage"))
    tj, td = torch_predict(model, windows[:3])
    for k in range(3):
        out = p.predict({"window": windows[k : k + 1].astype(np.float32)})
        assert np.abs(out["joints"].reshape(125, 3, 3) - tj[k]).max() < 1e-5
        assert np.abs(out["distance"][0] - td[k]).max() < 1e-5
    s = CoreMLProgram(save_coreml(convert_coreml(model, COREML_STATELESS, "fp32", "x"), tmp_path / "s.mlpackage"))
    ref = StatelessStreaming(model).eval()
    win_c = np.zeros((1, 125, 25), np.float32)
    win_t = torch.zeros(1, 125, 25)
    for f in random_frames(np.random.default_rng(2), 20):
        out = s.predict({"frame": f[None].astype(np.float32), "window_in": win_c})
        win_c = out["window_out"]
        with torch.no_grad():
            j, d, win_t = ref(torch.as_tensor(f[None], dtype=torch.float32), win_t)
        assert np.abs(out["joints"] - j.numpy()).max() < 1e-5
        np.testing.assert_array_equal(win_c, win_t.numpy())


@pytest.mark.parametrize("kind", ["streaming_stateless", "streaming_stateful"])
def test_batched_stream_replay_is_stepping(tmp_path, model, kind, monkeypatch):
    """``run_all`` (steps in batches, each step's window predicted from the frames and checked) gives bit
    for bit what stepping gives, on the mixed-precision program we ship; also when its predictions are
    wrong (forced here), where it must fall back to the true window."""
    from smartposer.export import backends as B
    from smartposer.export.config import COREML_STATEFUL, COREML_STATELESS
    from smartposer.export.coreml_export import convert_coreml, save_coreml
    from smartposer.runtime_ref.synthetic import random_frames

    spec = COREML_STATELESS if kind == "streaming_stateless" else COREML_STATEFUL
    path = save_coreml(convert_coreml(model, spec, "mixed", "x"), tmp_path / "m.mlpackage")
    frames = random_frames(np.random.default_rng(4), 40)
    backend = B.CoreMLInterpreterStep(path)
    stepped = [backend.step(f) for f in frames]
    want = {k: np.stack([np.asarray(o[k]) for o in stepped]) for k in stepped[0]}
    monkeypatch.setattr(B, "INTERPRETER_RUNS", 16)  # several batches, one partial
    for label, corrupt in (("predicted windows", None), ("wrong predictions", [3, 17, 18, 39])):
        if corrupt:
            real = B._rolling_windows

            def wrong(frames, dtype, start, stop, real=real, corrupt=corrupt):
                w = real(frames, dtype, start, stop).copy()
                for c in corrupt:
                    if start <= c < stop:
                        w[c - start] += 1.0
                return w

            monkeypatch.setattr(B, "_rolling_windows", wrong)
        batches = []
        real_batch = backend.program.predict_batch
        monkeypatch.setattr(
            backend.program,
            "predict_batch",
            lambda i, s=None, b=batches, real=real_batch: b.append(1) or real(i, s),
            raising=False,
        )
        got = B.run_stream(backend, frames)
        monkeypatch.setattr(backend.program, "predict_batch", real_batch)
        assert got.keys() == want.keys(), label
        for k in want:
            np.testing.assert_array_equal(got[k], want[k], err_msg=f"{label}: {k}")
        if not corrupt:  # right predictions: one batch per 16 steps (both states of the stateful model predicted)
            assert len(batches) == 3, (label, len(batches))
