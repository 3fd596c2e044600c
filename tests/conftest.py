"""Shared fixtures: the repository, the command line, seeded (untrained) models and their runtimes; all made
here, nothing fetched. Nothing here imports torch at collection time: the numpy-only tests
(``tests/runtime_ref``, ``tests/project``) run on the core install, and a fixture that needs torch imports it
when used."""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

# One BLAS thread per process: pytest runs one worker per core, and OpenBLAS's spinning helper threads on an
# oversubscribed machine make the reference runtime's small matmuls several times slower (the parity file: 60 s
# against 19 s, run serially beside one busy process; the whole suite on 2 idle cores 309 s against 259-268 s).
# Set before numpy is first imported, here and in every subprocess the tests start (they inherit it); a value
# the caller set wins.
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

# The tests that interrupt a command send it SIGINT and expect exit 130; a child inherits an *ignored* SIGINT
# across exec (a shell starts a background job that way: `nohup pytest &`), and then Python never raises
# KeyboardInterrupt in it. A handled SIGINT is reset to the default in the child, so handle it here.
if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
    signal.signal(signal.SIGINT, signal.default_int_handler)

import numpy as np  # noqa: E402
import pytest  # noqa: E402

from smartposer.runtime_ref.synthetic import random_windows  # noqa: E402

REPO_ROOT = Path(__file__).resolve().parents[1]


def run_cli(
    *args: str, cwd: Path | None = None, timeout: float = 120, env: dict | None = None
) -> subprocess.CompletedProcess:
    """``smartposer ARGS`` as a shell runs it: a new interpreter through ``python -m smartposer.cli``, in
    ``cwd`` (default: the repository), killed after ``timeout`` seconds so a hang fails instead of stalling;
    ``env``: variables set on top of this process's environment."""
    return subprocess.run(
        [sys.executable, "-m", "smartposer.cli", *args],
        capture_output=True,
        text=True,
        cwd=cwd or REPO_ROOT,
        timeout=timeout,
        env=None if env is None else {**os.environ, **env},
    )


@pytest.fixture(scope="session")
def repo() -> Path:
    """The repository's root folder."""
    return REPO_ROOT


@pytest.fixture(scope="session")
def cli() -> Callable[..., subprocess.CompletedProcess]:
    """``run_cli``: the command line in a fresh interpreter."""
    return run_cli


@pytest.fixture(scope="session")
def small_checkpoint(tmp_path_factory) -> Path:
    """A seeded checkpoint of the smallest model the config allows (corrector 1x4, pose 2x8): for the export
    tests whose subject is the pipeline (refusals, failures that write nothing, identity flags), not the
    model; every ONNX export and parity check of it takes about two thirds of the default's time."""
    import torch

    from smartposer.export.checkpoint import save_checkpoint
    from smartposer.export.model import SmartPoser
    from smartposer.runtime_ref.config import ModelConfig

    torch.set_num_threads(1)
    torch.manual_seed(0)
    model = SmartPoser(ModelConfig(corrector_hidden=4, corrector_layers=1, pose_hidden=8)).eval()
    return save_checkpoint(
        model, tmp_path_factory.mktemp("small") / "small.pt", meta={"trained": "no (seeded, for tests)"}
    )


def _perturbed_model(seed: int) -> Any:
    """A seeded model whose weights are scaled up so that the gates leave their linear range: a parity
    bug in a nonlinearity shows up, instead of hiding in near-zero activations of a fresh init."""
    import torch

    from smartposer.export.model import seeded_model

    torch.set_num_threads(1)
    model = seeded_model(seed)
    gen = torch.Generator().manual_seed(seed + 1000)
    with torch.no_grad():
        for p in model.parameters():
            p.add_(torch.randn(p.shape, generator=gen) * 0.3)
    return model.eval()


@pytest.fixture(scope="session")
def perturbed_model() -> Callable[[int], Any]:
    """``perturbed_model(seed)``: a seeded torch model with weights out of the gates' linear range."""
    return _perturbed_model


@pytest.fixture(scope="session", params=[0, 1])
def model(request) -> Any:
    return _perturbed_model(request.param)


@pytest.fixture(scope="session")
def runtime(model) -> Any:
    from smartposer.export.checkpoint import bundle_from_model
    from smartposer.runtime_ref import SmartPoserRuntime

    return SmartPoserRuntime(bundle_from_model(model, "0" * 64))


@pytest.fixture(scope="session")
def shipped_runtime() -> Any:
    """The reference runtime of the shipped default model (its numpy bundle: no torch)."""
    from smartposer.runtime_ref import SmartPoserRuntime

    return SmartPoserRuntime.from_bundle()


def _npz_with_changes(path: Path, data: dict, **changes: Any) -> Path:
    d = dict(data)
    for k, v in changes.items():
        if v is None:
            d.pop(k)
        else:
            d[k] = v
    np.savez(path, **d)
    return path


@pytest.fixture(scope="session")
def npz_with_changes() -> Callable[..., Path]:
    """``npz_with_changes(path, data, **changes)``: ``data`` saved as an .npz with arrays replaced (or removed,
    for None): bad-input tests."""
    return _npz_with_changes


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(1234)


def _torch_predict(model: Any, windows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    import torch

    with torch.no_grad():
        joints, distance = model(torch.as_tensor(windows, dtype=torch.float32))
    return joints.numpy().reshape(windows.shape[0], windows.shape[1], 3, 3), distance.numpy()


@pytest.fixture(scope="session")
def torch_predict() -> Callable[[Any, np.ndarray], tuple[np.ndarray, np.ndarray]]:
    """``torch_predict(model, windows)``: the torch model's joints (N, W, 3, 3) and distance (N, W)."""
    return _torch_predict


@pytest.fixture
def windows(rng) -> np.ndarray:
    return random_windows(rng, 6)


def _tiny_export(folder: Path, bundle: Path) -> None:
    """A minimal export folder (weights + manifest) as the pipeline writes it, made without torch."""
    import json

    from smartposer.runtime_ref import layout
    from smartposer.runtime_ref.files import tree_sha256 as sha256_file
    from smartposer.runtime_ref.manifest import MANIFEST_FORMAT, MANIFEST_VERSION

    shutil.copy(bundle, folder / "weights.npz")
    fake = folder / "smartposer.onnx"
    fake.write_bytes(b"not really onnx, but verify only checks sizes and hashes")
    entry = {
        "file": "smartposer.onnx",
        "format": "onnx",
        "kind": "window",
        "sha256": sha256_file(fake),
        "size_bytes": fake.stat().st_size,
    }
    manifest = {
        "format": MANIFEST_FORMAT,
        "format_version": MANIFEST_VERSION,
        "metadata": {layout.METADATA_PREFIX + "layout_version": str(layout.LAYOUT_VERSION)},
        "weights": {
            "file": "weights.npz",
            "sha256": sha256_file(folder / "weights.npz"),
            "size_bytes": (folder / "weights.npz").stat().st_size,
        },
        "artifacts": [entry],
    }
    (folder / "manifest.json").write_text(json.dumps(manifest))


@pytest.fixture(scope="session")
def make_tiny_export() -> Callable[[Path, Path], None]:
    """``make_tiny_export(folder, bundle)``: a minimal export folder, made without torch."""
    return _tiny_export


@pytest.fixture
def tiny_export(make_tiny_export, tmp_path) -> Path:
    """An export folder (the shipped weights, one stand-in artifact, a manifest), made without torch."""
    from smartposer.runtime_ref.bundle import DEFAULT_BUNDLE

    folder = tmp_path / "exp"
    folder.mkdir()
    make_tiny_export(folder, DEFAULT_BUNDLE)
    return folder


MAC_CHROME = "/Applications/Google Chrome.app/Contents/MacOS/Google Chrome"


@pytest.fixture(scope="session")
def chromium() -> str:
    """A headless-capable Chrome or Chromium. On Linux the set-up line installs Debian's chromium, so a
    missing one fails; on macOS without Chrome the browser tests skip (their logic runs on Linux CI)."""
    for name in ("chromium", "chromium-browser", "google-chrome"):
        exe = shutil.which(name)
        if exe:
            return exe
    if Path(MAC_CHROME).exists():
        return MAC_CHROME
    if sys.platform == "darwin":
        pytest.skip("no Chrome or Chromium on this Mac (install Google Chrome to run the browser tests)")
    raise AssertionError("Chromium is needed for this test (the README's set-up line installs Debian's chromium)")


@pytest.fixture
def forbid(monkeypatch) -> Callable[..., None]:
    """``forbid(*targets, why=...)``: each named function fails the test if it is called. A refusal "before any
    work" is checked by what runs, never by how long it took."""

    def patch(*targets: str, why: str = "the work started before the input was refused") -> None:
        def worked(*_a: Any, **_k: Any) -> None:
            raise AssertionError(why)

        for target in targets:
            monkeypatch.setattr(target, worked)

    return patch
