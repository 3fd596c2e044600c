"""Reliability: a long stream without drift or growth, recovery after a gap, untrusted files."""

from __future__ import annotations

import tracemalloc

import numpy as np
import pytest

from smartposer.export.checkpoint import bundle_from_model
from smartposer.runtime_ref import SmartPoserRuntime, StreamingPoser
from smartposer.runtime_ref.synthetic import random_frames


@pytest.fixture(scope="module")
def one_runtime(perturbed_model):
    """One model is enough here: these tests are about the stream's state, not the weights."""
    return SmartPoserRuntime(bundle_from_model(perturbed_model(0), "0" * 64))


class _SampledRuntime:
    """The real runtime, run only at sampled steps (a stand-in elsewhere): lets the suite push 30,000
    frames through the real ring buffer in seconds; the soak benchmark runs the model at every step."""

    def __init__(self, runtime, sample) -> None:
        self.runtime, self.config, self.sample, self.step = runtime, runtime.config, sample, 0

    def predict_at_output(self, windows, check=True):
        self.step += 1
        if self.sample(self.step):
            return self.runtime.predict_at_output(windows, check=check)
        return np.zeros((1, 3, 3)), np.zeros(1)


def test_15k_frames_no_drift_no_growth(one_runtime):
    """15,000 frames (10 minutes of data, 120 laps of the ring buffer): sampled steps equal fresh predictions and
    traced memory does not grow. 30,000 and 100,000 frames found nothing more; the 24-hour soak
    (``validation.soak``, 2.16 M frames) is where a day is checked."""
    frames = random_frames(np.random.default_rng(9), 997)  # a prime length: windows never repeat in phase
    every = 1_499
    proxy = _SampledRuntime(one_runtime, lambda s: s % every == 0)
    stream = StreamingPoser(proxy, 1.7)
    tracemalloc.start()
    checked = 0
    for k in range(15_000):
        out = stream.push(frames[k % len(frames)], timestamp=k * 0.04)
        if k == 3_000:  # after the first sampled predictions warmed numpy's caches
            base, _ = tracemalloc.get_traced_memory()
        if out is not None and proxy.step % every == 0:
            idx = np.arange(k - 124, k + 1) % len(frames)
            j, _ = one_runtime.predict_at_output(frames[idx][None])  # a fresh prediction of the same window
            np.testing.assert_array_equal(out.joints_span, j[0])
            assert out.frame_index == k - 5 and out.timestamp == (k - 5) * 0.04
            checked += 1
    end, _ = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    print(f"15,000 frames: {checked} sampled steps identical to fresh predictions; traced memory {base} -> {end} bytes")
    assert checked >= 9
    assert end - base < 64 * 1024, "the stream must not grow"


def test_recovery_after_a_gap(one_runtime):
    frames = random_frames(np.random.default_rng(4), 400)
    stream = StreamingPoser(one_runtime, 1.7)
    t = 0.0
    for f in frames[:200]:
        last = stream.push(f, timestamp=t)
        t += 0.04
    assert last.ready
    t += 3.0  # three seconds of silence (> MAX_GAP_S)
    outs = []
    for f in frames[200:]:
        outs.append(stream.push(f, timestamp=t))
        t += 0.04
    assert stream.gaps == 1
    assert all(o is None for o in outs[:5]), "no pose until frame n-5 exists after the gap"
    first = next(i for i, o in enumerate(outs) if o is not None)
    ready = next(i for i, o in enumerate(outs) if o is not None and o.ready)
    assert first == 5 and ready == 124
    print(
        f"after a 3 s gap: first pose {first} frames ({first * 0.04:.2f} s) after the data resumed, ready after "
        f"{ready} frames ({ready * 0.04:.2f} s)"
    )
    # the recovered stream equals a fresh stream started at the first frame after the gap
    fresh = StreamingPoser(one_runtime, 1.7)
    for k, f in enumerate(frames[200:]):
        ref = fresh.push(f)
        if ref is not None:
            np.testing.assert_array_equal(outs[k].joints_span, ref.joints_span)
            assert outs[k].ready == ref.ready
