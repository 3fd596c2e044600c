"""The simulator's stages (Motion -> device trajectories -> sensor streams) and the mocap readers."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from smartposer.runtime_ref import RecordingError
from smartposer.runtime_ref.errors import InputError, UsageError
from smartposer.runtime_ref.recording_pipeline import process_recording
from smartposer.training.simulator.kinematics import (
    REQUIRED_JOINTS,
    Motion,
    chain,
    lowpass,
    mirror,
    resample,
    retarget,
    rotate_heading,
    sample,
    time_warp,
    transplant_arm,
)
from smartposer.training.simulator.mocap import (
    bvh_forward_kinematics,
    deepmimic_clips,
    load_motions,
    read_bvh,
    read_deepmimic,
    read_npz_motion,
)
from smartposer.training.simulator.phases import FS, TPOSE_PHASE, clip_time
from smartposer.training.simulator.procedural import Wearer, procedural_motion, simulate_motion
from smartposer.training.simulator.trajectories import (
    body_frame,
    body_joints,
    device_trajectories,
    forearm_frames,
    thigh_frames,
)
from smartposer.validation.coverage import coverage, plot_coverage


@pytest.fixture(scope="module")
def wearer():
    return Wearer.random(np.random.default_rng(21))


@pytest.fixture(scope="module")
def proc(wearer):
    motion, _ = procedural_motion(np.random.default_rng(5), 30.0, wearer)
    return motion


@pytest.fixture(scope="module")
def walk():
    return read_deepmimic(next(p for p in deepmimic_clips() if p.stem == "humanoid3d_walk"))


def _angle_deg(Ra, Rb):
    return np.degrees(Rotation.from_matrix(np.swapaxes(Ra, -1, -2) @ Rb).magnitude())


def test_deepmimic_clips_are_read_with_pybullets_kinematics(walk):
    clips = deepmimic_clips()
    assert len(clips) == 15
    assert walk.name == "walk" and walk.rate_hz == pytest.approx(30.0, abs=0.05) and walk.n_frames == 39
    j = walk.joints
    _, R = body_frame(walk)
    # z up, x forward, y left: the walker moves forward, the left shoulder is on +y, the head is up
    assert (R[0].T @ (j["pelvis"][-1] - j["pelvis"][0]))[0] > 1.0
    assert (R[0].T @ (j["left_shoulder"][0] - j["pelvis"][0]))[1] > 0.1
    assert j["neck"][:, 2].min() > j["pelvis"][:, 2].max()
    # link orientations agree with the positions: forearm x along elbow -> wrist, thigh z along knee -> hip
    fore = j["left_wrist"] - j["left_elbow"]
    np.testing.assert_allclose(
        np.einsum("ti,ti->t", walk.orientations["left_forearm"][:, :, 0], fore), np.linalg.norm(fore, axis=1), rtol=1e-5
    )
    thigh = j["left_hip"] - j["left_knee"]
    np.testing.assert_allclose(
        np.einsum("ti,ti->t", walk.orientations["left_thigh"][:, :, 2], thigh), np.linalg.norm(thigh, axis=1), rtol=1e-5
    )
    # the convention of frames derived from positions (bend axis = z) is the elbow link's, where bent
    upper = j["left_elbow"] - j["left_shoulder"]
    bend = np.degrees(
        np.arccos(np.einsum("ti,ti->t", upper, fore) / np.linalg.norm(upper, axis=1) / np.linalg.norm(fore, axis=1))
    )
    derived = forearm_frames(walk, R)
    assert (bend > 20).sum() > 10
    assert _angle_deg(derived, walk.orientations["left_forearm"])[bend > 20].max() < 0.01


@pytest.mark.parametrize("source", ["proc", "walk"])
def test_retarget_makes_the_arm_bones_exact(source, request, wearer):
    m = request.getfixturevalue(source)
    r = retarget(m, wearer.arm_span, wearer.upper_arm, wearer.forearm)
    j = r.joints
    np.testing.assert_allclose(
        np.linalg.norm(j["left_elbow"] - j["left_shoulder"], axis=1), wearer.upper_arm, rtol=1e-12
    )
    np.testing.assert_allclose(np.linalg.norm(j["left_wrist"] - j["left_elbow"], axis=1), wearer.forearm, rtol=1e-12)
    default = retarget(m, 1.7)
    np.testing.assert_allclose(
        np.linalg.norm(default.joints["left_elbow"] - default.joints["left_shoulder"], axis=1), 0.186 * 1.7
    )


def test_mirror_twice_is_identity_and_swaps_sides(walk):
    mm = mirror(walk)
    np.testing.assert_allclose(mm.joints["right_shoulder"], walk.joints["left_shoulder"] * [1, -1, 1])
    assert "right_forearm" in mm.orientations and np.allclose(np.linalg.det(mm.orientations["right_forearm"]), 1)
    back = mirror(mm)
    assert back.joints.keys() == walk.joints.keys()
    for k in walk.joints:
        np.testing.assert_array_equal(back.joints[k], walk.joints[k])
    for k in walk.orientations:
        np.testing.assert_allclose(back.orientations[k], walk.orientations[k], atol=1e-15)


def test_deepmimic_clips_carry_both_sides_so_mirrored_clips_keep_real_forearm_and_thigh(walk):
    j = walk.joints
    for side in ("left", "right"):
        fore, thigh = j[f"{side}_wrist"] - j[f"{side}_elbow"], j[f"{side}_hip"] - j[f"{side}_knee"]
        np.testing.assert_allclose(
            np.einsum("ti,ti->t", walk.orientations[f"{side}_forearm"][:, :, 0], fore),
            np.linalg.norm(fore, axis=1),
            rtol=1e-5,
        )
        np.testing.assert_allclose(
            np.einsum("ti,ti->t", walk.orientations[f"{side}_thigh"][:, :, 2], thigh),
            np.linalg.norm(thigh, axis=1),
            rtol=1e-5,
        )
    # the mirrored clip's left forearm is the real right one by the left's rule: walking is symmetric, so the
    # back of the hand (z) points where the real left one does, in the body frame (a wrong sign would flip it)
    mm = mirror(walk)
    zl = np.einsum("tji,tj->ti", body_frame(walk)[1], walk.orientations["left_forearm"][:, :, 2]).mean(0)
    zm = np.einsum("tji,tj->ti", body_frame(mm)[1], mm.orientations["left_forearm"][:, :, 2]).mean(0)
    np.testing.assert_allclose(zm, zl, atol=0.1)
    # a session mixing mirrored and plain clips keeps real left orientations (it lost them: only the left side
    # was read, so the mirrored clips had none, and the chain derived a forearm with no pronation for all)
    long = chain([walk, mm, walk])
    assert {"left_forearm", "left_thigh"} <= set(long.orientations)


def test_transplant_arm_puts_one_clips_arm_on_anothers_body(walk):
    punch = read_deepmimic(next(p for p in deepmimic_clips() if p.stem == "humanoid3d_punch"))
    body = rotate_heading(time_warp(walk, 1.3), 0.8)
    out = transplant_arm(body, punch)
    arm = resample(punch, body.rate_hz)
    n = out.n_frames
    assert n == min(body.n_frames, arm.n_frames) and out.rate_hz == body.rate_hz
    # the model's targets are the arm's, in its own heading frame; everything else is the body's
    np.testing.assert_allclose(body_joints(out), body_joints(arm)[:n], atol=1e-12)
    for k in ("pelvis", "left_hip", "left_knee", "left_shoulder", "right_wrist"):
        np.testing.assert_array_equal(out.joints[k], body.joints[k][:n])
    np.testing.assert_array_equal(out.orientations["left_thigh"], body.orientations["left_thigh"][:n])
    Rb, Ra = body_frame(out)[1], body_frame(arm)[1][:n]
    np.testing.assert_allclose(
        np.swapaxes(Rb, 1, 2) @ out.orientations["left_forearm"],
        np.swapaxes(Ra, 1, 2) @ arm.orientations["left_forearm"][:n],
        atol=1e-12,
    )


def test_twist_torso_turns_the_shoulders_about_the_spine_and_leaves_the_hips(walk):
    from smartposer.training.simulator.kinematics import twist_torso
    from smartposer.validation.coverage import clip_postures

    out = twist_torso(walk, np.full(walk.n_frames, np.radians(25.0)))
    for k in ("pelvis", "left_hip", "right_hip", "left_knee"):
        np.testing.assert_array_equal(out.joints[k], walk.joints[k])
    np.testing.assert_array_equal(out.orientations["left_thigh"], walk.orientations["left_thigh"])
    mid = [0.5 * (m.joints["left_shoulder"] + m.joints["right_shoulder"]) for m in (walk, out)]
    np.testing.assert_allclose(mid[1], mid[0], atol=1e-12)  # an axial twist: the spine stays where it was
    for a, b in (("left_shoulder", "left_elbow"), ("left_elbow", "left_wrist")):
        np.testing.assert_allclose(
            np.linalg.norm(out.joints[b] - out.joints[a], axis=1),
            np.linalg.norm(walk.joints[b] - walk.joints[a], axis=1),
            atol=1e-12,
        )
    # the forearm's frame turns with the arm: relative to the elbow->wrist line it is unchanged
    fore = [(m.joints["left_wrist"] - m.joints["left_elbow"]) for m in (walk, out)]
    proj = [
        np.einsum("tji,tj->ti", m.orientations["left_forearm"], f / np.linalg.norm(f, axis=1, keepdims=True))
        for m, f in zip((walk, out), fore)
    ]
    np.testing.assert_allclose(proj[1], proj[0], atol=1e-9)
    # walking upright: the spine is near vertical, so the shoulder line turns ~25 degrees off the hip line
    assert clip_postures(out)["torso_twist_median_deg"] == pytest.approx(
        clip_postures(walk)["torso_twist_median_deg"] + 25, abs=4
    )
    with pytest.raises(InputError, match="angle has shape"):
        twist_torso(walk, np.zeros(3))


def test_extended_procedural_thigh_turns_about_its_axis_as_real_thighs_do(wearer):
    def twist_deg(m):
        rel = np.einsum("tji,tjk->tik", thigh_frames(m, body_frame(m)[1]), m.orientations["left_thigh"])
        return np.degrees(np.arctan2(rel[:, 1, 0], rel[:, 0, 0]))

    plain, _ = procedural_motion(np.random.default_rng(9), 60.0, wearer)
    assert np.abs(twist_deg(plain)).max() < 1e-6  # the study's program: the thigh frame is the derived one
    per = [twist_deg(procedural_motion(np.random.default_rng(s), 60.0, wearer, extended=True)[0]) for s in range(8)]
    pooled = np.concatenate(per)
    # DeepMimic training clips: SD 14.9, p90 27 deg; here scaled per session by U(0, 1.5): pooled SD about 12
    assert 6 < pooled.std() < 22 and np.percentile(np.abs(pooled), 90) > 8
    assert min(p.std() for p in per) < 0.6 * max(p.std() for p in per)  # wearers differ


def test_extended_procedural_torso_twists_and_lies_down_with_arms_above_the_floor(wearer):
    from smartposer.training.simulator.procedural import FLOOR_CLEARANCE_M, TRUNK_TWIST_MAX_DEG
    from smartposer.validation.coverage import clip_postures

    plain, _ = procedural_motion(np.random.default_rng(9), 60.0, wearer)
    assert clip_postures(plain)["torso_twist_p90_deg"] < 1e-6  # the study's program: shoulders square to the hips
    per = [procedural_motion(np.random.default_rng(s), 150.0, wearer, extended=True)[0] for s in range(6)]
    twist = [clip_postures(m)["torso_twist_p90_deg"] for m in per]
    assert max(twist) > 15 and max(twist) <= TRUNK_TWIST_MAX_DEG + 1e-6
    lying = np.concatenate([m.joints["pelvis"][:, 2] < 0.2 for m in per])
    assert 0.02 < lying.mean() < 0.3  # some time on the floor, most of it not
    for m in per:
        sh, el, wr = (m.joints[k] for k in ("left_shoulder", "left_elbow", "left_wrist"))
        assert min(el[:, 2].min(), wr[:, 2].min()) >= FLOOR_CLEARANCE_M - 1e-9  # no arm through the floor
        np.testing.assert_allclose(np.linalg.norm(el - sh, axis=1), wearer.upper_arm, atol=1e-9)
        np.testing.assert_allclose(np.linalg.norm(wr - el, axis=1), wearer.forearm, atol=1e-9)
        fore = (wr - el) / wearer.forearm  # the watch's forearm frame still runs along the forearm
        np.testing.assert_allclose(m.orientations["left_forearm"][:, :, 0], fore, atol=1e-9)
        # no flips where the floor stops the arm: lifting the forearm alone about the elbow turned it by up to
        # 176° in one 5 ms frame; the whole arm lifted about the shoulder turns by at most ~30° there
        R = m.orientations["left_forearm"]
        step = np.degrees(np.arccos(np.clip((np.einsum("tij,tij->t", R[1:], R[:-1]) - 1) / 2, -1, 1)))
        assert step.max() < 45.0
    # lying on the back and face down: the thigh horizontal, the pocket facing up or down
    thigh = np.concatenate([m.joints["left_knee"] - m.joints["left_hip"] for m in per])[lying]
    assert np.abs(thigh[:, 2] / np.linalg.norm(thigh, axis=1)).max() < 0.8  # knees drawn up to 140°: |cos| 0.77
    front = np.concatenate([m.orientations["left_thigh"][:, :, 0] for m in per])[lying]
    assert (front[:, 2] > 0.5).any() and (front[:, 2] < -0.5).any()


def test_resample_and_time_warp(walk):
    r = resample(walk, 4 * walk.rate_hz)
    assert r.rate_hz == 4 * walk.rate_hz and r.duration_s == pytest.approx(walk.duration_s, abs=1 / 120)
    np.testing.assert_allclose(
        r.joints["left_wrist"][::4], walk.joints["left_wrist"][: len(r.joints["left_wrist"][::4])], atol=1e-12
    )
    smooth = lowpass(walk, 6.0)
    assert np.abs(smooth.joints["pelvis"] - walk.joints["pelvis"]).max() < 0.01
    assert np.allclose(np.linalg.det(smooth.orientations["left_forearm"]), 1)
    acc = np.diff(walk.joints["left_wrist"], 2, axis=0)
    assert np.abs(np.diff(smooth.joints["left_wrist"], 2, axis=0)).max() < 0.5 * np.abs(acc).max()
    fast = time_warp(walk, 2.0)
    assert fast.rate_hz == walk.rate_hz and fast.n_frames == 20
    np.testing.assert_allclose(fast.joints["pelvis"][5], walk.joints["pelvis"][10], atol=1e-12)


def test_ground_truth_is_shoulder_origin_heading_frame_and_heading_invariant(proc, wearer):
    traj = device_trajectories(proc, wearer)
    j = proc.joints
    _, R = body_frame(proc)
    assert np.all(traj.joints_b[:, 0] == 0)
    np.testing.assert_allclose(
        traj.joints_b[:, 2], np.einsum("tji,tj->ti", R, j["left_wrist"] - j["left_shoulder"]), atol=1e-12
    )
    np.testing.assert_allclose(np.linalg.norm(traj.joints_b[:, 1], axis=1), wearer.upper_arm, rtol=1e-9)
    turned = device_trajectories(rotate_heading(proc, 1.1), wearer)
    np.testing.assert_allclose(turned.joints_b, traj.joints_b, atol=1e-9)
    np.testing.assert_allclose(turned.line_of_sight, traj.line_of_sight, atol=1e-9)
    assert _angle_deg(turned.R_phone, traj.R_phone).max() == pytest.approx(np.degrees(1.1), abs=1e-6)


def _standing(n: int, knee_pitch_deg: np.ndarray, yaw: float = 0.3) -> Motion:
    """A still body whose left thigh swings forward (knee lifted) by ``knee_pitch_deg`` (n,)."""
    R = Rotation.from_euler("z", yaw).as_matrix()
    pose = {
        "pelvis": [0, 0, 0.95],
        "left_hip": [0, 0.09, 0.95],
        "right_hip": [0, -0.09, 0.95],
        "left_shoulder": [0, 0.18, 1.45],
        "right_shoulder": [0, -0.18, 1.45],
        "left_elbow": [0.05, 0.2, 1.17],
        "left_wrist": [0.3, 0.22, 1.1],
        "neck": [0, 0, 1.5],
    }
    joints = {k: np.tile(R @ np.array(v, float), (n, 1)) for k, v in pose.items()}
    a = np.radians(knee_pitch_deg)
    joints["left_knee"] = joints["left_hip"] + 0.42 * np.stack([np.sin(a), np.zeros(n), -np.cos(a)], -1) @ R.T
    return Motion(joints=joints, rate_hz=FS, name="knee lift")


def test_phone_follows_the_thigh_when_the_knee_is_lifted(wearer):
    pitch = np.linspace(0, 90, 200)
    traj = device_trajectories(_standing(200, pitch), wearer)
    turn = _angle_deg(traj.R_phone[0], traj.R_phone)
    np.testing.assert_allclose(turn, pitch, atol=1e-6)
    axis = Rotation.from_matrix(traj.R_phone[-1] @ traj.R_phone[0].T).as_rotvec()
    np.testing.assert_allclose(axis / np.linalg.norm(axis), traj.R_body[0][:, 1] * -1, atol=1e-9)  # about the hip axis
    rise = traj.phone_w[-1, 2] - traj.phone_w[0, 2]
    assert 0.15 < rise < 0.3  # the pocket comes up and forward with the thigh


def test_deepmimic_recording_processes_and_keeps_the_retargeted_joints(walk, wearer):
    rec = simulate_motion(walk, seed=3, wearer=wearer)
    pr = process_recording(rec)
    assert len(pr.t) > 20 and pr.usable.mean() > 0.9
    assert set(np.unique(rec.family)) == {0, 2}
    start = 8.0
    fitted = retarget(walk, wearer.arm_span, wearer.upper_arm, wearer.forearm)
    idx = np.round(rec.phone_t * FS).astype(int)
    sel = (idx / FS > start + 0.3) & (idx / FS < start + walk.duration_s)
    want = body_joints(sample(fitted, clip_time(idx[sel] / FS - start)))
    np.testing.assert_allclose(rec.gt_joints_m[sel], want, atol=2e-3)
    # the T-pose phase: the arm straight out to the left, at shoulder height
    tp = (rec.phone_t > TPOSE_PHASE[0]) & (rec.phone_t < TPOSE_PHASE[1])
    wrist = rec.gt_joints_m[tp, 2]
    np.testing.assert_allclose(wrist, np.tile([0, wearer.upper_arm + wearer.forearm, 0], (tp.sum(), 1)), atol=1e-4)


BVH_CHAIN = """HIERARCHY
ROOT Hips
{
  OFFSET 0 0 0
  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
  JOINT A
  {
    OFFSET 0 10 0
    CHANNELS 3 Zrotation Xrotation Yrotation
    JOINT B
    {
      OFFSET 0 0 10
      CHANNELS 3 Zrotation Xrotation Yrotation
      End Site
      {
        OFFSET 0 0 5
      }
    }
  }
}
MOTION
Frames: 3
Frame Time: 0.04
0 0 0 0 0 0 0 0 0 0 0 0
1 2 3 90 0 0 0 90 0 0 0 0
0 0 0 0 0 0 30 45 0 0 0 0
"""


def test_bvh_forward_kinematics_on_a_hand_computed_chain(tmp_path):
    path = tmp_path / "chain.bvh"
    path.write_text(BVH_CHAIN)
    pos, _, dt = bvh_forward_kinematics(path)
    assert dt == 0.04
    np.testing.assert_allclose(pos["A"][0], [0, 10, 0], atol=1e-12)
    np.testing.assert_allclose(pos["B"][0], [0, 10, 10], atol=1e-12)
    # frame 1: root at (1,2,3) turned 90 deg about z: A = root + Rz90 (0,10,0) = (-9,2,3);
    # A turned 90 deg about its x: B = A + Rz90 Rx90 (0,0,10) = A + Rz90 (0,-10,0) = A + (10,0,0)
    np.testing.assert_allclose(pos["A"][1], [-9, 2, 3], atol=1e-12)
    np.testing.assert_allclose(pos["B"][1], [1, 2, 3], atol=1e-12)
    # frame 2: A's channels Z=30 then X=45 (intrinsic, file order): B = A + Rz30 Rx45 (0,0,10)
    c, s = np.cos(np.radians(30)), np.sin(np.radians(30))
    d = 10 * np.sqrt(0.5) * np.array([-s * -1, c * -1, 1.0])  # Rx45 (0,0,10) = (0,-7.07,7.07); then Rz30
    np.testing.assert_allclose(pos["B"][2], [0, 10, 0] + d, atol=1e-9)


def _bvh_body(frames: str, n: int) -> str:
    def joint(name, off, inner=""):
        leaf = inner or "End Site\n{\nOFFSET 0 -1 0\n}\n"
        return f"JOINT {name}\n{{\nOFFSET {off}\nCHANNELS 3 Zrotation Xrotation Yrotation\n{leaf}}}\n"

    arm = joint("LeftArm", "18 50 0", joint("LeftForeArm", "28 0 0", joint("LeftHand", "25 0 0")))
    legs = joint("LeftUpLeg", "9 0 0", joint("LeftLeg", "0 -42 0")) + joint("RightUpLeg", "-9 0 0")
    body = (
        f"ROOT Hips\n{{\nOFFSET 0 0 0\nCHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation\n"
        f"{legs}{arm}{joint('RightArm', '-18 50 0')}}}\n"
    )
    return f"HIERARCHY\n{body}MOTION\nFrames: {n}\nFrame Time: 0.0333333\n{frames}"


def test_read_bvh_units_axes_and_names(tmp_path):
    # 6 root channels + 3 for each of 7 joints = 27 values a frame
    rows = ["0 95 0 " + " ".join(["0"] * 21), "0 95 10 " + " ".join(["0"] * 21)]
    path = tmp_path / "body.bvh"
    path.write_text(_bvh_body("\n".join(rows) + "\n", 2))
    m = read_bvh(path)
    assert m.rate_hz == pytest.approx(30.0, rel=1e-5) and set(REQUIRED_JOINTS) <= set(m.joints)
    np.testing.assert_allclose(m.joints["pelvis"][0], [0, 0, 0.95])  # y up -> z up, cm -> m
    np.testing.assert_allclose(m.joints["left_shoulder"][0] - m.joints["pelvis"][0], [0, 0.18, 0.5])  # +x is the left
    np.testing.assert_allclose(m.joints["pelvis"][1] - m.joints["pelvis"][0], [0.1, 0, 0])  # +z is forward
    _, R = body_frame(m)
    np.testing.assert_allclose(R[0], np.eye(3), atol=1e-12)
    with pytest.raises(RecordingError, match="no joint 'Spine'"):
        read_bvh(path, joint_map={"pelvis": "Hips", "left_hip": "Spine"})
    with pytest.raises(RecordingError, match="units must be"):
        read_bvh(path, units="furlong")


def _npz_joints(n=30):
    m, _ = procedural_motion(np.random.default_rng(1), 2.0, Wearer.random(np.random.default_rng(2)))
    return {k: v[:n] for k, v in m.joints.items()}


def test_npz_motion_and_folder_loading(tmp_path):
    joints = _npz_joints()
    np.savez(tmp_path / "a.npz", rate_hz=np.array(200.0), **joints)
    cm_y = {k: (v @ np.array([[0.0, 0, 1], [1, 0, 0], [0, 1, 0]])) * 100 for k, v in joints.items()}  # ours -> y-up
    np.savez(tmp_path / "b.npz", rate_hz=np.array(200.0), up_axis=np.array("y"), units=np.array("cm"), **cm_y)
    (tmp_path / "chain.bvh").write_text(
        _bvh_body("0 95 0 " + " ".join(["0"] * 21) + "\n0 95 1 " + " ".join(["0"] * 21) + "\n", 2)
    )
    motions = load_motions(tmp_path)
    assert [m.name for m in motions] == ["a", "b", "chain"]
    np.testing.assert_allclose(motions[1].joints["left_wrist"], joints["left_wrist"], atol=1e-12)
    assert len(load_motions(tmp_path / "a.npz")) == 1
    (tmp_path / "empty").mkdir()
    with pytest.raises(RecordingError, match="empty: no .bvh or .npz motion files"):
        load_motions(tmp_path / "empty")
    with pytest.raises(RecordingError, match="none: not found"):
        load_motions(tmp_path / "none")


def test_npz_motion_refuses_bad_inputs(npz_with_changes, tmp_path, monkeypatch):
    good = {"rate_hz": np.array(100.0), **_npz_joints()}

    def write(**changes):

        return npz_with_changes(tmp_path / "bad.npz", good, **changes)

    cases = [
        ({"rate_hz": None}, "bad.npz: missing key 'rate_hz'"),
        ({"rate_hz": np.array(-5.0)}, "key 'rate_hz' must be a positive"),
        ({"left_wrist": None}, "bad.npz: missing key 'left_wrist'"),
        ({"left_elbow": np.full((30, 3), np.nan)}, "key 'left_elbow' has NaN/inf at frame 0"),
        ({"left_knee": good["left_knee"][:-2]}, "key 'left_knee' has 28 frames"),
        ({"neck": np.zeros((30, 2))}, "key 'neck' has shape"),
        ({"up_axis": np.array("x")}, "key 'up_axis' must be one of"),
        ({"units": np.array("ft")}, "key 'units' must be one of"),
    ]
    for change, message in cases:
        with pytest.raises(RecordingError, match=message):
            read_npz_motion(write(**change))
    np.savez(tmp_path / "obj.npz", rate_hz=np.array(100.0), pelvis=np.array([{"a": 1}], dtype=object))
    with pytest.raises(RecordingError, match="obj.npz: not a readable motion file"):
        read_npz_motion(tmp_path / "obj.npz")
    (tmp_path / "text.npz").write_text("hello")
    with pytest.raises(RecordingError, match="text.npz: not a readable motion file: not an .npz archive"):
        read_npz_motion(tmp_path / "text.npz")
    with pytest.raises(RecordingError, match="not a regular file"):
        read_npz_motion(tmp_path)
    monkeypatch.setattr("smartposer.training.simulator.mocap.MAX_NPZ_BYTES", 1000)
    with pytest.raises(RecordingError, match="declares .* bytes uncompressed"):
        read_npz_motion(write())


def test_coverage_histograms(proc, tmp_path):
    pitch = np.linspace(0, 90, 100)
    cov = coverage([_standing(100, pitch)])
    assert cov.frames == 100 and cov.arm_fraction.sum() == pytest.approx(1.0)
    assert cov.thigh_fraction[(cov.thigh_edges[:-1] >= 0) & (cov.thigh_edges[:-1] < 90)].sum() == pytest.approx(
        1.0, abs=0.02
    )
    elev = np.degrees(np.arccos(-(np.array([0.05, 0.02, -0.28]) / np.linalg.norm([0.05, 0.02, -0.28]))[2]))
    assert cov.arm_fraction[int(elev // 10)] == 1.0
    rec_cov = coverage([simulate_motion(_standing(400, np.zeros(400)), seed=1)])
    assert rec_cov.thigh_fraction is None and rec_cov.arm_fraction.sum() == pytest.approx(1.0)
    plot_coverage(cov, tmp_path / "cov.png")
    assert (tmp_path / "cov.png").stat().st_size > 1000


def test_extended_procedural_source_covers_postures_and_raised_arms(wearer):
    plain, _ = procedural_motion(np.random.default_rng(9), 90.0, wearer)
    wide, _ = procedural_motion(np.random.default_rng(9), 90.0, wearer, extended=True)
    np.testing.assert_allclose(wide.joints["left_wrist"][:1600], plain.joints["left_wrist"][:1600])  # same calibration
    c_plain, c_wide = coverage([plain]), coverage([wide])
    sitting = c_wide.thigh_edges[:-1] >= 60
    assert c_plain.thigh_fraction[sitting].sum() == 0 and c_wide.thigh_fraction[sitting].sum() > 0.05
    traj = device_trajectories(wide, wearer)
    thigh_up = wide.joints["left_hip"] - wide.joints["left_knee"]
    # the phone turns with the thigh: its rotation is the thigh frame (z along knee -> hip) times the pocket
    z = (traj.R_phone @ wearer.pocket.T)[:, :, 2]
    np.testing.assert_allclose(
        np.einsum("ti,ti->t", z, thigh_up / np.linalg.norm(thigh_up, axis=1, keepdims=True)), 1, atol=1e-9
    )


def test_chained_clips_make_a_long_smooth_session(walk, wearer):
    punch = read_deepmimic(next(p for p in deepmimic_clips() if p.stem == "humanoid3d_punch"))
    long = chain([walk, punch, walk, walk], blend_s=1.0)
    assert long.rate_hz == walk.rate_hz
    played = [d + min(0.5, d / 3) for d in (walk.duration_s, punch.duration_s)]  # eased in and out
    assert long.duration_s == pytest.approx(3 * played[0] + played[1] + 3 * 1.0, abs=0.15)
    # no jumps at the seams: the largest frame-to-frame second difference is the clips' own
    own = max(np.abs(np.diff(m.joints["left_wrist"], 2, axis=0)).max() for m in (walk, punch))
    assert np.abs(np.diff(long.joints["left_wrist"], 2, axis=0)).max() < 1.5 * own
    upper = np.linalg.norm(long.joints["left_elbow"] - long.joints["left_shoulder"], axis=1)
    assert np.ptp(upper) < 3e-3  # bones turned, not stretched, in the blends (spline resampling: ~1 mm)
    pr = process_recording(simulate_motion(long, seed=4, wearer=wearer))
    assert len(pr.t) > 2 * 125


def test_mocap_split_holds_test_clips_out_of_training_entirely():
    from smartposer.training.simulator import mocap_sets as ms

    train, test = ms.split(ms.clips())
    assert set(test) == set(ms.TEST_CLIPS) and not set(train) & set(test) and len(train) + len(test) == 15
    recs = ms.training_sessions(seeds=[6000], duration_s=20.0, train_clips=train)
    assert recs[0].gt_joints_m is not None and recs[0].wearer == "mocap-6000"
    held = ms.test_sessions(seeds=[7000], duration_s=15.0, test_clips={"walk": test["walk"]})
    assert [r.wearer for r in held] == ["walk-7000"]
    # validation by clip: the named training clips leave training; test clips and unknown names are refused
    rest, val = ms.split_validation(train, ("roll", "run"))
    assert set(val) == {"roll", "run"} and set(rest) == set(train) - {"roll", "run"}
    for bad in (("walk",), ("nope",), tuple(train)):
        with pytest.raises(UsageError):
            ms.split_validation(train, bad)


def test_ceiling_trains_on_the_held_out_clips_and_says_so(monkeypatch, repo):
    """The analysis-only ceiling (``tools/ceiling.py``, not installed) adds sessions of exactly the held-out
    test clips, on seeds no test wearer has, and its provenance note says it must not ship (simulators
    replaced by recorders)."""
    import importlib.util

    from smartposer.training import data

    spec = importlib.util.spec_from_file_location("tools_ceiling", repo / "tools" / "ceiling.py")
    assert spec is not None and spec.loader is not None
    ceiling = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(ceiling)
    from smartposer.training.simulator import mocap_sets as ms

    calls = []
    monkeypatch.setattr(data, "default_training_sets", lambda: (["default-train"], ["default-val"], "the default mix"))
    monkeypatch.setattr(ms, "clips", lambda: {name: name for name in ("roll", "run", *ms.TEST_CLIPS)})
    monkeypatch.setattr(
        ms,
        "training_sessions",
        lambda seeds, train_clips, transplant, twist: calls.append((seeds, train_clips, transplant)) or ["ceiling"],
    )
    train, val, note = ceiling.ceiling_training_sets()
    assert train == ["default-train", "ceiling"] and val == ["default-val"]
    ((seeds, clips_used, transplant),) = calls
    assert set(clips_used) == set(ms.TEST_CLIPS) and transplant == ms.TRANSPLANT
    assert not set(seeds) & (set(ms.MOCAP_TEST_SEEDS) | set(ms.MOCAP_TRAIN_SEEDS) | set(ms.MOCAP_VAL_SEEDS))
    assert note.startswith("ANALYSIS ONLY, NEVER SHIP") and note.endswith("the default mix")


def test_simulate_motion_cli_writes_recordings_from_a_motion_file(tmp_path, cli):
    m = _standing(60, np.zeros(60))
    np.savez(tmp_path / "stand.npz", rate_hz=np.array(m.rate_hz), **m.joints)
    args = ("simulate", "--motion", str(tmp_path / "stand.npz"), "--wearers", "1", "--out", str(tmp_path / "recs"))
    res = cli(*args)
    assert res.returncode == 0, res.stderr[-2000:]
    from smartposer.runtime_ref.recording import load_recording

    (path,) = sorted((tmp_path / "recs").glob("*.npz"))
    rec = load_recording(path)
    assert rec.gt_joints_m is not None and rec.phone_t[-1] > 30
    again = cli(*args)
    assert again.returncode == 2 and "--force" in again.stderr


def test_reading_deepmimic_prints_nothing_of_pybullets_own():
    """pybullet's C++ importer prints its build time and ~60 URDF warnings per load; a user's train or
    evaluate output shows our lines only (stdout to a pipe: C stdio buffers it, the hard case)."""
    import subprocess
    import sys

    code = (
        "from smartposer.training.simulator.mocap import deepmimic_clips, read_deepmimic\n"
        "m = read_deepmimic(next(p for p in deepmimic_clips() if p.stem == 'humanoid3d_walk'))\n"
        "print('read', m.name, m.n_frames > 0)\n"
    )
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr[-2000:]
    assert res.stdout == "read walk True\n" and res.stderr == "", (res.stdout[:500], res.stderr[:500])


def test_clip_postures_reads_thigh_angle_thigh_heading_and_torso_pitch():
    from smartposer.validation.coverage import clip_posture_table, clip_postures

    m = _standing(50, np.full(50, 30.0), yaw=0.3)
    turned = Rotation.from_euler("z", 0.3 + np.radians(40)).as_matrix()  # the thigh's frame turned 40° off the pelvis
    m = m.replace(orientations={"left_thigh": np.tile(turned, (50, 1, 1))})
    c = clip_postures(m)
    assert c["thigh_from_hanging_deg"] == pytest.approx(30.0, abs=1e-6)
    assert c["thigh_heading_off_pelvis_median_deg"] == pytest.approx(40.0, abs=1e-6)
    assert c["torso_pitch_deg"] == pytest.approx(0.0, abs=1e-6)
    assert c["torso_twist_median_deg"] == pytest.approx(0.0, abs=1e-6)
    # the shoulders turned 25° about the vertical through the pelvis, the hips not: the spine's twist
    T = Rotation.from_euler("z", np.radians(25)).as_matrix()
    p0 = m.joints["pelvis"]
    twisted = m.replace(
        joints={**m.joints, **{k: (m.joints[k] - p0) @ T.T + p0 for k in ("left_shoulder", "right_shoulder")}}
    )
    assert clip_postures(twisted)["torso_twist_median_deg"] == pytest.approx(25.0, abs=1e-6)
    table = clip_posture_table({"a": m, "b": m}, held_out=("b",))
    assert table.splitlines()[1].startswith("b (held out)") and len(table.splitlines()) == 3


@pytest.mark.parametrize("rate", [1e9, 1e5, 1e-8, 0.5])
def test_a_motion_rate_outside_mocaps_is_refused(tmp_path, cli, rate):
    """Issue 43: a 3 kB motion file at 1e9 Hz needed 7.45 GiB, at 1e5 Hz `simulate` ran for minutes, a take
    at 1e-8 Hz needed 18.6 GiB: rate_hz (and BVH Frame Time) is bounded before any resampling."""
    np.savez(tmp_path / "m.npz", rate_hz=np.array(rate), **_npz_joints())
    with pytest.raises(RecordingError, match="rate_hz must be"):
        read_npz_motion(tmp_path / "m.npz")
    (tmp_path / "m.bvh").write_text(
        _bvh_body("0 95 0 " + " ".join(["0"] * 21) + "\n0 95 1 " + " ".join(["0"] * 21) + "\n", 2).replace(
            "Frame Time: 0.0333333", f"Frame Time: {1 / rate!r}"
        )
    )
    with pytest.raises(RecordingError, match="Frame Time"):
        read_bvh(tmp_path / "m.bvh")
    res = cli("simulate", "--motion", str(tmp_path / "m.npz"), "--wearers", "1", "--out", str(tmp_path / "o"))
    assert res.returncode == 3 and len(res.stderr.strip().splitlines()) == 1 and "rate_hz" in res.stderr


def test_a_motion_longer_than_two_hours_is_refused():
    def still(n):
        return {k: np.repeat(v[:1], n, axis=0) for k, v in _npz_joints(1).items()}

    with pytest.raises(InputError, match="at most 7200 s"):
        Motion(joints=still(7300), rate_hz=1.0)
    assert Motion(joints=still(7000), rate_hz=1.0).duration_s == 6999
