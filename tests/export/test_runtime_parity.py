"""runtime_ref against torch: every frame, both outputs, the pruned path and the streaming path."""

from __future__ import annotations

import numpy as np
import pytest

from smartposer.runtime_ref import StreamingPoser
from smartposer.runtime_ref.synthetic import random_frames

TOL = 1e-5


def test_window_parity_every_frame_both_outputs(torch_predict, model, runtime, windows):
    tj, td = torch_predict(model, windows)
    for w, j_ref, d_ref in zip(windows, tj, td):
        joints, distance = runtime.predict_window(w)
        assert joints.shape == (125, 3, 3) and distance.shape == (125,)
        per_frame_j = np.abs(joints - j_ref).reshape(125, -1).max(axis=1)
        per_frame_d = np.abs(distance - d_ref)
        assert per_frame_j.max() <= TOL, f"joints differ at frame {per_frame_j.argmax()}: {per_frame_j.max():.3g}"
        assert per_frame_d.max() <= TOL, f"distance differs at frame {per_frame_d.argmax()}: {per_frame_d.max():.3g}"
    # the outputs are not trivially small, so the bound above means something
    assert np.abs(tj).max() > 0.05 and np.std(td) > 1e-3


def test_float32_runtime_parity(torch_predict, model, runtime, windows):
    """The float32 runtime (for apps: faster) still holds 1e-5 against torch on every frame and output."""
    from smartposer.export.checkpoint import bundle_from_model
    from smartposer.runtime_ref import SmartPoserRuntime

    rt32 = SmartPoserRuntime(bundle_from_model(model, "0" * 64), dtype="float32")
    tj, td = torch_predict(model, windows)
    j, d = rt32.predict_windows(windows)
    assert np.abs(j - tj).max() <= TOL and np.abs(d - td).max() <= TOL
    pj, pd = rt32.predict_at_output(windows)
    assert np.abs(pj - tj[:, 119]).max() <= TOL and np.abs(pd - td[:, 119]).max() <= TOL


def test_batch_equals_single(runtime, windows):
    bj, bd = runtime.predict_windows(windows)
    for k, w in enumerate(windows):
        j, d = runtime.predict_window(w)
        np.testing.assert_allclose(bj[k], j, atol=1e-12)
        np.testing.assert_allclose(bd[k], d, atol=1e-12)


def test_pruned_path_equals_full_frame_119(runtime, windows):
    fj, fd = runtime.predict_windows(windows)
    pj, pd = runtime.predict_at_output(windows)
    idx = runtime.config.output_index
    assert idx == 119
    np.testing.assert_allclose(pj, fj[:, idx], atol=1e-12, rtol=0)
    np.testing.assert_allclose(pd, fd[:, idx], atol=1e-12, rtol=0)


def test_streaming_equals_window_prediction_every_step(runtime, rng):
    frames = random_frames(rng, 400)
    span = 1.7
    stream = StreamingPoser(runtime, span)
    outs = [stream.push(f, timestamp=0.04 * n) for n, f in enumerate(frames)]
    assert all(o is None for o in outs[:5])
    for n in range(5, len(frames)):
        out = outs[n]
        start = n - 124
        if start >= 0:
            window = frames[start : n + 1]
        else:  # warm-up: the first frame repeated in front (TransPose's policy)
            window = np.concatenate([np.repeat(frames[:1], -start, axis=0), frames[: n + 1]])
        j, d = runtime.predict_window(window)
        assert out.frame_index == n - 5
        assert out.timestamp == 0.04 * (n - 5)
        assert out.ready == (n >= 124)
        np.testing.assert_allclose(out.joints_span, j[119], atol=1e-12, rtol=0, err_msg=f"step {n}")
        np.testing.assert_allclose(out.joints_m, j[119] * span, atol=1e-12, rtol=0)
        np.testing.assert_allclose(out.distance_m, d[119] * span, atol=1e-12, rtol=0)


def test_recording_path_equals_streaming(runtime, rng):
    frames = random_frames(rng, 300)
    stream = StreamingPoser(runtime, 1.6)
    outs = [o for o in (stream.push(f) for f in frames) if o is not None]
    joints, distance = runtime.predict_recording(frames, chunk=64)
    assert joints.shape == (len(frames) - 5, 3, 3)
    np.testing.assert_allclose(joints, np.stack([o.joints_span for o in outs]), atol=1e-12, rtol=0)
    np.testing.assert_allclose(distance * 1.6, [o.distance_m for o in outs], atol=1e-12, rtol=0)


def test_reset_starts_a_new_warmup(runtime, rng):
    frames = random_frames(rng, 20)
    a = StreamingPoser(runtime, 1.7)
    for f in frames:
        a.push(f)
    a.reset()
    b = StreamingPoser(runtime, 1.7)
    for f in frames[10:]:
        ra, rb = a.push(f), b.push(f)
        if ra is None:
            assert rb is None
        else:
            np.testing.assert_array_equal(ra.joints_span, rb.joints_span)


def test_push_many_is_push(runtime, rng):
    """push_many: the same poses, frame indices, timestamps, ready flags, gaps and windows as pushing one by
    one, across a gap and a chunk boundary; a bad frame or timestamp anywhere leaves the stream untouched."""
    from smartposer.runtime_ref.errors import InputError

    frames = random_frames(rng, 160)
    stamps = np.arange(160) / 25.0
    stamps[90:] += 2.0  # a gap: the warm-up restarts
    one, many = StreamingPoser(runtime, 1.7), StreamingPoser(runtime, 1.7)
    want, want_windows = [], []
    for f, t in zip(frames, stamps):
        want.append(one.push(f, t))
        want_windows.append(one.current_window())
    windows: list = []
    got = many.push_many(frames[:70], stamps[:70], chunk=16, windows_out=windows) + many.push_many(
        frames[70:], stamps[70:], windows_out=windows
    )
    assert many.gaps == one.gaps == 1 and many.frames_pushed == 160
    np.testing.assert_array_equal(np.stack(windows), np.stack(want_windows))
    for w, g in zip(want, got):
        assert (w is None) == (g is None)
        if w is not None:
            assert (w.frame_index, w.timestamp, w.ready) == (g.frame_index, g.timestamp, g.ready)
            np.testing.assert_allclose(g.joints_m, w.joints_m, atol=1e-12, rtol=0)
            assert abs(g.distance_m - w.distance_m) < 1e-12
    bad = frames[:10].copy()
    bad[7, 3] = np.nan
    for args, where in (((bad,), "frame 167"), ((frames[:3], [100.0, 99.0, 101.0]), "frame 161")):
        with pytest.raises(InputError, match=where):
            many.push_many(*args)
        assert many.frames_pushed == 160


def test_torch_runtime_recording_is_runtime_refs(model, runtime, rng):
    """evaluate's torch runtime: predict_recording as runtime_ref computes it (same windows, frame 119)."""
    from smartposer.export.torch_runtime import TorchRuntime

    frames = random_frames(rng, 200)
    want_j, want_d = runtime.predict_recording(frames)
    got_j, got_d = TorchRuntime(model).predict_recording(frames, chunk=64)
    assert got_j.shape == want_j.shape and got_d.shape == want_d.shape
    assert np.abs(got_j - want_j).max() < TOL and np.abs(got_d - want_d).max() < TOL
