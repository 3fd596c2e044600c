"""Shared fixtures: seeded (untrained) models and their reference runtimes; all made here, nothing fetched."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

from smartposer.export.checkpoint import bundle_from_model
from smartposer.export.model import SmartPoser, seeded_model
from smartposer.runtime_ref import SmartPoserRuntime
from smartposer.runtime_ref.synthetic import random_windows

torch.set_num_threads(1)

REPO = Path(__file__).resolve().parents[1]


def cli(*args: str, cwd: Path | None = None, timeout: float = 120) -> subprocess.CompletedProcess:
    """``smartposer ARGS`` as a shell runs it: a new interpreter through ``python -m smartposer.cli``, in
    ``cwd`` (default: the repository), killed after ``timeout`` seconds so a hang fails instead of stalling."""
    return subprocess.run([sys.executable, "-m", "smartposer.cli", *args], capture_output=True, text=True, cwd=cwd or REPO, timeout=timeout)


@pytest.fixture(scope="session")
def small_checkpoint(tmp_path_factory) -> Path:
    """A seeded checkpoint of the smallest model the config allows (corrector 1x4, pose 2x8): for the export
    tests whose subject is the pipeline (refusals, failures that write nothing, identity flags), not the
    model; every ONNX export and parity check of it takes about two thirds of the default's time."""
    from smartposer.export.checkpoint import save_checkpoint
    from smartposer.runtime_ref.config import ModelConfig

    torch.manual_seed(0)
    model = SmartPoser(ModelConfig(corrector_hidden=4, corrector_layers=1, pose_hidden=8)).eval()
    return save_checkpoint(model, tmp_path_factory.mktemp("small") / "small.pt", meta={"trained": "no (seeded, for tests)"})


def perturbed_model(seed: int) -> SmartPoser:
    """A seeded model whose weights are scaled up so that the gates leave their linear range: a parity
    bug in a nonlinearity shows up, instead of hiding in near-zero activations of a fresh init."""
    model = seeded_model(seed)
    gen = torch.Generator().manual_seed(seed + 1000)
    with torch.no_grad():
        for p in model.parameters():
            p.add_(torch.randn(p.shape, generator=gen) * 0.3)
    return model.eval()


@pytest.fixture(scope="session", params=[0, 1])
def model(request) -> SmartPoser:
    return perturbed_model(request.param)


@pytest.fixture(scope="session")
def runtime(model) -> SmartPoserRuntime:
    return SmartPoserRuntime(bundle_from_model(model, "0" * 64))


def npz_with_changes(path, data: dict, **changes):
    """``data`` saved as an .npz at ``path`` with arrays replaced (or removed, for None): bad-input tests."""
    d = dict(data)
    for k, v in changes.items():
        if v is None:
            d.pop(k)
        else:
            d[k] = v
    np.savez(path, **d)
    return path


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(1234)


def torch_predict(model: SmartPoser, windows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    with torch.no_grad():
        joints, distance = model(torch.as_tensor(windows, dtype=torch.float32))
    return joints.numpy().reshape(windows.shape[0], windows.shape[1], 3, 3), distance.numpy()


@pytest.fixture
def windows(rng) -> np.ndarray:
    return random_windows(rng, 6)
