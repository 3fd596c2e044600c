"""Simulator, recordings, calibration and the frame assembler."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from smartposer.runtime_ref import InputError, RecordingError
from smartposer.runtime_ref.assembler import FrameAssembler
from smartposer.runtime_ref.calibration import TPOSE_FOREARM, calibrate
from smartposer.runtime_ref.recording import load_recording
from smartposer.runtime_ref.recording_pipeline import process_recording
from smartposer.training.simulator.procedural import simulate_session

Q_ID = np.array([0.0, 0.0, 0.0, 1.0])


@pytest.fixture(scope="module")
def rec():
    return simulate_session(7, 40.0)


def test_simulator_is_seeded_and_plausible(rec):
    again = simulate_session(7, 40.0)
    np.testing.assert_array_equal(rec.phone_quat, again.phone_quat)
    assert 1.5 <= rec.arm_span_m <= 1.95
    for t, rate in ((rec.phone_t, 25), (rec.watch_t, 25), (rec.uwb_t, 5)):
        assert abs(1 / np.median(np.diff(t)) - rate) < 0.5
    assert np.isnan(rec.uwb_distance_m).any(), "no UWB dropouts simulated"
    err = np.abs(rec.uwb_distance_m - np.interp(rec.uwb_t, rec.phone_t, rec.gt_distance_m))
    assert np.nanmax(err) > 0.3, "no occlusion bias simulated"
    reach = np.linalg.norm(rec.gt_joints_m[:, 2], axis=1)
    assert reach.max() < 0.40 * rec.arm_span_m and reach.min() > 0.05


def test_the_phone_position_is_where_the_distance_says_it_is(rec, npz_with_changes, tmp_path):
    """``gt_phone_m`` (the geometry loss's anchor) is in the joints' frame: after the T-pose the true wrist is as
    far from it as the watch is from the phone, up to the watch's offset from the wrist; it survives a save and
    the pipeline, and a wrong shape or a far value is refused by name."""
    from smartposer.training.simulator.trajectories import WATCH_OUT_M

    after = rec.phone_t > rec.calib_tpose[1]
    wrist_phone = np.linalg.norm(rec.gt_joints_m[:, 2] - rec.gt_phone_m, axis=1)
    gap = np.abs(wrist_phone - rec.gt_distance_m)[after]
    assert gap.max() <= WATCH_OUT_M + 1e-9 and gap.max() > 0.5 * WATCH_OUT_M
    path = rec.save(tmp_path / "r.npz")
    back = load_recording(path)
    np.testing.assert_array_equal(back.gt_phone_m, rec.gt_phone_m)
    proc = process_recording(back)
    np.testing.assert_array_equal(proc.gt_phone_m, rec.gt_phone_m[np.searchsorted(rec.phone_t, proc.t)])
    data = dict(np.load(path))
    with pytest.raises(RecordingError, match="'gt_phone_m' has shape"):
        load_recording(npz_with_changes(tmp_path / "bad.npz", data, gt_phone_m=data["gt_phone_m"][:, :2]))
    far = data["gt_phone_m"].copy()
    far[9, 1] = 40.0
    with pytest.raises(RecordingError, match="'gt_phone_m' at index 9 is farther than"):
        load_recording(npz_with_changes(tmp_path / "bad.npz", data, gt_phone_m=far))


def test_recording_roundtrip_and_errors(npz_with_changes, rec, tmp_path):
    path = rec.save(tmp_path / "r.npz")
    back = load_recording(path)
    np.testing.assert_array_equal(back.watch_acc_g, rec.watch_acc_g)
    assert back.wearer == rec.wearer
    data = dict(np.load(path))

    def bad(**changes):

        return npz_with_changes(tmp_path / "bad.npz", data, **changes)

    with pytest.raises(RecordingError, match="bad.npz: missing array 'watch_quat'"):
        load_recording(bad(watch_quat=None))
    with pytest.raises(RecordingError, match="array 'phone_acc_g' has shape"):
        load_recording(bad(phone_acc_g=data["phone_acc_g"][:-3]))
    t = data["phone_t"].copy()
    t[50] = t[48]
    with pytest.raises(RecordingError, match="'phone_t' does not increase at index 50"):
        load_recording(bad(phone_t=t))
    t = data["phone_t"].copy()
    t[300:] += 3.0
    with pytest.raises(RecordingError, match="gap of 3.0"):
        load_recording(bad(phone_t=t))
    q = data["watch_quat"].copy()
    q[10] = np.nan
    with pytest.raises(RecordingError, match="'watch_quat' has NaN/inf at index 10"):
        load_recording(bad(watch_quat=q))
    with pytest.raises(RecordingError, match="missing array 'arm_span_m'"):
        load_recording(bad(arm_span_m=None))
    with pytest.raises(RecordingError, match="outside the plausible range"):
        load_recording(bad(arm_span_m=np.array(0.3)))
    with pytest.raises(RecordingError, match="recording not found"):
        load_recording(tmp_path / "none.npz")


@pytest.mark.parametrize("strap_deg,tol_deg", [([12, 0, 0], 1e-7), ([12, 4, -3], 5.5)])
def test_calibration_recovers_the_forearm_orientation(strap_deg, tol_deg):
    """Two devices with unknown reference yaws and unknown mounting: after calibration the watch
    reports the forearm's orientation in the body-at-T-pose frame. Exact when the strap turns the watch
    about the forearm axis; a strap tilted off that axis misleads the heading by about the tilt."""
    rng = np.random.default_rng(3)
    yaw_p, yaw_w = Rotation.from_euler("z", rng.uniform(-180, 180, 2), degrees=True)
    heading = Rotation.from_euler("z", 37, degrees=True)  # the wearer's facing in the world
    table = Rotation.from_euler("z", 80, degrees=True)
    strap = Rotation.from_euler("xyz", strap_deg, degrees=True)
    pocket = Rotation.from_euler("xyz", [95, -10, 170], degrees=True)
    n = 20
    still_p = (yaw_p.inv() * table).as_quat()[None].repeat(n, 0)
    still_w = (yaw_w.inv() * table).as_quat()[None].repeat(n, 0)
    forearm_t = heading * Rotation.from_matrix(TPOSE_FOREARM)
    tpose_w = (yaw_w.inv() * forearm_t * strap).as_quat()[None].repeat(n, 0)
    tpose_p = (yaw_p.inv() * heading * pocket).as_quat()[None].repeat(n, 0)
    bias = np.array([0.02, -0.03, 0.01])
    cal = calibrate(still_p, np.tile(bias, (n, 1)), still_w, np.zeros((n, 3)), tpose_p, tpose_w)
    np.testing.assert_allclose(cal.phone_acc_bias, bias * 9.80665, atol=1e-12)
    # a later pose: forearm raised forward, thigh swung
    forearm = heading * Rotation.from_euler("zy", [10, -40], degrees=True)
    thigh = heading * Rotation.from_euler("y", -20, degrees=True)
    qw = (yaw_w.inv() * forearm * strap).as_quat()[None]
    qp = (yaw_p.inv() * thigh * pocket).as_quat()[None]
    R_p, R_w, a_p, _ = cal.apply(qp, bias[None], qw, np.zeros((1, 3)))
    for got, want in ((R_w[0], heading.inv() * forearm), (R_p[0], heading.inv() * thigh)):
        err = np.degrees((Rotation.from_matrix(got).inv() * want).magnitude())
        assert err <= tol_deg, err
    np.testing.assert_allclose(a_p[0], 0.0, atol=1e-9)  # bias removed


def test_calibration_refuses_bad_phases():
    n = 20
    q = np.tile(Q_ID, (n, 1))
    moving = Rotation.from_euler("z", np.linspace(0, 40, n), degrees=True).as_quat()
    with pytest.raises(InputError, match="phone: moved during the side-by-side phase"):
        calibrate(moving, np.zeros((n, 3)), q, np.zeros((n, 3)), q, q)
    down = np.tile(Rotation.from_euler("y", 90, degrees=True).as_quat(), (n, 1))  # watch x axis vertical
    with pytest.raises(InputError, match="forearm is not horizontal"):
        calibrate(q, np.zeros((n, 3)), q, np.zeros((n, 3)), q, down)
    with pytest.raises(InputError, match="need >= 10"):
        calibrate(q[:3], np.zeros((3, 3)), q, np.zeros((n, 3)), q, q)
    with pytest.raises(InputError, match="not a unit quaternion"):
        calibrate(q * 2, np.zeros((n, 3)), q, np.zeros((n, 3)), q, q)


def test_assembler_hold_nearest_staleness_and_order():
    asm = FrameAssembler()
    out = []
    out += asm.push_uwb(0.00, 0.50)
    out += asm.push_watch(0.01, Q_ID, [0, 0, 1])
    out += asm.push_phone(0.00, Q_ID, [0, 0, 0])  # a watch sample at/after t has arrived: assembled at once
    assert len(out) == 1 and out[0].watch_dt == pytest.approx(0.01) and out[0].distance_m == 0.5
    assert not out[0].watch_stale and not out[0].uwb_stale
    out = asm.push_phone(0.04, Q_ID, [0, 0, 0])
    assert out == [], "frame must wait for a possibly nearer watch sample"
    out = asm.push_watch(0.05, Q_ID, [0, 0, 2])
    assert len(out) == 1 and out[0].watch_dt == pytest.approx(0.01) and out[0].watch_acc_g[2] == 2
    # watch samples may arrive out of order: a late, older one is accepted and kept in time order
    out = asm.push_phone(0.08, Q_ID, [0, 0, 0])
    out += asm.push_watch(0.09, Q_ID, [0, 0, 4])
    assert len(out) == 1 and out[0].watch_acc_g[2] == 4
    assert asm.push_watch(0.075, Q_ID, [0, 0, 3]) == []
    out = asm.push_phone(0.081, Q_ID, [0, 0, 0])  # nearest of 0.075 and 0.09 is 0.075
    assert len(out) == 1 and out[0].watch_acc_g[2] == 3
    # UWB dropout holds the previous value; the hold's age grows; stale after UWB_STALE_S
    asm.push_uwb(0.2, float("nan"))
    frames = []
    for k in range(3, 40):
        t = 0.04 * k
        frames += asm.push_phone(t + 0.001, Q_ID, [0, 0, 0])
        frames += asm.push_watch(t + 0.012, Q_ID, [0, 0, 0])
    assert all(f.distance_m == 0.5 for f in frames)
    ages = [f.uwb_age_s for f in frames]
    assert ages == sorted(ages)
    assert [f.uwb_stale for f in frames] == [a > FrameAssembler.UWB_STALE_S for a in ages]
    assert frames[-1].uwb_stale
    # watch silent: the frame waits WATCH_WAIT_S, then is assembled stale
    silent = []
    for k in range(40, 52):
        silent += asm.push_phone(0.04 * k + 0.001, Q_ID, [0, 0, 0])
    assert silent and all(f.watch_stale for f in silent if abs(f.watch_dt) > FrameAssembler.WATCH_STALE_S)
    assert silent[-1].watch_stale
    with pytest.raises(InputError, match="phone sample .* not after the previous one"):
        asm.push_phone(0.5, Q_ID, [0, 0, 0])
    with pytest.raises(InputError, match="repeats an earlier sample"):
        asm.push_watch(0.09, Q_ID, [0, 0, 0])
    with pytest.raises(InputError, match="not a unit quaternion"):
        asm.push_watch(3.0, [0, 0, 0, 0], [0, 0, 0])
    assert asm.push_phone(3.0, Q_ID, [0, 0, 0]) is not None  # still usable after errors


def test_processed_recording_is_calibrated(rec):
    pr = process_recording(rec)
    assert pr.features.shape[1] == 25 and len(pr.t) > 700
    assert pr.t[0] > rec.calib_tpose[1]
    assert pr.usable.mean() > 0.95
    # after calibration, the body-frame vertical of the thigh (phone) is close to vertical while standing
    R_p = pr.features[:, 1:10].reshape(-1, 3, 3)
    assert np.median(R_p[:, 2, 2]) > 0.9


def test_training_refuses_too_little_data(tmp_path):
    from smartposer.runtime_ref.errors import DatasetTooSmall
    from smartposer.training.config import TrainConfig
    from smartposer.training.data import load_dir, processed, simulated
    from smartposer.training.train import train

    short = processed(simulated([11, 12], 20.0))
    with pytest.raises(
        DatasetTooSmall, match=r"training data has \d+ windows of 125 frames; need at least 32 \(about 2.7 minutes"
    ):
        train(short, short, TrainConfig(epochs=1), progress=False)
    with pytest.raises(RecordingError, match="no .npz recordings"):
        load_dir(tmp_path)
    with pytest.raises(RecordingError, match="data folder not found"):
        load_dir(tmp_path / "none")
