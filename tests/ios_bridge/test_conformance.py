"""The live sessions' conformance fixture (``conformance.json``, ``smartposer.ios_bridge.fixtures``): written
here from the shipped checkpoint and replayed through runtime_ref's ``SmartPoserSession``. Its Swift twin,
ConformanceFixtureTests, replays the same file through the Swift session; both must give these counters and
poses (docs/frame_layout.md, "Live sessions")."""

from __future__ import annotations

import inspect
import json
import re

import numpy as np
import pytest

from smartposer.export.checkpoint import DEFAULT_CHECKPOINT, load_checkpoint, to_bundle
from smartposer.ios_bridge import fixtures
from smartposer.runtime_ref import SmartPoserRuntime, layout, live_session
from smartposer.runtime_ref.streaming_poser import StreamingPoser


@pytest.fixture(scope="module")
def shipped_runtime() -> SmartPoserRuntime:
    return SmartPoserRuntime(to_bundle(load_checkpoint(DEFAULT_CHECKPOINT)))


@pytest.fixture(scope="module")
def written(tmp_path_factory, shipped_runtime) -> dict:
    """The fixture as the Swift test reads it: written to a file as strict JSON (no NaN), read back."""
    path = tmp_path_factory.mktemp("conformance") / "conformance.json"
    path.write_text(json.dumps(fixtures.conformance_fixture(shipped_runtime), allow_nan=False))
    return json.loads(path.read_text())


def replay(runtime, fx: dict, keep=lambda e: True):
    session = live_session.SmartPoserSession(runtime, fx["arm_span"])
    poses, checkpoints = [], {}
    for k, e in enumerate(fx["events"]):
        if keep(e):
            poses += fixtures.push_event(session, e)
        if (k + 1) % 100 == 0:
            checkpoints[k] = session.stats.to_dict()
    return session, poses + session.finish(), checkpoints


def test_every_drop_reason_the_session_counts_is_in_the_fixture(written):
    source = inspect.getsource(live_session)
    counted = set(re.findall(r'_drop\("(\w+)"\)', source)) | set(re.findall(r'dropped\["(\w+)"\]', source))
    assert counted == set(fixtures.DROP_REASONS) == set(written["drop_reasons"])
    dropped = written["expected"]["dropped"]
    assert set(dropped) == counted and all(n > 0 for n in dropped.values()), dropped
    assert written["expected"]["stale_frames"] > 0 and written["expected"]["calibrations_failed"] > 0
    assert written["expected"]["accepted"] + written["expected"]["dropped_total"] == len(written["events"])


def test_the_stream_exercises_the_outliers_and_the_recovery(written):
    # one outlier of each rule is left out, and calibration succeeds after the one failed attempt
    assert written["calibration_outliers"] == {"still_phone": 1, "still_watch": 1, "tpose_watch": 1}
    assert written["expected"]["calibrations_failed"] == 1 and written["expected"]["poses"] > 0
    assert written["expected"]["dropped"]["calibration_failed"] > 0


def test_the_limits_are_the_sessions_and_the_quaternion_rule_is_the_layouts(written):
    lim = written["limits"]
    assert lim["quaternion_norm_tolerance"] == layout.QUATERNION_NORM_TOLERANCE
    assert live_session.QUAT_NORM_RANGE == (
        1.0 - layout.QUATERNION_NORM_TOLERANCE,
        1.0 + layout.QUATERNION_NORM_TOLERANCE,
    )
    assert (lim["max_acc_g"], lim["max_distance_m"], lim["max_lead_s"]) == (
        live_session.MAX_ACC_G,
        live_session.MAX_DISTANCE_M,
        live_session.MAX_LEAD_S,
    )
    assert (lim["max_phase_samples"], lim["max_waiting"], lim["max_gap_s"]) == (
        live_session.MAX_PHASE_SAMPLES,
        live_session.MAX_WAITING,
        StreamingPoser.MAX_GAP_S,
    )


def test_replaying_the_written_file_gives_its_counters_and_poses(shipped_runtime, written):
    session, poses, checkpoints = replay(shipped_runtime, written)
    assert session.stats.to_dict() == written["expected"]
    assert dict(session.stats.calibration_outliers) == written["calibration_outliers"]
    for c in written["checkpoints"]:
        want = {k: v for k, v in c.items() if k != "after_event"}
        assert checkpoints[c["after_event"]] == want, c["after_event"]
    assert len(poses) == len(written["poses"]) == written["expected"]["poses"]
    worst = 0.0
    for p, w in zip(poses, written["poses"]):
        assert (p.frame_index, p.timestamp, p.ready) == (w["frame_index"], w["timestamp"], w["ready"])
        worst = max(
            worst,
            float(np.abs(p.joints_m.ravel() - np.array(w["joints_m"])).max()),
            abs(p.distance_m - w["distance_m"]),
        )
    assert worst <= written["tolerance_joints_m"]
    assert any(p.ready for p in poses) and not all(p.ready for p in poses), (
        "warm-ups and gap restarts are in the stream"
    )


def test_each_injected_sample_is_dropped_at_once_for_its_reason(shipped_runtime, written):
    session = live_session.SmartPoserSession(shipped_runtime, written["arm_span"])
    seen = set()
    for e in written["events"]:
        before = dict(session.stats.dropped)
        fixtures.push_event(session, e)
        if "expect" in e:
            assert session.stats.dropped[e["expect"]] == before.get(e["expect"], 0) + 1, e
            seen.add(e["expect"])
    assert seen == set(fixtures.DROP_REASONS) - {"waiting_overflow", "calibration_failed"}  # those drop earlier samples


def test_dropped_samples_leave_the_session_as_it_was(shipped_runtime, written):
    session, poses, _ = replay(shipped_runtime, written, keep=lambda e: "expect" not in e)
    assert session.stats.accepted == written["expected"]["accepted"]
    assert [(p.frame_index, p.timestamp) for p in poses] == [
        (w["frame_index"], w["timestamp"]) for w in written["poses"]
    ]
    assert np.allclose(
        [p.joints_m.ravel() for p in poses], [w["joints_m"] for w in written["poses"]], rtol=0, atol=1e-12
    )


@pytest.mark.parametrize(
    "scale, kept",
    [
        (1.0 + 0.9 * layout.QUATERNION_NORM_TOLERANCE, True),
        (1.0 - 0.9 * layout.QUATERNION_NORM_TOLERANCE, True),
        (1.0 + 1.1 * layout.QUATERNION_NORM_TOLERANCE, False),
        (1.05, False),
        (0.95, False),
    ],
)
def test_one_quaternion_norm_rule(shipped_runtime, scale, kept):
    session = live_session.SmartPoserSession(shipped_runtime, 1.7)
    session.push("phone", 1.0, [0.0, 0.0, 0.0, scale], [0.0, 0.0, 0.0], phase="still")
    assert session.stats.accepted == int(kept) and session.stats.dropped["bad_quaternion"] == int(not kept)
