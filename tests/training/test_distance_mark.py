"""Modality dropout with a mark (``training.distance_mark``): the marked windows differ from the kept ones only
by a shift of the pose network's first-layer input biases, the saved model is the plain ``SmartPoser``, and the
shift is learnt and carried from stage to stage."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch

from smartposer.export.model import SmartPoser, seeded_model
from smartposer.runtime_ref.errors import EXIT_USAGE
from smartposer.training.distance_mark import BIASES, MARK_SHIFT, DistanceMark


@pytest.fixture
def window() -> torch.Tensor:
    torch.manual_seed(7)
    return torch.randn(4, 30, 25) * 0.3


def _shifted(model: SmartPoser, shift: tuple[torch.Tensor, torch.Tensor]) -> SmartPoser:
    """``model`` with ``shift`` taken off its pose network's first-layer input biases, written out by hand."""
    other = SmartPoser(model.config)
    other.load_state_dict(model.state_dict())
    with torch.no_grad():
        for name, s in zip(BIASES, shift):
            getattr(other.pose.lstm, name).sub_(s)
    return other.eval()


def test_a_kept_window_is_the_plain_model_and_a_marked_one_the_shifted_model(window):
    model = seeded_model(3)
    torch.manual_seed(1)
    shift = (torch.randn(128), torch.randn(128))
    marked = DistanceMark(model, shift)
    keep = torch.tensor([1.0, 0.0, 1.0, 0.0])[:, None, None]
    with torch.no_grad():
        joints, distance = marked(window, keep)
        plain_joints, plain_distance = model(window)
        zeroed_joints = _shifted(model, shift).pose_from(window, torch.zeros_like(window[..., :1]))
    kept = keep[:, 0, 0] > 0
    assert torch.equal(joints[kept], plain_joints[kept])
    assert torch.allclose(joints[~kept], zeroed_joints[~kept], atol=1e-6)
    assert not torch.allclose(joints[~kept], plain_joints[~kept], atol=1e-3)  # the mark changes what it gives
    assert torch.equal(distance, plain_distance)  # the corrector sees every window whole
    with torch.no_grad():
        assert torch.equal(marked(window)[0], model(window)[0])  # no keep: the plain model


def test_with_no_shift_a_marked_window_is_the_plain_dropout(window):
    """At a zero shift the mark is what the sixth run's dropout gave: the distance zeroed, nothing else."""
    model = seeded_model(3)
    keep = torch.zeros(4, 1, 1)
    with torch.no_grad():
        joints = DistanceMark(model)(window, keep)[0]
        assert torch.equal(joints, model(window, keep)[0])


def test_training_learns_the_shift_and_saves_the_plain_model(tmp_path, capsys):
    """Through the CLI, as a user trains: the checkpoint is a plain SmartPoser that loads in the toolkit, its
    command names the mark, and the trained model carries a shift that moved from zero; the mark without a
    dropout share is refused in one line (exit 2) before any data is made."""
    from smartposer.cli import main
    from smartposer.export.checkpoint import load_checkpoint
    from smartposer.training.config import TrainConfig
    from smartposer.training.data import write_simulated
    from smartposer.training.train import run_training

    data = tmp_path / "recs"
    write_simulated(data, wearers=6, seconds=45.0, seed=300, log=lambda _msg: None)
    out = tmp_path / "marked.pt"
    cfg = TrainConfig(data=data, out=out, epochs=2, patience=5, threads=1, distance_dropout=0.5, distance_mark=True)
    result = run_training(cfg, log=lambda _msg: None)
    shift = getattr(result.model, MARK_SHIFT)
    assert all(s.shape == (128,) and float(s.abs().max()) > 0 for s in shift)
    ck = load_checkpoint(out)
    assert isinstance(ck.model, SmartPoser) and "--distance-mark" in ck.meta["command"]
    capsys.readouterr()
    bad = ["train", "--data", str(tmp_path / "none"), "--distance-mark", "--out", str(tmp_path / "x.pt")]
    assert main(bad) == EXIT_USAGE
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--distance-mark" in err[0], err
    assert not (tmp_path / "x.pt").exists()


def test_a_recipes_stages_carry_the_shift_on(tmp_path, monkeypatch):
    """The quick run of the ninth run's recipe: the first stage's mark starts at zero, every later stage's where
    the stage before it ended (a fresh zero would hand each stage's first epochs the unmarked dropout)."""
    from smartposer.training import distance_mark, train
    from smartposer.training.recipe import parse_recipe, train_model

    starts, ends = [], []

    class Spy(DistanceMark):
        def __init__(self, model, start=None):
            super().__init__(model, start)
            starts.append(None if start is None else tuple(t.clone() for t in start))
            ends.append(self)

    monkeypatch.setattr(train, "DistanceMark", Spy)
    recipe = parse_recipe(Path(distance_mark.__file__).parent / "recipes" / "distance_mark.toml")
    train_model(recipe, "full", tmp_path, quick=True, log=lambda _msg: None)
    assert len(starts) == len(recipe.stages) > 1 and starts[0] is None
    for k in range(1, len(starts)):
        assert starts[k] is not None and any(float(t.abs().max()) > 0 for t in starts[k])
        assert all(torch.equal(a, b) for a, b in zip(starts[k], ends[k - 1].shifts()))  # one epoch: the kept one
