"""SmartPoser reference runtime: NumPy only.

The one source of truth for the frame layout (``layout``), and the runtime that Python apps embed and
that every exported artifact is checked against.
"""

from . import layout
from .bones import BoneLengths
from .bundle import WeightsBundle, load_bundle
from .config import ModelConfig
from .enums import ArtifactFormat, ArtifactKind, Backend, Phase, Precision, SampleKind
from .errors import BundleError, CheckpointError, InputError, RecordingError, SmartPoserError
from .features import build_frame, build_frames
from .live_session import SessionStats, SmartPoserSession
from .model import SmartPoserRuntime
from .runtime import PoseRuntime
from .streaming_poser import StreamingPoser, StreamPose

__all__ = [
    "layout",
    "ModelConfig",
    "WeightsBundle",
    "load_bundle",
    "PoseRuntime",
    "Backend",
    "SmartPoserRuntime",
    "SmartPoserSession",
    "SessionStats",
    "Phase",
    "SampleKind",
    "Precision",
    "ArtifactFormat",
    "ArtifactKind",
    "StreamingPoser",
    "StreamPose",
    "BoneLengths",
    "build_frame",
    "build_frames",
    "SmartPoserError",
    "InputError",
    "BundleError",
    "CheckpointError",
    "RecordingError",
]
