"""Issue 27, the training commands: numbers bounded before any work, outputs of fixed names never written through
a link or over someone else's file, `simulate --force` only over recordings, the disk's errors one line, the
interrupt's message true, the BVH reader bounded like the npz reader (and fuzzed), `average` strict."""

from __future__ import annotations

import errno
import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from smartposer.runtime_ref.errors import RecordingError, UsageError


def _main(*args: str) -> int:
    from smartposer.cli import main

    return main(list(args))


@pytest.mark.parametrize(
    "args",
    [
        ("simulate", "--seconds", "inf"),
        ("simulate", "--seconds", "1e9"),
        ("simulate", "--seconds", "nan"),
        ("simulate", "--seed", "-5"),
        ("simulate", "--wearers", "100000000"),
        ("simulate", "--wearers", "0"),
        ("coverage", "--seconds", "inf"),
        ("coverage", "--wearers", "100000000"),
        ("check-sensors", "--seconds", "inf"),
        ("check-sensors", "--seconds", "11"),
        ("average", "a.pt", "b.pt", "--out", "c.pt", "--threads", "0"),
    ],
)
def test_numeric_options_are_bounded_with_a_usage_error(tmp_path, capsys, forbid, args):
    forbid(
        "smartposer.training.data.write_simulated",
        "smartposer.training.data.write_from_motions",
        "smartposer.validation.coverage.source_coverage",
        "smartposer.validation.real_imu.run_sensor_check",
        "smartposer.training.averaging.run_average",
    )
    out = ["--out", str(tmp_path / "o")] if args[0] != "average" else []
    assert _main(*args, *out) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and args[1 if args[0] != "average" else -2] in err, err
    assert not (tmp_path / "o").exists()


def test_simulate_force_replaces_only_recordings(tmp_path, capsys):
    """`simulate --force` replaced files that were not recordings."""
    out = tmp_path / "sim"
    out.mkdir()
    (out / "wearer_00000.npz").write_text("my thesis, saved with the wrong name")
    assert _main("simulate", "--out", str(out), "--wearers", "1", "--seconds", "11", "--force") == 2
    assert "not a recording" in capsys.readouterr().err
    assert (out / "wearer_00000.npz").read_text().startswith("my thesis")


@pytest.mark.parametrize("err", [errno.ENOSPC, errno.EROFS])
def test_simulate_on_a_full_or_read_only_disk_is_one_line_exit_2(tmp_path, capsys, monkeypatch, err):
    def refuse(src, dst):
        raise OSError(err, os.strerror(err), str(dst))

    monkeypatch.setattr("smartposer.runtime_ref.files._rename_noreplace", refuse)
    monkeypatch.setattr(os, "replace", refuse)
    assert _main("simulate", "--out", str(tmp_path / "sim"), "--wearers", "1", "--seconds", "11") == 2
    line = capsys.readouterr().err.strip()
    assert len(line.splitlines()) == 1 and "wearer_00000.npz" in line and os.strerror(err) in line
    assert not list((tmp_path / "sim").glob(".tmp-*"))


def _simulate_until_first(tmp_path: Path) -> tuple[subprocess.Popen, Path]:
    out = tmp_path / "sim"
    proc = subprocess.Popen(
        [sys.executable, "-m", "smartposer.cli", "simulate", "--out", str(out), "--wearers", "20", "--seconds", "300"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    line = proc.stdout.readline()
    assert "[1/20]" in line, line + proc.stderr.read()  # 20 files: the signal lands long before the last
    return proc, out


def test_sigint_after_the_first_file_does_not_say_nothing_was_written(tmp_path):
    """SIGINT during the second file said "nothing was written" after writing the first."""
    proc, out = _simulate_until_first(tmp_path)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130 and "nothing was written" not in err and "wearer_00000.npz" in err, err
    assert (out / "wearer_00000.npz").exists() and not list(out.glob(".tmp-*"))


def test_sigterm_during_simulate_leaves_no_temporary_files(tmp_path):
    proc, out = _simulate_until_first(tmp_path)
    proc.terminate()
    proc.communicate(timeout=60)
    assert not list(out.glob(".tmp-*"))


# -- BVH ----------------------------------------------------------------------------------------------------
BVH = """HIERARCHY
ROOT Hips
{
  OFFSET 0 0 0
  CHANNELS 3 Xposition Yposition Zposition
  End Site
  {
    OFFSET 0 1 0
  }
}
MOTION
Frames: 2
Frame Time: 0.04
0 0 0
0 0 1
"""


def _deep_bvh(depth: int) -> str:
    lines = ["HIERARCHY", "ROOT j0", "{", "OFFSET 0 0 0", "CHANNELS 3 Xrotation Yrotation Zrotation"]
    for k in range(1, depth):
        lines += [f"JOINT j{k}", "{", "OFFSET 0 1 0", "CHANNELS 3 Xrotation Yrotation Zrotation"]
    lines += ["}"] * depth
    lines += ["MOTION", "Frames: 2", "Frame Time: 0.04", " ".join(["0"] * 3 * depth), " ".join(["0"] * 3 * depth)]
    return "\n".join(lines) + "\n"


def test_bvh_reader_refuses_fifos_devices_and_deep_hierarchies(tmp_path, cli):
    """A FIFO hung, a symlink to /dev/zero exhausted memory, a 3000-deep hierarchy overflowed the stack."""
    from smartposer.training.simulator.mocap import bvh_forward_kinematics, load_motions

    fifo = tmp_path / "fifo.bvh"
    os.mkfifo(fifo)
    zero = tmp_path / "zero.bvh"
    zero.symlink_to("/dev/zero")
    deep = tmp_path / "deep.bvh"
    deep.write_text(_deep_bvh(3000))
    for path, match in ((fifo, "not a regular file"), (zero, "symbolic link"), (deep, "deeper than 64 levels")):
        with pytest.raises(RecordingError, match=match):
            load_motions(path)
    res = cli("simulate", "--motion", str(fifo), "--out", str(tmp_path / "o"), "--wearers", "1", timeout=60)
    assert res.returncode == 3 and "not a regular file" in res.stderr and "Traceback" not in res.stderr
    (tmp_path / "ok.bvh").write_text(BVH)
    pos, _, dt = bvh_forward_kinematics(tmp_path / "ok.bvh")
    assert dt == 0.04 and pos["Hips"].shape == (2, 3)


def test_bvh_size_is_capped_before_reading(tmp_path, monkeypatch):
    from smartposer.training.simulator import mocap

    monkeypatch.setattr(mocap, "MAX_BVH_BYTES", 64)
    (tmp_path / "big.bvh").write_text(BVH)
    with pytest.raises(RecordingError, match="at most 64"):
        mocap.bvh_forward_kinematics(tmp_path / "big.bvh")


@settings(
    max_examples=80, deadline=None, suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture]
)
@given(data=st.data())
def test_fuzzed_bvh_files_parse_or_raise_recording_errors(tmp_path, data):
    from smartposer.training.simulator.mocap import bvh_forward_kinematics

    lines = BVH.splitlines()
    kind = data.draw(st.sampled_from(["drop", "replace", "insert", "garbage", "deep"]))
    if kind == "drop":
        del lines[data.draw(st.integers(0, len(lines) - 1))]
    elif kind == "replace":
        lines[data.draw(st.integers(0, len(lines) - 1))] = data.draw(st.text(max_size=20))
    elif kind == "insert":
        extra = [
            "{",
            "}",
            "JOINT x",
            "CHANNELS 9 Xrotation",
            "Frames: 99999999999",
            "nan nan nan",
            "1e999 0 0",
            "MOTION",
        ]
        lines.insert(data.draw(st.integers(0, len(lines))), data.draw(st.sampled_from(extra)))
    elif kind == "garbage":
        lines = [data.draw(st.text(max_size=40)) for _ in range(data.draw(st.integers(0, 8)))]
    else:
        lines = _deep_bvh(data.draw(st.integers(1, 200))).splitlines()
    path = tmp_path / "fuzz.bvh"
    path.write_text("\n".join(lines) + "\n", encoding="utf-8", errors="surrogatepass")
    try:
        bvh_forward_kinematics(path)
    except RecordingError:
        pass


# -- fixed-name outputs --------------------------------------------------------------------------------------
def test_coverage_and_check_sensors_refuse_links_at_their_fixed_names(tmp_path, capsys):
    """`coverage`, `check-sensors` wrote coverage.png / sensor_check.json through planted symlinks."""
    victim = tmp_path / "victim"
    victim.write_text("precious")
    for cmd, name in (("coverage", "coverage.png"), ("check-sensors", "sensor_check.json")):
        out = tmp_path / cmd
        out.mkdir()
        (out / name).symlink_to(victim)
        extra = ["--no-mocap"] if cmd == "coverage" else []
        assert _main(cmd, "--out", str(out), "--wearers", "1", "--seconds", "30", *extra) == 2
        assert "symbolic link" in capsys.readouterr().err
    assert victim.read_text() == "precious"


def test_coverage_replaces_its_own_plot_but_not_another_file(tmp_path, capsys):
    out = tmp_path / "cov"
    assert _main("coverage", "--out", str(out), "--wearers", "1", "--seconds", "15", "--no-mocap") == 0
    assert (out / "coverage.png").read_bytes().startswith(b"\x89PNG")
    # an earlier plot of ours is replaced
    assert _main("coverage", "--out", str(out), "--wearers", "1", "--seconds", "15", "--no-mocap") == 0
    (out / "coverage.png").write_text("my drawing")
    assert _main("coverage", "--out", str(out), "--wearers", "1", "--seconds", "15", "--no-mocap") == 2
    assert (out / "coverage.png").read_text() == "my drawing" and "not a plot" in capsys.readouterr().err


def test_evaluate_out_is_checked_before_evaluating(tmp_path, forbid):
    """`evaluate --out FILE` failed only after the whole evaluation."""
    from smartposer.validation.accuracy import run_evaluation

    forbid("smartposer.export.checkpoint.load_runtime", "smartposer.training.data.processed")
    file = tmp_path / "results.txt"
    file.write_text("x")
    with pytest.raises(UsageError, match="exists and is not a folder"):
        run_evaluation(out=file)
    folder = tmp_path / "ev"
    folder.mkdir()
    (folder / "error_cdf.png").symlink_to(file)
    with pytest.raises(UsageError, match="symbolic link"):
        run_evaluation(out=folder)
    assert file.read_text() == "x"


# -- average -------------------------------------------------------------------------------------------------
def _small(seed: int):
    import torch

    from smartposer.export.model import SmartPoser
    from smartposer.runtime_ref.config import ModelConfig

    torch.manual_seed(seed)
    return SmartPoser(ModelConfig(corrector_hidden=4, corrector_layers=1, pose_hidden=8)).eval()


def test_average_reads_imu_only_strictly_and_counts_the_same_weights_once(tmp_path):
    """`average` read `imu_only: "False"` as true; the same weights re-saved with one more meta key counted twice."""
    pytest.importorskip("torch")
    from smartposer.export.checkpoint import save_checkpoint
    from smartposer.runtime_ref.errors import CheckpointError
    from smartposer.training.averaging import run_average

    a = save_checkpoint(_small(0), tmp_path / "a.pt", meta={"imu_only": False})
    b = save_checkpoint(_small(1), tmp_path / "b.pt", meta={"imu_only": "False"})
    with pytest.raises(CheckpointError, match="'meta.imu_only' is 'False'"):
        run_average([a, b], tmp_path / "mean.pt")
    again = save_checkpoint(_small(0), tmp_path / "a_again.pt", meta={"imu_only": False, "note": "re-saved"})
    with pytest.raises(UsageError, match="the same weights as"):
        run_average([a, again], tmp_path / "mean.pt")
    assert not (tmp_path / "mean.pt").exists()


# -- issue 43 ------------------------------------------------------------------------------------------------
def test_coverage_checks_both_plots_before_writing_either(tmp_path, capsys, forbid):
    forbid("smartposer.validation.coverage.source_coverage")
    out = tmp_path / "cov"
    out.mkdir()
    (out / "arm_coverage.png").write_text("my drawing")
    assert _main("coverage", "--out", str(out), "--wearers", "1", "--seconds", "15", "--no-mocap") == 2
    assert "arm_coverage.png" in capsys.readouterr().err
    assert sorted(p.name for p in out.iterdir()) == ["arm_coverage.png"]


@pytest.mark.parametrize(
    "name, content",
    [
        ("recipe_run.json", '{"my": "own run notes"}'),
        ("smartposer_default.pt", "not a checkpoint"),
        ("smartposer_imu_only.pt", "not a checkpoint"),
    ],
)
@pytest.mark.parametrize("force", [False, True])
def test_train_recipe_refuses_a_foreign_output_before_training(tmp_path, capsys, forbid, name, content, force):
    """Issue 43: `train --recipe --out-dir D` overwrote any recipe_run.json in D without --force, and refused a
    foreign .pt only after training."""
    forbid("smartposer.training.recipe.prepare")  # run_recipe checks its outputs before it makes data
    out = tmp_path / "run"
    out.mkdir()
    (out / name).write_text(content)
    recipe = Path(__file__).resolve().parents[2] / "training" / "recipes" / "default.toml"
    args = ["train", "--recipe", str(recipe), "--quick", "--out-dir", str(out), *(["--force"] if force else [])]
    assert _main(*args) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and name in err, err
    assert (out / name).read_text() == content


def test_train_recipe_refuses_a_link_at_an_output_before_training(tmp_path, capsys, forbid):
    forbid("smartposer.training.recipe.prepare")  # run_recipe checks its outputs before it makes data
    out = tmp_path / "run"
    out.mkdir()
    victim = tmp_path / "victim.json"
    victim.write_text("precious")
    (out / "recipe_run.json").symlink_to(victim)
    recipe = Path(__file__).resolve().parents[2] / "training" / "recipes" / "default.toml"
    assert _main("train", "--recipe", str(recipe), "--quick", "--out-dir", str(out), "--force") == 2
    assert "symbolic link" in capsys.readouterr().err and victim.read_text() == "precious"


def test_recipe_run_json_of_ours_is_recognised():
    """The recogniser accepts what run_recipe writes (its summary's fields) and nothing else."""
    import json
    import tempfile

    from smartposer.training.recipe import is_run_summary as recipe_run_of_ours

    with tempfile.TemporaryDirectory() as d:
        p = Path(d) / "recipe_run.json"
        p.write_text(json.dumps({"recipe": "r.toml", "recipe_sha256": "ab", "git_commit": "c", "models": []}))
        recipe_run_of_ours(p)
        p.write_text(json.dumps({"recipe": "r.toml"}))
        with pytest.raises(ValueError):
            recipe_run_of_ours(p)


@pytest.mark.parametrize(
    "args",
    [
        ("train", "--seed", "-5"),
        ("train", "--split-seed", "-3"),
        ("train", "--seed", "100000000000000000000"),
        ("average", "a.pt", "b.pt", "--out", "c.pt", "--validate", "--seed", "-1"),
    ],
)
def test_train_and_average_seeds_are_bounded(tmp_path, capsys, forbid, args):
    forbid("smartposer.training.train.run_training", "smartposer.training.averaging.run_average")
    assert _main(*args) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and ("--seed" in err or "--split-seed" in err), err


def test_seed_1e20_is_a_usage_error(capsys):
    with pytest.raises(SystemExit) as exc:
        _main("train", "--seed", "1e20")
    assert exc.value.code == 2 and "--seed" in capsys.readouterr().err


@pytest.mark.parametrize(
    "args",
    [
        ("simulate", "--wearers", "2", "--seconds", "11"),
        ("coverage", "--wearers", "1", "--seconds", "15", "--no-mocap"),
    ],
)
def test_a_closed_stdout_is_no_traceback_and_the_output_is_complete(tmp_path, args):
    """Issue 43: `smartposer simulate ... | true` ended in a BrokenPipeError traceback, exit 70 (and `train` died
    between its checkpoint and recipe_run.json): the reader going away now only silences stdout."""
    out = tmp_path / "o"
    read, write = os.pipe()
    os.close(read)  # the reader has gone before the first line
    try:
        proc = subprocess.run(
            [sys.executable, "-m", "smartposer.cli", *args, "--out", str(out)],
            stdout=write,
            stderr=subprocess.PIPE,
            text=True,
            timeout=300,
        )
    finally:
        os.close(write)
    assert proc.returncode == 0 and "Traceback" not in proc.stderr and "BrokenPipe" not in proc.stderr, proc.stderr
    names = sorted(p.name for p in out.iterdir())
    assert names == (
        ["wearer_00000.npz", "wearer_00001.npz"] if args[0] == "simulate" else ["arm_coverage.png", "coverage.png"]
    )


def test_sigterm_ends_a_command_with_the_documented_130_and_a_true_line(tmp_path):
    """Issue 43: a SIGTERM outside a write ended the command with 143 (a kill it never saw), not 130."""
    proc, out = _simulate_until_first(tmp_path)
    proc.terminate()
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130 and "terminated (SIGTERM)" in err and "wearer_00000.npz" in err, err
    assert len(err.strip().splitlines()) == 1 and not list(out.glob(".tmp-*"))


LONG = "x" * 300  # one path component over the 255 bytes every file system takes


@pytest.mark.parametrize(
    "args",
    [
        ("verify", LONG),
        ("validate", LONG),
        ("bench", LONG),
        ("simulate", "--out", LONG, "--wearers", "1", "--seconds", "11"),
        ("simulate", "--out", "o", "--motion", LONG, "--wearers", "1", "--seconds", "11"),
        ("train", "--data", LONG, "--epochs", "1"),
        ("evaluate", "--out", LONG),
        ("coverage", "--out", LONG, "--no-mocap"),
        ("import", LONG, "--out", "o"),
        ("fixtures", LONG, "--no-coreml"),
        ("average", LONG, "b.pt", "--out", "c.pt"),
        ("train", "--recipe", LONG),
    ],
)
def test_a_path_component_over_255_bytes_is_one_line_exit_2(tmp_path, monkeypatch, capsys, args):
    """Issue 43: a path component over 255 bytes (ENAMETOOLONG) was a traceback, exit 70, in every command."""
    monkeypatch.chdir(tmp_path)
    assert _main(*args) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "Traceback" not in err and "too long" in err.lower(), err
    assert sorted(p.name for p in tmp_path.iterdir()) == []


def test_forked_workers_still_end_quietly_under_the_sigterm_handler():
    """The command's SIGTERM handler (an interrupt, exit 130) is inherited by forked workers (a Pool's, which
    terminate() ends by SIGTERM): a worker must still end as SIGTERM ends it, without a traceback."""
    code = (
        "import multiprocessing as mp, os, signal, time\n"
        "from smartposer.cli import _sigterm_interrupts\n"
        "def idle(ready):\n    ready.set()\n    time.sleep(60)\n"
        "if __name__ == '__main__':\n"
        "    _sigterm_interrupts()\n"
        "    ctx = mp.get_context('fork')\n"
        "    ready = ctx.Event()\n"
        "    p = ctx.Process(target=idle, args=(ready,))\n"
        "    p.start(); ready.wait(60); os.kill(p.pid, signal.SIGTERM); p.join(60)\n"
        "    print(p.exitcode)\n"
    )
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert res.returncode == 0 and res.stdout.strip() == str(-signal.SIGTERM), (res.stdout, res.stderr)
    assert "Traceback" not in res.stderr, res.stderr
