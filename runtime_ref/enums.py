"""The toolkit's closed vocabularies, one enum each.

Each is a ``StrEnum``: a member equals its string (``Precision.MIXED == "mixed"``), so manifests, JSON and
the wire format keep their plain strings while code names the choices instead of repeating literals.
"""

from __future__ import annotations

from enum import StrEnum


class Backend(StrEnum):
    """What executes a model: runtime_ref's numpy LSTMs, onnxruntime on an export's ONNX models, or torch."""

    NUMPY = "numpy"
    ONNXRUNTIME = "onnxruntime"
    TORCH = "torch"


class Precision(StrEnum):
    """Core ML precision of an export (ONNX artifacts are always fp32). ``mixed`` takes fp16 wherever it saves
    memory or time without moving the pose; on this model no measured choice qualifies, so both precisions
    make the same fp32 programs (docs/export.md, Precision)."""

    MIXED = "mixed"
    FP32 = "fp32"


class ArtifactFormat(StrEnum):
    """The file format of an exported artifact."""

    COREML = "coreml"
    ONNX = "onnx"
    ORT = "ort"
    NPZ = "npz"


class ArtifactKind(StrEnum):
    """What an artifact computes: whole windows, or one streaming step (stateful: the model holds the window)."""

    WINDOW = "window"
    STREAMING_STATEFUL = "streaming_stateful"
    STREAMING_STATELESS = "streaming_stateless"


class SampleKind(StrEnum):
    """The three sensor streams a session receives."""

    PHONE = "phone"
    WATCH = "watch"
    UWB = "uwb"


class Phase(StrEnum):
    """The calibration phase a sample was taken in: side by side, T-pose, tracking, or between phases."""

    STILL = "still"
    TPOSE = "tpose"
    LIVE = "live"
    IDLE = "idle"


#: the phases whose samples calibrate a session
CALIBRATION_PHASES = (Phase.STILL, Phase.TPOSE)
