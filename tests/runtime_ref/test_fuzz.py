"""Fuzzed inputs (hypothesis): every call returns a finite pose or raises the project's documented error,
never another exception and never a non-finite output; after an error the object keeps working."""

from __future__ import annotations

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from smartposer.runtime_ref import InputError, SmartPoserError, StreamingPoser
from smartposer.runtime_ref.assembler import FrameAssembler
from smartposer.runtime_ref.calibration import calibrate
from smartposer.runtime_ref.synthetic import random_frames

CASES = {"stream": 0, "assembler": 0, "calibration": 0}
SPECIALS = [np.nan, np.inf, -np.inf, 1e308, -1e308, 1e6, 0.0, -0.0, 1e-320]


def corrupt_frame(draw, good: np.ndarray):
    kind = draw(st.sampled_from(["good", "special", "shape", "dtype", "scale_rot", "zero_rot", "list", "scalar"]))
    f = good.copy()
    if kind == "special":
        f[draw(st.integers(0, 24))] = draw(st.sampled_from(SPECIALS))
    elif kind == "shape":
        return np.resize(f, draw(st.sampled_from([(24,), (26,), (1, 25), (5, 5), (0,)])))
    elif kind == "dtype":
        return f.astype(draw(st.sampled_from([complex, object, str, bool])))
    elif kind == "scale_rot":
        f[1:10] *= draw(st.floats(0.5, 2.0))
    elif kind == "zero_rot":
        f[10:19] = 0.0
    elif kind == "list":
        return f.tolist()
    elif kind == "scalar":
        return draw(st.sampled_from([None, "frame", 3.0]))
    return f


@settings(
    max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture]
)
@given(st.data())
def test_fuzzed_stream(runtime, data):
    good = random_frames(np.random.default_rng(data.draw(st.integers(0, 10_000))), 40)
    stream = StreamingPoser(runtime, 1.7)
    for n in range(40):
        frame = corrupt_frame(data.draw, good[n])
        ts = data.draw(st.sampled_from([None, 0.04 * n, np.nan, "t"]))
        CASES["stream"] += 1
        try:
            out = stream.push(frame, timestamp=ts)
        except InputError:
            continue
        if out is not None:
            assert np.isfinite(out.joints_m).all() and np.isfinite(out.distance_m)
    # still works after all that
    for f in good[:6]:
        out = stream.push(f)
    assert out is not None and np.isfinite(out.joints_m).all()


quats = st.one_of(
    st.tuples(st.floats(-1, 1), st.floats(-1, 1), st.floats(-1, 1), st.floats(-1, 1)),
    st.sampled_from([(0, 0, 0, 0), (np.nan, 0, 0, 1), (0, 0, 0, 2), (0, 0, 0, 1)]),
)


@settings(max_examples=80, deadline=None)
@given(
    st.lists(
        st.tuples(
            st.sampled_from(["phone", "watch", "uwb"]),
            st.one_of(st.floats(-1, 5), st.sampled_from([np.nan, np.inf])),
            quats,
            st.sampled_from([0.0, 1.0, np.nan, np.inf]),
            st.sampled_from([0.5, None, np.nan, -1.0, np.inf]),
        ),
        max_size=60,
    )
)
def test_fuzzed_assembler(events):
    asm = FrameAssembler()
    for kind, t, q, a, d in events:
        CASES["assembler"] += 1
        try:
            if kind == "phone":
                frames = asm.push_phone(t, q, [a, 0, 0])
            elif kind == "watch":
                frames = asm.push_watch(t, q, [a, 0, 0])
            else:
                frames = asm.push_uwb(t, d)
        except InputError:
            continue
        for f in frames:
            assert np.isfinite(f.t) and np.isfinite(f.phone_quat).all() and np.isfinite(f.watch_quat).all()
            assert np.isnan(f.distance_m) or (np.isfinite(f.distance_m) and f.distance_m >= 0)
    for f in asm.flush():
        assert np.isfinite(f.phone_acc_g).all()


@settings(max_examples=40, deadline=None)
@given(st.integers(1, 30), st.sampled_from(["good", "nan", "zero", "moving", "short", "shape"]), st.integers(0, 1000))
def test_fuzzed_calibration(n, kind, seed):
    rng = np.random.default_rng(seed)
    q = np.tile([0.0, 0.0, 0.0, 1.0], (n, 1))
    acc = rng.normal(0, 0.01, (n, 3))
    tq = np.tile([0.0, 0.0, np.sin(np.pi / 8), np.cos(np.pi / 8)], (n, 1))
    if kind == "nan":
        acc[0, 0] = np.nan
    elif kind == "zero":
        tq[0] = 0
    elif kind == "moving":
        q = rng.normal(size=(n, 4))
        q /= np.linalg.norm(q, axis=1, keepdims=True)
    elif kind == "short":
        q, acc = q[:2], acc[:2]
    elif kind == "shape":
        acc = acc[:, :2]
    CASES["calibration"] += 1
    try:
        cal = calibrate(q, acc, q, acc, tq, tq)
    except SmartPoserError:
        return
    for m in (cal.watch_alignment, cal.global_from_phone_ref, cal.phone_offset, cal.watch_offset):
        assert np.isfinite(m).all() and np.allclose(m.T @ m, np.eye(3), atol=1e-9)


def test_report_cases_tried():
    print(f"fuzz cases tried: {CASES}")
    assert sum(CASES.values()) > 1000
