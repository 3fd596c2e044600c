"""The shipped default checkpoint: it loads, it was trained, and its accuracy on a small fixed simulated set
stays within a stated bound (so a regression in features, calibration or the runtime is caught)."""

from __future__ import annotations

import numpy as np
import pytest

from smartposer.export.checkpoint import (
    DEFAULT_CHECKPOINT,
    IMU_ONLY_CHECKPOINT,
    load_checkpoint,
    load_runtime,
    to_bundle,
)
from smartposer.runtime_ref import SmartPoserRuntime
from smartposer.training.data import processed, simulated
from smartposer.validation.accuracy import constant_pose_baseline, evaluate

pytestmark = [pytest.mark.slow]

# Two held-out simulated wearers (test seeds, never trained on), 60 s each, run through the checkpoint's
# torch model (`export.torch_runtime`, what `smartposer evaluate` uses; runtime_ref agrees to 1e-7 arm
# spans and is the runtime of the motion-capture test below). Measured with the shipped checkpoints on
# this machine (the default recipe at --seed-offset 1, 2026-12-22): elbow+wrist median 7.08 cm full, 10.31 cm
# IMU-only, UWB raw 18.6 -> corrected 5.4 cm. The bounds sit about 15 % above, so the platform's float rounding
# passes and a real regression fails. (Wearer 3001 is this pair's worst of the eight test wearers, whose median is
# 5.84 cm: these two sit above it.)
SEEDS = (3000, 3001)
BOUND_ELBOW_WRIST_MEDIAN_CM = 8.1
BOUND_CORRECTED_UWB_CM = 6.2
# Held-out motion capture (clips never trained on, with simulated sensors): one wearer each of walk and
# punch, 25 s. Measured: elbow+wrist median 9.15 cm (runtime_ref, numpy; seed 0's pair 9.15 too). The earlier pair
# measured 7.15 cm: the real-motion pairs are worse on the DeepMimic development clips (the model card's Limitations).
BOUND_MOCAP_ELBOW_WRIST_MEDIAN_CM = 10.5


@pytest.fixture(scope="module")
def recs():
    return processed(simulated(SEEDS, 60.0))


def test_shipped_checkpoints_load_and_are_trained():
    for path in (DEFAULT_CHECKPOINT, IMU_ONLY_CHECKPOINT):
        ck = load_checkpoint(path)
        assert ck.kind == "smartposer" and ck.meta["trained"] == "yes", path
        # trained, or the mean of trained checkpoints (``smartposer average``, each input's command recorded)
        assert "smartposer train" in ck.meta["command"] or (
            ck.meta["command"].startswith("smartposer average") and ck.meta["averaged"].count("smartposer train") >= 2
        )
        assert path.stat().st_size < 300_000
    assert load_checkpoint(IMU_ONLY_CHECKPOINT).meta["imu_only"] is True


def test_shipped_checkpoints_are_the_recipes_output(repo):
    """Both shipped checkpoints come from one run of the committed recipe: the same file (sha256), command and
    commit; editing the recipe without remaking the checkpoints fails here."""
    from smartposer.training.recipe import parse_recipe

    sha = parse_recipe(repo / "training" / "recipes" / "default.toml").sha256
    metas = [load_checkpoint(p).meta for p in (DEFAULT_CHECKPOINT, IMU_ONLY_CHECKPOINT)]
    for meta in metas:
        assert meta["recipe"] == "training/recipes/default.toml" and meta["recipe_sha256"] == sha
        assert meta["quick"] is False and meta["command"].startswith("smartposer train --recipe")
        assert "+dirty" not in meta["git_commit"] and len(meta["git_commit"]) == 40
    assert metas[0]["git_commit"] == metas[1]["git_commit"] and metas[0]["command"] == metas[1]["command"]


def test_shipped_checkpoint_accuracy_within_bound(recs):
    full = evaluate(load_runtime(DEFAULT_CHECKPOINT, backend="torch"), recs, "full").summary()["all"]
    imu = evaluate(load_runtime(IMU_ONLY_CHECKPOINT, backend="torch"), recs, "imu", imu_only=True).summary()["all"]
    print(
        f"elbow+wrist median: full {full['elbow+wrist median']:.2f} cm, IMU-only {imu['elbow+wrist median']:.2f} cm; "
        f"UWB raw {full['uwb raw mean']:.1f} -> corrected {full['uwb corrected mean']:.1f} cm"
    )
    assert full["elbow+wrist median"] <= BOUND_ELBOW_WRIST_MEDIAN_CM
    assert full["uwb corrected mean"] <= BOUND_CORRECTED_UWB_CM
    assert full["uwb corrected mean"] < 0.5 * full["uwb raw mean"], "the corrector must clearly beat raw UWB"
    # UWB helps each joint, by the mean (the paper's ratio of means)
    assert full["elbow mean"] < 0.95 * imu["elbow mean"] and full["wrist mean"] < 0.95 * imu["wrist mean"], (
        "UWB must help"
    )
    assert np.isfinite(full["shoulder median"]) and full["shoulder median"] < 1.0


def test_shipped_checkpoint_on_held_out_motion_capture():
    """Motion capture with simulated sensors, clips held out of training: well below a constant pose."""
    from smartposer.training.simulator import mocap_sets as ms

    _, test = ms.split(ms.clips())
    recs = processed(
        ms.test_sessions(seeds=[7000], duration_s=25.0, test_clips={k: test[k] for k in ("walk", "punch")})
    )
    ev = evaluate(SmartPoserRuntime(to_bundle(load_checkpoint(DEFAULT_CHECKPOINT))), recs, "full")
    got = ev.summary()["all"]["elbow+wrist median"]
    const = constant_pose_baseline(ev, recs, train=processed(simulated([1000, 1001], 40.0)))
    print(f"held-out mocap (walk, punch): elbow+wrist median {got:.2f} cm; constant pose {const:.2f} cm")
    assert got <= BOUND_MOCAP_ELBOW_WRIST_MEDIAN_CM and got < 0.6 * const


def test_uwb_gain_is_a_ratio_of_means_binned_by_what_imu_alone_gets_wrong():
    """evaluate's "where UWB helps": 1 - mean(full) / mean(IMU only), overall and per bin (hand-made errors)."""
    from smartposer.validation.accuracy import Evaluation, WearerErrors, uwb_gain

    def ev(elbow_wrist_cm, corrected_cm):
        n = len(elbow_wrist_cm)
        joints = np.stack([np.zeros(n), elbow_wrist_cm, elbow_wrist_cm], 1)
        z = np.zeros(n)
        e = Evaluation("x")
        e.wearers.append(WearerErrors("w", joints, np.ones(n), z, np.asarray(corrected_cm, float), z, z, z, z))
        return e

    imu = ev(np.array([5.0, 5.0, 30.0, 30.0]), [1.0, 1.0, 1.0, 1.0])
    full = ev(np.array([5.0, 5.0, 15.0, 15.0]), [1.0, 1.0, 25.0, 25.0])
    g = uwb_gain(full, imu)
    assert g["all"]["gain"] == pytest.approx(1 - 40 / 70)
    assert g["by_imu_only_error_cm"]["0-10"] == {
        "share": 0.5,
        "full_mean_cm": 5.0,
        "imu_only_mean_cm": 5.0,
        "gain": 0.0,
    }
    assert g["by_imu_only_error_cm"]["20-inf"]["gain"] == pytest.approx(0.5)
    assert g["by_corrected_distance_error_cm"]["20-inf"]["share"] == 0.5
    with pytest.raises(ValueError, match="different frames"):
        uwb_gain(full, ev(np.array([1.0]), [1.0]))
