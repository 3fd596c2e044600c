"""The weights bundle: a checkpoint's weights as a plain ``.npz`` that numpy loads without torch or pickle.

Contents (all entries are plain arrays, ``allow_pickle=False``; the file is written uncompressed so other
languages can read it with a zip reader and an ``.npy`` header parser):

* one float32 array per torch ``state_dict`` entry, under the same name
  (``corrector.lstm.weight_ih_l0``, ``pose.head.bias``, ...),
* ``__format__``: the string ``smartposer-weights``; ``__format_version__``: int,
* ``__config__``: the ``ModelConfig`` as JSON,
* ``__source_sha256__``: sha256 of the checkpoint file the bundle was made from,
* ``__weights_digest__``: sha256 over every weight's name, dtype, shape and bytes, so an altered
  weight is detected on load (``BundleError``), not computed with.
"""

from __future__ import annotations

import hashlib
import json
import os
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from . import layout
from .checks import json_depth
from .config import ModelConfig
from .errors import BundleError, SmartPoserError
from .files import atomic_write, read_npz

BUNDLE_FORMAT = "smartposer-weights"
BUNDLE_FORMAT_VERSION = 1
#: the shipped default model's weights, package data of the core install (numpy only; no torch needed).
#: Made from ``export/default_checkpoint/smartposer_default.pt`` by ``smartposer bundle``; a test regenerates
#: it and fails if the two differ, so it cannot go stale.
DEFAULT_BUNDLE = Path(__file__).resolve().parent / "default_weights" / "smartposer_default.npz"
_META = ("__format__", "__format_version__", "__config__", "__source_sha256__", "__weights_digest__")


def weights_digest(arrays: Mapping[str, np.ndarray]) -> str:
    """sha256 over the weights in name order (name, dtype, shape, raw bytes)."""
    h = hashlib.sha256()
    for name in sorted(arrays):
        a = np.ascontiguousarray(arrays[name])
        h.update(name.encode())
        h.update(str(a.dtype).encode())
        h.update(repr(a.shape).encode())
        h.update(a.tobytes())
    return h.hexdigest()


def expected_shapes(config: ModelConfig) -> dict[str, tuple[int, ...]]:
    """Every weight the SmartPoser model has, with its shape (torch ``nn.LSTM`` / ``nn.Linear`` names)."""
    shapes: dict[str, tuple[int, ...]] = {}
    for net, hidden, layers, n_out in (
        ("corrector", config.corrector_hidden, config.corrector_layers, 1),
        ("pose", config.pose_hidden, config.pose_layers, config.n_outputs),
    ):
        for k in range(layers):
            n_in = config.n_features if k == 0 else 2 * hidden
            for suffix in ("", "_reverse"):
                shapes[f"{net}.lstm.weight_ih_l{k}{suffix}"] = (4 * hidden, n_in)
                shapes[f"{net}.lstm.weight_hh_l{k}{suffix}"] = (4 * hidden, hidden)
                shapes[f"{net}.lstm.bias_ih_l{k}{suffix}"] = (4 * hidden,)
                shapes[f"{net}.lstm.bias_hh_l{k}{suffix}"] = (4 * hidden,)
        shapes[f"{net}.head.weight"] = (n_out, 2 * hidden)
        shapes[f"{net}.head.bias"] = (n_out,)
    return shapes


def describe_mismatch(config: ModelConfig, arrays: Mapping[str, tuple[int, ...]]) -> str | None:
    """A message listing missing, unexpected and mis-shaped keys, or None when everything fits."""
    want = expected_shapes(config)
    missing = sorted(set(want) - set(arrays))
    unexpected = sorted(set(arrays) - set(want))
    misshaped = sorted(
        f"{k}: expected {want[k]}, got {tuple(arrays[k])}"
        for k in set(want) & set(arrays)
        if tuple(arrays[k]) != want[k]
    )
    if not (missing or unexpected or misshaped):
        return None
    parts = []
    if missing:
        parts.append(f"missing keys {missing}")
    if unexpected:
        parts.append(f"unexpected keys {unexpected}")
    if misshaped:
        parts.append(f"mis-shaped keys [{'; '.join(misshaped)}]")
    return "weights do not fit the model config: " + "; ".join(parts)


@dataclass(frozen=True)
class WeightsBundle:
    """Weights plus the config they belong to, as numpy arrays."""

    config: ModelConfig
    arrays: dict[str, np.ndarray]
    source_sha256: str

    def __post_init__(self) -> None:
        problem = describe_mismatch(self.config, {k: v.shape for k, v in self.arrays.items()})
        if problem:
            raise BundleError(problem)

    def save(self, path: str | os.PathLike) -> Path:
        """Write atomically: a temporary file in the target folder, renamed into place when complete."""
        path = Path(path)
        payload: dict[str, np.ndarray] = {k: np.asarray(v, dtype=np.float32) for k, v in self.arrays.items()}
        payload["__format__"] = np.array(BUNDLE_FORMAT)
        payload["__format_version__"] = np.array(BUNDLE_FORMAT_VERSION)
        payload["__config__"] = np.array(self.config.to_json())
        payload["__source_sha256__"] = np.array(self.source_sha256)
        payload["__weights_digest__"] = np.array(weights_digest({k: payload[k] for k in self.arrays}))

        def write(tmp: Path) -> None:
            with open(tmp, "wb") as fh:
                np.savez(fh, **payload)  # type: ignore[arg-type]  # numpy stubs type **kwds as allow_pickle

        # what we wrote must load back; what it replaces must be a bundle too (checked again at the rename)
        return atomic_write(path, write, check=load_bundle, replaces=load_bundle, what="weights bundle")


#: the longest text a bundle's meta field may hold (its config JSON is about 300 bytes)
MAX_META_CHARS = 1 << 16
MAX_CONFIG_DEPTH = 4
#: the weight dtypes a bundle holds: what ``save`` writes (float32), and float64; never fp16 (the runtime's
#: parity bounds assume float32 at least), integers, complex or text
WEIGHT_DTYPES = (np.dtype(np.float32), np.dtype(np.float64))


def _meta_text(data: Mapping[str, np.ndarray], key: str, path: Path) -> str:
    a = data[key]
    if a.shape != () or a.dtype.kind != "U" or len(str(a)) > MAX_META_CHARS:
        raise BundleError(f"{path}: field {key!r} must be one string of at most {MAX_META_CHARS} characters")
    return str(a)


def load_bundle(path: str | os.PathLike) -> WeightsBundle:
    """Load and check a weights bundle; every problem is a ``BundleError`` naming the file and field.

    Each field by type before its value is used (a bundle whose hashes match its manifest can still be
    crafted): the meta fields 0-d strings, the version a 0-d integer, the config JSON shallow, every weight
    a finite float32 or float64 array."""
    path = Path(path)
    data = read_npz(path, BundleError, "weights bundle")
    for key in _META:
        if key not in data:
            raise BundleError(f"{path}: missing field {key!r}; not a SmartPoser weights bundle")
    fmt = data["__format__"]
    if fmt.shape != () or fmt.dtype.kind != "U" or str(fmt) != BUNDLE_FORMAT:
        raise BundleError(f"{path}: field '__format__' is {str(fmt)[:40]!r}, expected {BUNDLE_FORMAT!r}")
    version = data["__format_version__"]
    if version.shape != () or version.dtype.kind not in "iu":
        raise BundleError(f"{path}: field '__format_version__' must be an integer, got {str(version)[:40]!r}")
    if int(version) != BUNDLE_FORMAT_VERSION:
        raise BundleError(f"{path}: bundle format version {int(version)}, this toolkit reads {BUNDLE_FORMAT_VERSION}")
    text = _meta_text(data, "__config__", path)
    if json_depth(text) > MAX_CONFIG_DEPTH:
        raise BundleError(f"{path}: field '__config__' is nested deeper than {MAX_CONFIG_DEPTH}; not a model config")
    try:
        raw = json.loads(text)
    except (ValueError, RecursionError) as exc:  # ValueError: also an integer of more than 4300 digits
        raise BundleError(f"{path}: field '__config__' is not JSON we read: {str(exc)[:200]}") from None
    try:
        config = ModelConfig.from_dict(raw, where=f"{path}: field '__config__'")
    except SmartPoserError as exc:
        raise BundleError(str(exc)[:300]) from None
    if config.layout_version != layout.LAYOUT_VERSION:
        raise BundleError(
            f"{path}: feature layout version {config.layout_version}, this toolkit uses {layout.LAYOUT_VERSION}"
        )
    source = _meta_text(data, "__source_sha256__", path)
    stored = _meta_text(data, "__weights_digest__", path)
    arrays = {k: v for k, v in data.items() if k not in _META}
    for name, a in arrays.items():
        if a.dtype not in WEIGHT_DTYPES:
            raise BundleError(f"{path}: weight {name!r} has dtype {a.dtype}; a bundle holds float32 (or float64)")
    digest = weights_digest(arrays)
    if digest != stored:
        raise BundleError(
            f"{path}: weights digest mismatch (file altered or corrupted): stored "
            f"{stored[:12]}..., computed {digest[:12]}..."
        )
    for name, a in arrays.items():
        if not np.isfinite(a).all():
            raise BundleError(f"{path}: weight {name!r} contains NaN or inf")
    try:
        return WeightsBundle(config=config, arrays=arrays, source_sha256=source)
    except BundleError as exc:
        raise BundleError(f"{path}: {exc}") from None
