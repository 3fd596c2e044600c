"""Bad input to the runtime: a clear InputError naming field and frame; a stream survives a refused frame."""

from __future__ import annotations

import numpy as np
import pytest

from smartposer.runtime_ref import InputError, StreamingPoser
from smartposer.runtime_ref.synthetic import random_frames


def test_window_shape_dtype_and_values(runtime, windows):
    w = windows[0]
    with pytest.raises(InputError, match=r"window: expected shape \(125, 25\)"):
        runtime.predict_window(w[:100])
    with pytest.raises(InputError, match="expected real numbers"):
        runtime.predict_window(w.astype(complex))
    bad = w.copy()
    bad[42, 3] = np.nan
    with pytest.raises(InputError, match="NaN or inf"):
        runtime.predict_window(bad)
    bad = w.copy()
    bad[17, 10:19] = 0.0
    with pytest.raises(InputError, match="watch_rel_rot at frame 17: not a rotation"):
        runtime.predict_window(bad)
    with pytest.raises(InputError, match=r"windows\[1\] phone_rot at frame 5"):
        bad = windows.copy()
        bad[1, 5, 1:10] *= 3
        runtime.predict_windows(bad)
    with pytest.raises(InputError, match=r"expected shape \(N, 125, 25\)"):
        runtime.predict_windows(w)


def test_stream_refuses_bad_frames_and_keeps_working(runtime, rng):
    frames = random_frames(rng, 140)
    clean = StreamingPoser(runtime, 1.7)
    dirty = StreamingPoser(runtime, 1.7)
    for n, f in enumerate(frames):
        if n in (3, 60, 130):
            bad = f.copy()
            bad[n % 25] = np.inf
            with pytest.raises(InputError, match=f"frame at frame {n}"):
                dirty.push(bad)
            with pytest.raises(InputError, match=f"frame at frame {n}: expected shape"):
                dirty.push(f[:24])
            with pytest.raises(InputError, match=f"timestamp at frame {n}"):
                dirty.push(f, timestamp=float("nan"))
        a, b = clean.push(f), dirty.push(f)
        assert (a is None) == (b is None)
        if a is not None:
            np.testing.assert_array_equal(a.joints_m, b.joints_m)
            assert a.frame_index == b.frame_index


def test_stream_arm_span_checked(runtime):
    with pytest.raises(InputError, match="arm_span"):
        StreamingPoser(runtime, 0.4)
    with pytest.raises(InputError, match="arm_span"):
        StreamingPoser(runtime, "tall")


@pytest.mark.parametrize(
    "t, d, q, reason",
    [
        (np.int64(5), 0.5, None, None),
        (10**400, 0.5, None, "bad_timestamp"),
        (1.0, 10**400, None, "bad_distance"),
        (1.0, np.bool_(True), None, "bad_distance"),
        (1.0, None, ["0", "0", "0", "1"], "bad_quaternion"),
        (1.0, None, [0, 0, 0, 10**400], "bad_quaternion"),
        (1.0, None, np.array([0, 0, 0, 1], dtype=np.float32), None),
    ],
)
def test_session_numbers_follow_the_one_rule(runtime, t, d, q, reason):
    from smartposer.runtime_ref.live_session import SmartPoserSession

    sess = SmartPoserSession(runtime, 1.7)
    if q is None:
        sess.push("uwb", t, d=d, phase="still")
    else:
        sess.push("phone", t, q, [0.0, 0.0, 0.0], phase="still")
    assert (dict(sess.stats.dropped) == {reason: 1}) if reason else (not sess.stats.dropped and sess.stats.accepted)
