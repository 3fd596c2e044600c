"""Training that grows with the data: a device flag, several processes under torchrun, and a loader that
streams recordings through a bounded shuffle buffer. Each test uses a few short simulated recordings."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import textwrap
from collections import Counter
from pathlib import Path

import numpy as np
import pytest
import torch

from smartposer.cli import main
from smartposer.runtime_ref.errors import EXIT_USAGE, UsageError
from smartposer.training.config import TrainConfig
from smartposer.training.data import load_dir, processed, recording_files, split_by_wearer, windows, write_simulated
from smartposer.training.distributed import resolve_device, shard_sizes
from smartposer.training.train import run_training
from smartposer.training.windows import FolderWindows, split_files_by_wearer

pytestmark = [pytest.mark.slow]

W = 125


@pytest.fixture(scope="module")
def folder(tmp_path_factory) -> Path:
    """Six wearers of 45 s: 5 train (about 44 windows, over the 32 training needs), 1 held out."""
    out = tmp_path_factory.mktemp("recordings")
    write_simulated(out, wearers=6, seconds=45.0, seed=300, log=lambda _msg: None)
    return out


def _keys(ws) -> Counter:
    """A multiset of windows, each by the exact bytes of its float32 arrays."""
    return Counter(b"".join(w[k].tobytes() for k in ("features", "joints", "distance", "phone")) for w in ws)


@pytest.fixture(scope="module")
def prepared(folder) -> list:
    return processed(load_dir(folder))


def _memory_keys(prepared, offset: int) -> Counter:
    data = windows(prepared, W, offset)
    rows = zip(*(data[k].astype(np.float32) for k in ("features", "joints", "distance", "phone")))
    return Counter(b"".join(a.tobytes() for a in row) for row in rows)


def test_streamed_windows_are_the_in_memory_windows_and_the_buffer_bounds_what_is_held(folder, prepared):
    offset = 37
    expected = _memory_keys(prepared, offset)
    stream = FolderWindows(recording_files(folder), W, buffer=5)
    stream.set_epoch(offset, 1)
    got = list(stream)
    assert _keys(got) == expected
    assert len(got) > 5 * stream.buffer  # the data set is far larger than the buffer...
    assert stream.peak_held == stream.buffer  # ...which filled, and never held more
    stream.set_epoch(offset, None)
    in_order = list(stream)  # no seed: file order, no buffer
    assert _keys(in_order) == expected
    assert [w["features"].tobytes() for w in got] != [w["features"].tobytes() for w in in_order]  # it did shuffle


def test_streamed_ranks_read_disjoint_shares_that_cover_the_epoch(folder, prepared):
    files = recording_files(folder)
    shares = []
    for r in range(2):
        ds = FolderWindows(files, W, buffer=4, rank=r, world_size=2)
        ds.set_epoch(0, 7)
        shares.append(_keys(ds))
    from torch.utils.data import DataLoader

    ds = FolderWindows(files, W, buffer=4)
    ds.set_epoch(0, 7)  # two DataLoader workers read disjoint shares of the files: every window once
    by_workers = DataLoader(ds, batch_size=None, num_workers=2)
    assert _keys({k: v.numpy() for k, v in w.items()} for w in by_workers) == _memory_keys(prepared, 0)
    assert not set(shares[0]) & set(shares[1])
    assert shares[0] + shares[1] == _memory_keys(prepared, 0)
    assert min(sum(s.values()) for s in shares) > 0


def test_file_split_holds_out_the_same_wearers_as_the_in_memory_split(folder):
    files = recording_files(folder)
    for seed in range(4):
        tr, va = split_by_wearer(load_dir(folder), 0.2, seed)
        ftr, fva = split_files_by_wearer(files, 0.2, seed)
        assert [r.source for r in tr] == [str(f) for f in ftr] and [r.source for r in va] == [str(f) for f in fva]


def test_shard_sizes_split_like_array_split():
    for n in range(0, 12):
        for world in (1, 2, 3):
            assert shard_sizes(n, world) == [len(a) for a in np.array_split(np.arange(n), world)]


@pytest.mark.skipif(torch.cuda.is_available(), reason="this machine has CUDA")
def test_cuda_without_cuda_is_a_one_line_usage_error(folder, capsys, tmp_path):
    assert resolve_device("auto") == torch.device("cpu")
    with pytest.raises(UsageError, match="sees no CUDA device"):
        resolve_device("cuda")
    assert main(["train", "--data", str(folder), "--device", "cuda", "--out", str(tmp_path / "x.pt")]) == EXIT_USAGE
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: --device cuda")
    assert not (tmp_path / "x.pt").exists()


@pytest.mark.parametrize("lr", ["0", "-1e-4", "nan", "0.5"])
def test_a_step_size_out_of_range_is_refused_before_any_data_is_made(capsys, tmp_path, lr):
    # a folder that does not exist: the refusal names --lr, so it came before the data was looked at
    assert (
        main(["train", "--data", str(tmp_path / "no-such-folder"), f"--lr={lr}", "--out", str(tmp_path / "x.pt")])
        == EXIT_USAGE
    )
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(f"error: --lr {float(lr)}")
    assert not (tmp_path / "x.pt").exists()


def test_a_lower_step_size_moves_the_weights_less_and_is_recorded(folder, tmp_path):
    """One epoch from the same start and seed: the step size is what Adam uses (its first steps move each
    weight by about lr), and the command in the checkpoint names it."""
    start = tmp_path / "start.pt"
    run_training(TrainConfig(data=folder, out=start, epochs=1, patience=5, threads=1), log=lambda _msg: None)
    moved = {}
    for lr in (3e-4, 3e-5):
        out = tmp_path / f"lr{lr:g}.pt"
        run_training(
            TrainConfig(data=folder, out=out, epochs=1, patience=5, threads=1, init=start, lr=lr), log=lambda _msg: None
        )
        a, b = torch.load(start, weights_only=True), torch.load(out, weights_only=True)
        moved[lr] = max(float((b["state_dict"][k] - v).abs().max()) for k, v in a["state_dict"].items())
        assert ("--lr 3e-05" in b["meta"]["command"]) == (lr == 3e-5)
    assert moved[3e-5] < 0.3 * moved[3e-4]


def test_workers_cut_the_same_windows_and_are_recorded(folder, tmp_path):
    """``--workers 2`` (DataLoader worker processes) trains on the same in-memory windows in the same order as
    the training process alone: the same weights; the command in the checkpoint names the workers."""
    base = ["train", "--data", str(folder), "--epochs", "1", "--threads", "1"]
    assert main([*base, "--out", str(tmp_path / "w0.pt")]) == 0
    assert main([*base, "--workers", "2", "--out", str(tmp_path / "w2.pt")]) == 0
    w0, w2 = (torch.load(tmp_path / n, weights_only=True) for n in ("w0.pt", "w2.pt"))
    assert all(torch.equal(w0["state_dict"][k], w2["state_dict"][k]) for k in w0["state_dict"])
    assert w2["meta"]["command"].endswith("--workers 2") and "--workers" not in w0["meta"]["command"]


def test_weight_averaging_validates_the_mean_and_keeps_the_better(folder, prepared, tmp_path):
    """The mean over the last epoch alone is that epoch's weights (its validation error is the epoch's). Over
    four epochs at a large step (3e-3: the epochs scatter), the mean validates better than every epoch (on
    this data 0.135 against 0.139-0.191 arm spans) and is what is written, named as such."""
    from smartposer.export.checkpoint import load_checkpoint
    from smartposer.training.train import validation_mpjpe

    last = run_training(
        TrainConfig(data=folder, out=tmp_path / "last.pt", epochs=3, patience=9, threads=1, average_from=2),
        log=lambda _msg: None,
    )
    assert last.average_val_mpjpe_span == pytest.approx(last.history[2]["val_mpjpe_span"], rel=1e-6)
    assert (
        last.averaged_epochs == 0
        and torch.load(tmp_path / "last.pt", weights_only=True)["meta"]["averaged_epochs"] == 0
    )
    every = run_training(
        TrainConfig(data=folder, out=tmp_path / "all.pt", epochs=4, patience=9, threads=1, average_from=0, lr=3e-3),
        log=lambda _msg: None,
    )
    epochs = [h["val_mpjpe_span"] for h in every.history]
    assert every.averaged_epochs == 4 and every.average_val_mpjpe_span < min(epochs)
    assert every.best_val_mpjpe_span == every.average_val_mpjpe_span
    ck = load_checkpoint(tmp_path / "all.pt")
    assert (
        "--average-from 0" in ck.meta["command"]
        and ck.meta["averaged_epochs"] == 4
        and ck.meta["best_epoch"] == "the mean of epochs 0-3"
    )
    held_out = {r.wearer for r in split_by_wearer(load_dir(folder), 0.2, 0)[1]}
    val = [r for r in prepared if r.wearer in held_out]
    assert validation_mpjpe(ck.model, val, imu_only=False) == pytest.approx(every.average_val_mpjpe_span, rel=1e-5)


def test_averaging_asked_beyond_an_early_stop_says_so(folder, tmp_path):
    lines = []
    r = run_training(
        TrainConfig(data=folder, out=tmp_path / "x.pt", epochs=10, patience=1, threads=1, average_from=8, lr=1e-9),
        log=lines.append,
    )
    assert r.epochs < 8 and r.averaged_epochs == 0 and r.average_val_mpjpe_span is None
    assert any("before --average-from 8: nothing averaged" in m for m in lines)
    assert torch.load(tmp_path / "x.pt", weights_only=True)["meta"]["averaged_epochs"] == 0


@pytest.mark.parametrize(
    "args", [["--average-from", "3"], ["--average-from=-1"], ["--epochs", "0"], ["--threads", "0"]]
)
def test_averaging_and_counts_out_of_range_are_refused_before_any_data(capsys, tmp_path, args):
    argv = [
        "train",
        "--data",
        str(tmp_path / "no-such-folder"),
        "--out",
        str(tmp_path / "x.pt"),
        "--epochs",
        "3",
        *args,
    ]
    assert main(argv) == EXIT_USAGE
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: --") and "no-such-folder" not in err[0]


def test_split_seed_fixes_the_held_out_wearers_whatever_the_seed(folder, prepared, tmp_path):
    """Stages with other seeds validate on one split (so ``average --validate --data`` compares like with like)."""
    from smartposer.export.checkpoint import load_checkpoint
    from smartposer.training.train import validation_mpjpe

    splits = {k: {r.wearer for r in split_by_wearer(load_dir(folder), 0.2, k)[1]} for k in (0, 5)}
    assert splits[0] != splits[5]  # the two seeds would hold out different wearers
    r = run_training(
        TrainConfig(data=folder, out=tmp_path / "s5.pt", epochs=1, patience=5, seed=5, split_seed=0, threads=1),
        log=lambda _msg: None,
    )
    ck = load_checkpoint(tmp_path / "s5.pt")
    assert "--seed 5" in ck.meta["command"] and "--split-seed 0" in ck.meta["command"] and "seed 0)" in ck.meta["data"]
    val = [x for x in prepared if x.wearer in splits[0]]
    assert validation_mpjpe(ck.model, val, imu_only=False) == pytest.approx(r.best_val_mpjpe_span, rel=1e-5)
    with pytest.raises(UsageError, match="--split-seed"):
        run_training(
            TrainConfig(data=None, out=tmp_path / "x.pt", epochs=1, split_seed=0, threads=1), log=lambda _msg: None
        )


def test_streamed_training_runs_and_writes_cpu_weights(folder, prepared, tmp_path):
    out = tmp_path / "stream.pt"
    result = run_training(
        TrainConfig(data=folder, out=out, epochs=1, patience=5, threads=1, from_disk=True, buffer=8, device="auto"),
        log=lambda _msg: None,
    )
    ckpt = torch.load(out, weights_only=True)
    assert all(v.device.type == "cpu" for v in ckpt["state_dict"].values())
    assert ckpt["meta"]["command"].endswith("--from-disk --buffer 8")
    held_out = {r.wearer for r in split_by_wearer(load_dir(folder), 0.2, 0)[1]}
    frames = [len(r.t) for r in prepared if r.wearer not in held_out]
    per_offset = [
        sum(max(0, (T - k - W) // W + 1) for T in frames) for k in range(W)
    ]  # what data.windows cuts at offset k
    assert result.epochs == 1 and min(per_offset) <= result.history[0]["windows"] <= max(
        per_offset
    )  # every training window


_WORKER = """
import json, sys
from pathlib import Path
from smartposer.training.config import TrainConfig
from smartposer.training.train import run_training
cfg = TrainConfig(data=Path(sys.argv[1]), out=Path(sys.argv[2]), epochs=3, patience=5, seed=4, threads=1,
                  batch_size=int(sys.argv[3]))
r = run_training(cfg, log=lambda _m: None)
if r.rank == 0:
    Path(sys.argv[2]).with_suffix(".json").write_text(json.dumps(r.history))
"""


@pytest.mark.skipif(shutil.which("torchrun") is None, reason="torchrun not on PATH")
def test_two_torchrun_processes_train_the_weights_one_process_trains(folder, tmp_path):
    """Same global batch (17, split 9/8 over the ranks; an epoch of 35 windows ends in a batch of one, which
    leaves rank 1 an empty share), same seed: the same loss history and weights within float tolerance."""
    batch = 17
    one = run_training(
        TrainConfig(data=folder, out=tmp_path / "one.pt", epochs=3, patience=5, seed=4, threads=1, batch_size=batch),
        log=lambda _m: None,
    )
    assert any(h["windows"] % batch == 1 for h in one.history), (
        "no epoch exercised an empty share; pick another batch size"
    )
    worker = tmp_path / "worker.py"
    worker.write_text(textwrap.dedent(_WORKER))
    env = os.environ | {"OMP_NUM_THREADS": "1"}  # the workers import smartposer from where this process does
    cmd = [
        shutil.which("torchrun"),
        "--nproc_per_node",
        "2",
        "--standalone",  # torchrun picks a free port itself: none taken between a probe and its bind
        str(worker),
        str(folder),
        str(tmp_path / "two.pt"),
        str(batch),
    ]
    proc = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr[-3000:]
    two_history = json.loads((tmp_path / "two.json").read_text())
    assert [h["windows"] for h in two_history] == [h["windows"] for h in one.history]
    np.testing.assert_allclose(
        [h["train_loss"] for h in two_history], [h["train_loss"] for h in one.history], rtol=1e-5
    )
    np.testing.assert_allclose(
        [h["val_mpjpe_span"] for h in two_history], [h["val_mpjpe_span"] for h in one.history], rtol=1e-5
    )
    two = torch.load(tmp_path / "two.pt", weights_only=True)["state_dict"]
    ref = one.model.state_dict()
    diff = max(float((two[k] - ref[k]).abs().max()) for k in ref)
    print(f"1 vs 2 processes: max weight difference {diff:.2e}")
    assert diff < 1e-5, diff
    assert two.keys() == ref.keys()
