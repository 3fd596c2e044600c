"""Feature frames: the documented formulas (checked with scipy's Rotation, an independent implementation)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from smartposer.runtime_ref import InputError, build_frame, build_frames, layout


def _sample(rng, T):
    Rp = Rotation.random(T, random_state=rng)
    Rw = Rotation.random(T, random_state=rng)
    ap = rng.normal(0, 3, (T, 3))
    aw = rng.normal(0, 6, (T, 3))
    d = rng.uniform(0.2, 0.9, T)
    return Rp, Rw, ap, aw, d


def test_layout_constants():
    assert layout.WINDOW == 125 and layout.RATE_HZ == 25 and layout.OUTPUT_INDEX == 119 and layout.OUTPUT_LAG == 5
    assert layout.N_FEATURES == 25 and len(layout.FEATURE_NAMES) == 25
    assert layout.FEATURE_NAMES[0] == "distance" and layout.FEATURE_NAMES[1] == "phone_rot_00"
    assert layout.FEATURE_NAMES[10] == "watch_rel_rot_00" and layout.FEATURE_NAMES[19] == "phone_acc_x"
    assert layout.FEATURE_NAMES[24] == "watch_rel_acc_z"
    assert layout.JOINTS == ("shoulder", "elbow", "wrist")


def test_frame_formulas_against_scipy(rng):
    Rp, Rw, ap, aw, d = _sample(rng, 50)
    span = 1.73
    frames = build_frames(Rp.as_matrix(), Rw.as_matrix(), ap, aw, d, span)
    rel = (Rp.inv() * Rw).as_matrix()  # watch orientation in the phone's frame
    rel_acc = Rp.inv().apply(aw - ap)
    np.testing.assert_allclose(frames[:, 0], d / span, atol=1e-12)
    np.testing.assert_allclose(frames[:, 1:10], Rp.as_matrix().reshape(-1, 9), atol=1e-12)
    np.testing.assert_allclose(frames[:, 10:19], rel.reshape(-1, 9), atol=1e-12)
    np.testing.assert_allclose(frames[:, 19:22], ap / 30, atol=1e-12)
    np.testing.assert_allclose(frames[:, 22:25], rel_acc / 30, atol=1e-12)


def test_single_frame_equals_vectorised(rng):
    Rp, Rw, ap, aw, d = _sample(rng, 8)
    frames = build_frames(Rp.as_matrix(), Rw.as_matrix(), ap, aw, d, 1.6)
    for k in range(8):
        f = build_frame(Rp[k].as_matrix(), Rw[k].as_matrix(), ap[k], aw[k], d[k], 1.6, index=k)
        np.testing.assert_array_equal(f, frames[k])


def test_rotation_invariance_of_relative_block(rng):
    """Turning the whole body (same rotation on both devices) leaves the watch-relative features unchanged."""
    Rp, Rw, ap, aw, d = _sample(rng, 10)
    turn = Rotation.from_euler("z", 73, degrees=True)
    a = build_frames(Rp.as_matrix(), Rw.as_matrix(), ap, aw, d, 1.7)
    b = build_frames((turn * Rp).as_matrix(), (turn * Rw).as_matrix(), turn.apply(ap), turn.apply(aw), d, 1.7)
    np.testing.assert_allclose(a[:, 10:19], b[:, 10:19], atol=1e-12)
    np.testing.assert_allclose(a[:, 22:25], b[:, 22:25], atol=1e-12)


GOOD = dict(
    phone_rot=np.eye(3), watch_rot=np.eye(3), phone_acc=np.zeros(3), watch_acc=np.zeros(3), distance_m=0.5, arm_span=1.7
)


@pytest.mark.parametrize(
    "field,value,match",
    [
        ("phone_rot", np.eye(4), "phone_rot at frame 7: expected shape"),
        ("watch_rot", np.diag([1.0, 1.0, 1.1]), "watch_rot at frame 7: not a rotation"),
        ("watch_rot", np.diag([1.0, 1.0, -1.0]), "watch_rot at frame 7: not a rotation"),
        ("phone_acc", np.array([0.0, np.nan, 0.0]), "phone_acc at frame 7: contains NaN"),
        ("watch_acc", np.array([np.inf, 0.0, 0.0]), "watch_acc at frame 7: contains NaN or inf"),
        ("watch_acc", np.array(["a", "b", "c"]), "watch_acc at frame 7: expected real numbers"),
        ("distance_m", float("nan"), "distance at frame 7: contains NaN"),
        ("distance_m", -0.2, "distance at frame 7: negative"),
        ("arm_span", 0.0, "arm_span"),
        ("arm_span", 3.2, "outside the plausible range"),
        ("arm_span", float("nan"), "arm_span"),
    ],
)
def test_bad_single_frame(field, value, match):
    args = dict(GOOD, **{field: value})
    with pytest.raises(InputError, match=match):
        build_frame(index=7, **args)


def test_bad_recording_names_frame(rng):
    Rp, Rw, ap, aw, d = _sample(rng, 20)
    Rw_m = Rw.as_matrix()
    Rw_m[13] *= 2.0
    with pytest.raises(InputError, match="watch_rot at frame 13: not a rotation"):
        build_frames(Rp.as_matrix(), Rw_m, ap, aw, d, 1.7)
    ap[4, 1] = np.nan
    with pytest.raises(InputError, match=r"phone_acc: contains NaN or inf \(first at frame 4\)"):
        build_frames(Rp.as_matrix(), Rw.as_matrix(), ap, aw, d, 1.7)
    with pytest.raises(InputError, match=r"watch_acc: expected shape \(20, 3\)"):
        build_frames(Rp.as_matrix(), Rw.as_matrix(), np.zeros((20, 3)), aw[:5], d, 1.7)
