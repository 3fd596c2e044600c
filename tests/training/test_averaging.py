"""``smartposer average``: the weights' element-wise mean, written as a checkpoint with its provenance, and the
refusals that keep an average meaningful (one config, one objective, no input twice, never over an input)."""

from __future__ import annotations

import os

import pytest
import torch

from smartposer.export.checkpoint import load_checkpoint, save_checkpoint
from smartposer.export.model import SmartPoser
from smartposer.runtime_ref.config import ModelConfig
from smartposer.runtime_ref.errors import EXIT_USAGE
from smartposer.training.averaging import average_models
from smartposer.training.data import processed, simulated, windows
from smartposer.training.train import mpjpe, validation_mpjpe

pytestmark = [pytest.mark.slow]


@pytest.fixture(scope="module")
def pair(perturbed_model, tmp_path_factory):
    d = tmp_path_factory.mktemp("avg")
    a = save_checkpoint(perturbed_model(0), d / "a.pt", meta={"command": "train a", "imu_only": False})
    b = save_checkpoint(perturbed_model(1), d / "b.pt", meta={"command": "train b", "imu_only": False})
    return a, b


def test_average_is_the_elementwise_mean_of_every_weight(pair):
    a, b = (load_checkpoint(p) for p in pair)
    mean = average_models([a, b]).state_dict()
    sa, sb = a.model.state_dict(), b.model.state_dict()
    assert set(mean) == set(sa)
    for k in sa:
        assert torch.allclose(mean[k], (sa[k] + sb[k]) / 2, atol=1e-7), k
    k = "pose.lstm.weight_ih_l0"
    assert not torch.equal(mean[k], sa[k]) and not torch.equal(mean[k], sb[k])


def test_cli_writes_the_average_with_its_inputs_named(cli, pair, tmp_path):
    out = tmp_path / "soup.pt"
    r = cli("average", str(pair[0]), str(pair[1]), "--out", str(out))
    assert r.returncode == 0, r.stderr
    ck = load_checkpoint(out)
    assert (
        "a.pt sha256" in ck.meta["averaged"]
        and "b.pt sha256" in ck.meta["averaged"]
        and "train b" in ck.meta["averaged"]
    )
    assert ck.meta["imu_only"] is False
    expect = average_models([load_checkpoint(p) for p in pair]).state_dict()
    for k, v in ck.model.state_dict().items():
        assert torch.equal(v, expect[k]), k
    again = cli("average", str(pair[0]), str(pair[1]), "--out", str(out))
    assert again.returncode == EXIT_USAGE and "--force" in again.stderr


@pytest.mark.parametrize(
    "case",
    ["one", "twice", "copy", "hard_link_out", "out_is_input", "imu_only", "unknown_objective", "config", "threads"],
)
def test_refusals_are_one_line_usage_errors_that_write_nothing(cli, perturbed_model, pair, tmp_path, case):
    a, b = pair
    out = tmp_path / "out.pt"
    if case == "one":
        args = [str(a)]
    elif case == "twice":
        args = [str(a), str(a)]
    elif case == "copy":  # the same weights through another file: counted once, by content
        (tmp_path / "copy.pt").write_bytes(a.read_bytes())
        args = [str(a), str(tmp_path / "copy.pt")]
    elif case == "hard_link_out":
        os.link(b, tmp_path / "link.pt")
        args, out = [str(a), str(tmp_path / "link.pt")], b
    elif case == "out_is_input":
        args, out = [str(a), str(b)], b
    elif case == "unknown_objective":  # a plain state_dict says nothing of imu_only: not mixed with one that does
        torch.save(perturbed_model(3).state_dict(), tmp_path / "plain.pt")
        args = [str(a), str(tmp_path / "plain.pt")]
    elif case == "threads":
        args = [str(a), str(b), "--validate", "--threads", "0"]
    elif case == "imu_only":
        other = save_checkpoint(perturbed_model(2), tmp_path / "imu.pt", meta={"imu_only": True})
        args = [str(a), str(other)]
    else:
        torch.manual_seed(0)
        small = save_checkpoint(
            SmartPoser(ModelConfig(corrector_hidden=4, corrector_layers=1, pose_hidden=8)), tmp_path / "small.pt"
        )
        args = [str(a), str(small)]
    before = b.read_bytes()
    r = cli("average", *args, "--out", str(out), *(["--force"] if case in ("out_is_input", "hard_link_out") else []))
    assert r.returncode == EXIT_USAGE, r.stderr
    assert len(r.stderr.strip().splitlines()) == 1 and "Traceback" not in r.stderr
    assert b.read_bytes() == before
    if case not in ("out_is_input", "hard_link_out"):
        assert not out.exists()


def test_validation_error_is_the_one_training_selects_by(perturbed_model):
    recs = processed(simulated([4100], duration_s=30.0))
    model = perturbed_model(0)
    data = windows(recs, model.config.window)
    with torch.no_grad():
        expect = float(
            mpjpe(
                model(torch.as_tensor(data["features"], dtype=torch.float32))[0],
                torch.as_tensor(data["joints"], dtype=torch.float32),
            )
        )
    assert validation_mpjpe(model, recs, imu_only=False, batch_size=2) == pytest.approx(expect, rel=1e-5)


def test_default_validation_set_is_the_one_default_training_validates_on(monkeypatch):
    """Scored on what training selected by: the same calls, in the same order (stand-ins record them)."""
    from smartposer.training import data
    from smartposer.training.simulator import mocap_sets

    monkeypatch.setattr(
        data,
        "simulated",
        lambda seeds, duration_s=data.SESSION_S, extended=False: [("proc", tuple(seeds), duration_s, extended)],
    )
    monkeypatch.setattr(mocap_sets, "clips", lambda: {"walk": 0, "run": 1, "roll": 2})
    monkeypatch.setattr(mocap_sets, "split", lambda c: ({k: v for k, v in c.items() if k != "walk"}, {"walk": 0}))
    monkeypatch.setattr(
        mocap_sets,
        "training_sessions",
        lambda seeds, train_clips, **kw: [
            ("mocap", tuple(seeds), tuple(sorted(train_clips)), tuple(sorted(kw.items())))
        ],
    )
    _, val, _ = data.default_training_sets()
    assert data.default_validation_set() == val
    assert ("mocap", tuple(mocap_sets.MOCAP_VAL_SEEDS), ("roll", "run"), ()) in val


def test_validate_on_a_folder_scores_the_wearers_training_held_out(cli, pair, tmp_path):
    from smartposer.training.data import load_dir, split_by_wearer, write_simulated

    rec = tmp_path / "rec"
    write_simulated(rec, wearers=5, seconds=20.0, seed=310, log=lambda _msg: None)
    out = tmp_path / "soup.pt"
    r = cli(
        "average",
        str(pair[0]),
        str(pair[1]),
        "--out",
        str(out),
        "--validate",
        "--data",
        str(rec),
        "--seed",
        "1",
        "--threads",
        "1",
    )
    assert r.returncode == 0, r.stderr
    val = processed(split_by_wearer(load_dir(rec), 0.2, 1)[1])
    expect = validation_mpjpe(load_checkpoint(out).model, val, imu_only=False) * 170
    row = next(line for line in r.stdout.splitlines() if line.startswith("average"))
    assert float(row.split()[-1]) == pytest.approx(expect, abs=6e-4)
    assert load_checkpoint(out).meta["command"].endswith(f"--validate --data {rec} --seed 1")
    alone = cli("average", str(pair[0]), str(pair[1]), "--out", str(tmp_path / "x.pt"), "--data", str(rec))
    assert alone.returncode == EXIT_USAGE and "--validate" in alone.stderr
