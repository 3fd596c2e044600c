"""The real-IMU check (training/real_imu.py): the two real recordings load with the units, rate and shape
their docstrings claim; the measures find what is in a stream; the comparison, its table, JSON and plot;
the CLI's error lines and exit codes; the coverage plot of the motion sources."""

from __future__ import annotations

import json
import sys

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from smartposer.cli import main
from smartposer.runtime_ref.errors import RecordingError
from smartposer.training.simulator.procedural import simulate_session
from smartposer.validation import real_imu
from smartposer.validation.real_imu import (
    BANDS_HZ,
    PERCENTILES,
    SOURCE_REAL,
    SOURCE_SIM,
    ImuSet,
    compare,
    load_thigh,
    load_watch,
    measure,
    plot_sensor_check,
    raw_acceleration_g,
    read_xsens_text,
    simulated_sets,
)

XSENS_HEAD = (
    "// Start Time: 0\n// Sample rate: {rate}Hz\n// Scenario: 5.9\n// Firmware Version: 2.5.1\n"
    "Counter\tAcc_X\tAcc_Y\tAcc_Z\tGyr_X\tGyr_Y\tGyr_Z\t\n"
)


def _xsens(path, acc, gyro, rate=100.0):
    rows = "".join(
        f"{k}\t" + "\t".join(f"{v:.6f}" for v in (*a, *w)) + "\t\n" for k, (a, w) in enumerate(zip(acc, gyro))
    )
    path.write_text(XSENS_HEAD.format(rate=rate) + rows)
    return path


@pytest.fixture(scope="module")
def thigh() -> ImuSet:
    return load_thigh()


@pytest.fixture(scope="module")
def watch() -> ImuSet:
    return load_watch(limit=4)


def test_watch_loader_is_g_with_gravity_at_25_hz(watch):
    from seglearn.datasets import load_watch as raw_loader

    raw = raw_loader()["X"][:4]
    assert (
        watch.placement == "wrist" and watch.source == SOURCE_REAL and watch.rate_hz == 25.0 and len(watch.acc_g) == 4
    )
    for a, x in zip(watch.acc_g, raw):
        assert (
            a.shape[1] == 3 and abs(len(a) - (len(x) / 2 - 25)) <= 2
        )  # 50 -> 25 Hz, half a second trimmed at each end
    med = np.median(np.linalg.norm(np.concatenate(watch.acc_g), axis=1))
    assert 0.95 < med < 1.15  # g, gravity included (m/s^2 would be ~9.8, user acceleration ~0.1)
    assert not np.concatenate(watch.still).any()  # the set has no still second (module docstring)


def test_thigh_loader_is_the_xsens_walk_in_g(thigh):
    assert real_imu.thigh_file().name == "walking_xsens_upperLeg.txt"
    assert thigh.placement == "thigh" and thigh.rate_hz == 25.0 and len(thigh.acc_g) == 1
    a, still = thigh.acc_g[0], thigh.still[0]
    assert (
        a.shape == (len(still), 3) and 27 * 25 < len(a) < 29 * 25
    )  # 3511 samples at 120 Hz = 29.3 s, less 1 s of edges
    assert still[:25].all() and not still[4 * 25 :].any()  # standing for its first 2.5 s, then walking
    assert np.linalg.norm(a[still], axis=1).mean() == pytest.approx(1.0, abs=0.01)  # gravity alone while standing


def test_xsens_reader_units_and_bad_files(tmp_path):
    rng = np.random.default_rng(0)
    acc_g = np.array([0.0, 0.0, 1.0]) + rng.normal(0, 0.01, (500, 3))
    gyro = rng.normal(0, 0.01, (500, 3))
    rate, a1, w1 = read_xsens_text(_xsens(tmp_path / "ms2.txt", acc_g * 9.80665, gyro))
    _, a2, _ = read_xsens_text(_xsens(tmp_path / "g.txt", acc_g, gyro))
    assert (
        rate == 100.0
        and a1.shape == (500, 3)
        and np.allclose(a1, acc_g, atol=1e-6)
        and np.allclose(a2, acc_g, atol=1e-6)
    )
    with pytest.raises(RecordingError, match="neither"):
        read_xsens_text(_xsens(tmp_path / "cm.txt", acc_g * 980.665, gyro))
    with pytest.raises(RecordingError, match="no such file"):
        read_xsens_text(tmp_path / "missing.txt")
    (tmp_path / "bin.txt").write_bytes(b"\xff\xfe\x00garbage")
    with pytest.raises(RecordingError, match="not an Xsens text export"):
        read_xsens_text(tmp_path / "bin.txt")
    (tmp_path / "norate.txt").write_text((tmp_path / "g.txt").read_text().replace("Sample rate", "Rate"))
    with pytest.raises(RecordingError, match="Sample rate"):
        read_xsens_text(tmp_path / "norate.txt")
    with pytest.raises(RecordingError, match="at least 4 s"):
        read_xsens_text(_xsens(tmp_path / "short.txt", acc_g[:300], gyro[:300]))
    (tmp_path / "link.txt").symlink_to(tmp_path / "g.txt")
    with pytest.raises(RecordingError, match="symbolic link"):
        read_xsens_text(tmp_path / "link.txt")


def test_gravity_is_added_back_through_the_attitude():
    t = np.arange(50) / 25.0
    tilt = Rotation.from_euler("x", 90, degrees=True)  # device y axis pointing up
    quat = np.repeat(tilt.as_quat()[None], 50, 0)
    user = np.zeros((50, 3))
    user[:, 2] = 0.5
    _, raw, u = raw_acceleration_g(t, quat, user, 25.0)
    np.testing.assert_allclose(raw, np.broadcast_to([0.0, 1.0, 0.5], raw.shape), atol=1e-12)
    np.testing.assert_allclose(u, user[: len(u)])


def test_simulated_sets_are_simulate_session_and_mark_walking():
    rec, walking = real_imu._simulate(905, 30.0, False)
    ref = simulate_session(905, 30.0)
    np.testing.assert_array_equal(rec.phone_acc_g, ref.phone_acc_g)
    np.testing.assert_array_equal(rec.watch_quat, ref.watch_quat)
    assert walking.shape == rec.phone_t.shape and not walking[rec.phone_t < 8.0].any()
    wrist, thigh, walk = simulated_sets([905], 30.0)
    assert wrist.source == SOURCE_SIM and walk.subset == "walking" and wrist.rate_hz == 25.0
    assert walk.use[0].sum() < thigh.use[0].sum() and walk.use[0].sum() == pytest.approx(
        walking[rec.phone_t >= 8.0].sum(), abs=5
    )
    # on the table the raw stream is gravity plus bias and noise
    assert np.linalg.norm(thigh.acc_g[0][thigh.still[0]], axis=1).mean() == pytest.approx(1.0, abs=0.1)


def _synthetic(acc, still=None, rate=25.0) -> ImuSet:
    still = np.zeros(len(acc), bool) if still is None else still
    return ImuSet("wrist", SOURCE_SIM, "synthetic", rate, [acc], [~still], [still], [acc])


def test_measure_finds_the_band_and_the_noise_floor():
    rng = np.random.default_rng(1)
    t = np.arange(2500) / 25.0
    acc = np.zeros((2500, 3))
    acc[:, 2] = 1.0 + 0.2 * np.sin(2 * np.pi * 8.0 * t)  # an 8 Hz oscillation along gravity
    fig = measure(_synthetic(acc))
    bands = list(fig.band_rms_mg.values())
    assert bands[3] == pytest.approx(200 / np.sqrt(2), rel=0.05) and max(bands[:3]) < 5  # all of it in 6-12 Hz
    assert fig.percentiles_g["p50"] == pytest.approx(1.0, abs=0.02) and fig.percentiles_g["p99"] == pytest.approx(
        1.2, abs=0.01
    )
    assert sum(fig.hist_fraction) == pytest.approx(1.0)
    noisy = np.array([0.0, 0.0, 1.0]) + rng.normal(0, 0.004, (2500, 3))
    still = np.zeros(2500, bool)
    still[:500] = True
    fig = measure(_synthetic(noisy, still))
    assert fig.noise_floor_mg == pytest.approx(4.0, rel=0.1) and fig.still_s == 20
    assert measure(_synthetic(noisy)).noise_floor_mg is None


def test_comparison_table_json_and_plot(tmp_path, watch, thigh):
    check = compare([watch, thigh], list(simulated_sets([905], 30.0)))
    assert [r.source for r in check.rows] == [SOURCE_REAL] * 2 + [SOURCE_SIM] * 3
    data = json.loads(json.dumps(check.to_json()))
    row = data["rows"][1]
    assert list(row["percentiles_g"]) == [f"p{p}" for p in PERCENTILES]
    assert list(row["band_rms_mg"]) == [f"{lo:g}-{hi:g} Hz" for lo, hi in BANDS_HZ]
    assert (
        row["placement"] == "thigh"
        and 1.0 < row["noise_floor_mg"] < 5.0
        and row["origin"].startswith("scikit-kinematics")
    )
    table = check.table()
    assert "p95" in table and "6-12 Hz" in table and "real sensors" in table and "procedural simulation" in table
    path = plot_sensor_check(check, tmp_path / "s.png")
    assert path.stat().st_size > 20_000
    with pytest.raises(ValueError, match="different rates"):
        compare([watch], [load_thigh(target_hz=50.0)])


def test_check_sensors_cli_errors(tmp_path, capsys, monkeypatch):
    assert main(["check-sensors", "--thigh", str(tmp_path / "none.txt"), "--out", str(tmp_path / "o")]) == 3
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error:") and "none.txt: no such file" in err[0]
    assert not (tmp_path / "o").exists()  # nothing made for a failed input
    (tmp_path / "bad.txt").write_text("Counter\tAcc_X\n1\t2\n")
    assert main(["check-sensors", "--thigh", str(tmp_path / "bad.txt"), "--out", str(tmp_path / "o")]) == 3
    assert "Sample rate" in capsys.readouterr().err
    monkeypatch.setitem(sys.modules, "seglearn.datasets", None)
    assert main(["check-sensors", "--out", str(tmp_path / "o")]) == 5
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "smartposer-deploy[realdata]" in err[0]
    assert main(["check-sensors", "--wearers", "0", "--out", str(tmp_path / "o")]) == 2


def test_coverage_cli_writes_the_plot(tmp_path, capsys):
    assert main(["coverage", "--out", str(tmp_path / "c"), "--wearers", "1", "--seconds", "30", "--no-mocap"]) == 0
    out = capsys.readouterr().out
    assert (tmp_path / "c" / "coverage.png").stat().st_size > 10_000
    assert "== procedural simulation\n" in out and "== procedural simulation, extended" in out and "thigh pitch" in out


def test_coverage_sources_include_mocap():
    from smartposer.validation.coverage import SOURCE_MOCAP, source_coverage

    covs = source_coverage(wearers=1, seconds=20.0)
    assert list(covs)[-1] == SOURCE_MOCAP and covs[SOURCE_MOCAP].thigh_fraction is not None
    assert covs[SOURCE_MOCAP].frames > 500


def test_noise_model_matches_the_real_sensors(thigh):
    """The sensor stage's noise as measured against the real thigh walk (training/sensors.py's figures):
    the still floor within 2x of the Xsens's, and the walking 6-12 Hz band within 2x (it was 9x short)."""
    from smartposer.training.simulator.sensors import ACC_NOISE_G, VIBRATION

    check = compare([thigh], [simulated_sets([900, 901], 120.0)[2]])
    real, sim = check.rows
    assert real.noise_floor_mg / 2 < sim.noise_floor_mg < 2 * real.noise_floor_mg
    band = "6-12 Hz"
    assert real.band_rms_mg[band] / 2 < sim.band_rms_mg[band] < 2 * real.band_rms_mg[band], (
        sim.band_rms_mg,
        real.band_rms_mg,
    )
    assert ACC_NOISE_G < 0.005 and set(VIBRATION) == {"phone", "watch"}
