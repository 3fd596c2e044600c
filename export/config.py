"""The export config: one object holding every artifact's file name, I/O names and shapes, target, opset and
parity tolerance (as the Hugging Face exporters' ``CoreMLConfig`` and optimum's ``OnnxConfig`` do).

Converters, the manifest, validation and the Swift fixtures all read this; nothing else spells an I/O name.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

from smartposer.runtime_ref import layout
from smartposer.runtime_ref.enums import ArtifactFormat, ArtifactKind, Precision

from . import __version__

AUTHOR = "SmartPoser Deploy"
LICENSE = "MIT"
ONNX_OPSET = 17

#: Parity of fp32 artifacts (ONNX, .ort, Core ML at fp32) against runtime_ref, arm-span units.
FP32_TOLERANCE = 1e-5

#: Reference arm span for reporting errors in millimetres (README, manifest, parity tables).
REPORT_ARM_SPAN_M = layout.REPORT_ARM_SPAN_M


@dataclass(frozen=True)
class TensorSpec:
    name: str
    shape: tuple[int | str, ...]  # a str is a dynamic axis ("batch")
    dtype: str
    description: str


WINDOW_IN = TensorSpec(
    "window",
    (1, layout.WINDOW, layout.N_FEATURES),
    "float32",
    f"{layout.WINDOW} feature frames at {layout.RATE_HZ:g} Hz, oldest first; layout v{layout.LAYOUT_VERSION} "
    "(docs/frame_layout.md): distance/arm span, phone rotation, watch rotation in phone frame, accelerations / 30",
)
JOINTS_ALL = TensorSpec(
    "joints",
    (1, layout.WINDOW, layout.N_OUTPUTS),
    "float32",
    "per frame shoulder, elbow, wrist XYZ in the shoulder-origin body frame, arm-span units (x arm span = metres)",
)
DISTANCE_ALL = TensorSpec(
    "distance", (1, layout.WINDOW), "float32", "per frame corrected phone-watch distance, arm-span units"
)
FRAME_IN = TensorSpec("frame", (1, layout.N_FEATURES), "float32", "the newest feature frame (layout as `window`)")
JOINTS_ONE = TensorSpec(
    "joints",
    (1, layout.N_OUTPUTS),
    "float32",
    f"pose of frame n-{layout.OUTPUT_LAG} (window index {layout.OUTPUT_INDEX}): shoulder, elbow, wrist XYZ, arm-span "
    f"units",
)
DISTANCE_ONE = TensorSpec(
    "distance", (1,), "float32", f"corrected distance of frame n-{layout.OUTPUT_LAG}, arm-span units"
)
WINDOW_STATE_IN = TensorSpec(
    "window_in",
    (1, layout.WINDOW, layout.N_FEATURES),
    "float32",
    "the rolling window returned by the previous call (all zeros to start or reset: the first frame then fills it)",
)
WINDOW_STATE_OUT = TensorSpec(
    "window_out", (1, layout.WINDOW, layout.N_FEATURES), "float32", "the rolling window to pass to the next call"
)


#: The stateful Core ML model's rolling window lives in Core ML states, which are fp16 by Core ML's rule. One
#: state (every value rounded to fp16) moved the pose by 0.67 mm; so a second state holds what that rounding
#: lost (``window + window_low`` is the fp32 window to about 2^-22), and the stateful model is fp32 everywhere
#: for 6 KiB more state.
WINDOW_STATE = TensorSpec(
    "window",
    (1, layout.WINDOW, layout.N_FEATURES),
    "float16",
    "rolling window (fp16 state); zeros (a new state) start a stream: the first frame fills it",
)
WINDOW_STATE_LOW = TensorSpec(
    "window_low",
    (1, layout.WINDOW, layout.N_FEATURES),
    "float16",
    "what rounding the window to fp16 lost (fp16 state): window + window_low is the fp32 window",
)


def _batch(spec: TensorSpec) -> TensorSpec:
    return TensorSpec(spec.name, ("batch",) + spec.shape[1:], spec.dtype, spec.description)


@dataclass(frozen=True)
class ArtifactIdentity:
    """Who ships the artifacts: written into Core ML's author / license / version and ONNX's metadata, so a
    team can ship an export as its own (``smartposer export --author --license --model-version``)."""

    author: str = AUTHOR
    license: str = LICENSE
    model_version: str = __version__

    def __post_init__(self) -> None:
        import re

        from smartposer.runtime_ref.errors import UsageError

        for name in ("author", "license", "model_version"):
            value = getattr(self, name)
            if not isinstance(value, str) or not value.strip() or len(value) > 200 or not value.isprintable():
                raise UsageError(f"--{name.replace('_', '-')} {value!r}: expected printable text of 1-200 characters")
        # ASCII digits only (\d takes any script's: "١.٢"), MINOR and PATCH at most 999: ONNX's integer is
        # MAJOR * 10^6 + MINOR * 10^3 + PATCH, and 0.1000.0 would be 1.0.0's 1000000
        if not re.fullmatch(r"[0-9]{1,4}(\.[0-9]{1,3}){0,2}", self.model_version):
            raise UsageError(
                f"--model-version {self.model_version!r}: expected MAJOR[.MINOR[.PATCH]] in ASCII digits, MINOR and "
                "PATCH at most 999, e.g. 1.2.0"
            )

    @property
    def onnx_model_version(self) -> int:
        """ONNX's ``model_version`` is an integer: MAJOR * 10^6 + MINOR * 10^3 + PATCH."""
        parts = [int(p) for p in self.model_version.split(".")] + [0, 0]
        return parts[0] * 1_000_000 + parts[1] * 1_000 + parts[2]


DEFAULT_IDENTITY = ArtifactIdentity()


@dataclass(frozen=True)
class ArtifactSpec:
    """One artifact of an export."""

    key: str
    filename: str
    format: ArtifactFormat
    kind: ArtifactKind
    inputs: tuple[TensorSpec, ...]
    outputs: tuple[TensorSpec, ...]
    target: str
    description: str
    states: tuple[TensorSpec, ...] = field(default_factory=tuple)

    @property
    def split_window(self) -> bool:
        """Whether the window is held as two fp16 states, high and low halves."""
        return WINDOW_STATE_LOW in self.states

    def with_one_window_state(self) -> ArtifactSpec:
        """The stateful model as release 0.2.0 exported it: the window in one fp16 state (its ``validate``
        bound is ``_STATE_FP16``)."""
        return replace(self, states=tuple(s for s in self.states if s != WINDOW_STATE_LOW))


COREML_WINDOW = ArtifactSpec(
    "coreml_window",
    "SmartPoser.mlpackage",
    ArtifactFormat.COREML,
    ArtifactKind.WINDOW,
    (WINDOW_IN,),
    (JOINTS_ALL, DISTANCE_ALL),
    "iOS16",
    "SmartPoser arm pose: a 125-frame window in, every frame's joints and corrected UWB distance out",
)
COREML_STATEFUL = ArtifactSpec(
    "coreml_streaming",
    "SmartPoserStreaming.mlpackage",
    ArtifactFormat.COREML,
    ArtifactKind.STREAMING_STATEFUL,
    (FRAME_IN,),
    (JOINTS_ONE, DISTANCE_ONE),
    "iOS18",
    "SmartPoser streaming: one 25 Hz frame in, the pose of frame n-5 out; the 125-frame window is a Core ML state",
    states=(WINDOW_STATE, WINDOW_STATE_LOW),
)
COREML_STATELESS = ArtifactSpec(
    "coreml_streaming_stateless",
    "SmartPoserStreamingStateless.mlpackage",
    ArtifactFormat.COREML,
    ArtifactKind.STREAMING_STATELESS,
    (FRAME_IN, WINDOW_STATE_IN),
    (JOINTS_ONE, DISTANCE_ONE, WINDOW_STATE_OUT),
    "iOS16",
    "SmartPoser streaming for iOS 16/17: one frame and the previous window in, the pose of frame n-5 and the new "
    "window out",
)
ONNX_WINDOW = ArtifactSpec(
    "onnx_window",
    "smartposer.onnx",
    ArtifactFormat.ONNX,
    ArtifactKind.WINDOW,
    (_batch(WINDOW_IN),),
    (_batch(JOINTS_ALL), _batch(DISTANCE_ALL)),
    f"opset{ONNX_OPSET}",
    COREML_WINDOW.description,
)
ONNX_STREAMING = ArtifactSpec(
    "onnx_streaming",
    "smartposer_streaming.onnx",
    ArtifactFormat.ONNX,
    ArtifactKind.STREAMING_STATELESS,
    (_batch(FRAME_IN), _batch(WINDOW_STATE_IN)),
    (_batch(JOINTS_ONE), _batch(DISTANCE_ONE), _batch(WINDOW_STATE_OUT)),
    f"opset{ONNX_OPSET}",
    "SmartPoser streaming: one frame and the previous window in (per stream, dynamic batch), the pose of frame n-5 "
    "and the new window out",
)
ORT_WINDOW = ArtifactSpec(
    "ort_window",
    "smartposer.ort",
    ArtifactFormat.ORT,
    ArtifactKind.WINDOW,
    ONNX_WINDOW.inputs,
    ONNX_WINDOW.outputs,
    ONNX_WINDOW.target,
    ONNX_WINDOW.description,
)
ORT_STREAMING = ArtifactSpec(
    "ort_streaming",
    "smartposer_streaming.ort",
    ArtifactFormat.ORT,
    ArtifactKind.STREAMING_STATELESS,
    ONNX_STREAMING.inputs,
    ONNX_STREAMING.outputs,
    ONNX_STREAMING.target,
    ONNX_STREAMING.description,
)

ARTIFACTS: tuple[ArtifactSpec, ...] = (
    COREML_WINDOW,
    COREML_STATEFUL,
    COREML_STATELESS,
    ONNX_WINDOW,
    ONNX_STREAMING,
    ORT_WINDOW,
    ORT_STREAMING,
)
TARGETS: dict[str, tuple[ArtifactSpec, ...]] = {
    "coreml": (COREML_WINDOW, COREML_STATEFUL, COREML_STATELESS),
    "onnx": (ONNX_WINDOW, ONNX_STREAMING),
    "ort": (ORT_WINDOW, ORT_STREAMING),
}
PRECISIONS: tuple[Precision, ...] = tuple(Precision)

WEIGHTS_FILENAME = "weights.npz"


def artifact_metadata() -> dict[str, str]:
    """The reverse-DNS keys every artifact carries (layout facts plus the toolkit version)."""
    meta = layout.layout_metadata()
    meta[layout.METADATA_PREFIX + "toolkit_version"] = __version__
    return meta


#: fp16 spacing bound for values stored in float16 that lie within [-2, 2] (rotation entries, distance /
#: arm span, accelerations / 30 below 60 m/s^2): half a unit in the last place of 2.0 is 2^-10.
FP16_STORAGE_TOLERANCE = 2.0**-10

#: 2 mm at the 1.7 m report span: no Core ML bound may be looser (a conversion that moves a joint by 2 mm fails)
COREML_MAX_BOUND = 2e-3 / REPORT_ARM_SPAN_M

#: Core ML bounds (arm-span units) per precision, artifact kind and output: (max, p99) of the absolute error
#: against runtime_ref, both gated. Measured with ``smartposer validate --precision`` (the Core ML
#: program interpreter, the shipped checkpoint, random windows and streams of three seeds plus a simulated
#: wearer), max in mm at a 1.7 m span: window 0.004, stateless streaming 0.001, stateful streaming (window in
#: two fp16 states) 0.002; distance 0.000 (p99 0.000 everywhere). Every program computes in fp32 at both
#: precisions (``coreml_export``: every fp16 choice was measured to move the pose), so every artifact shares
#: the fp32 bound of the ONNX ones (1e-5 spans, 0.017 mm): a conversion error of 2 mm fails, and so does one
#: of 0.02 mm.
_FP32_PAIR = (FP32_TOLERANCE, FP32_TOLERANCE)
_FP32_BOUNDS = {"joints": _FP32_PAIR, "distance": _FP32_PAIR}
COREML_TOLERANCES: dict[str, dict[str, dict[str, tuple[float, float]]]] = {
    precision: {kind: _FP32_BOUNDS for kind in ("window", "streaming_stateless", "streaming_stateful")}
    for precision in ("fp32", "mixed")
}
#: An 0.2.0 export's stateful model (one fp16 window state), as validate still checks it: 2x the measured
#: joints 0.665 / 0.115 mm, distance 0.208 / 0.169 mm (max / p99).
_STATE_FP16 = {"joints": (7.8e-4, 1.4e-4), "distance": (2.5e-4, 2.0e-4)}


def _bounds(spec: ArtifactSpec, precision: str, output: str) -> tuple[float, float]:
    if spec.format != "coreml" or output == "window_out":  # the stateless window travels in fp32 at every precision
        return _FP32_PAIR
    if spec.kind == ArtifactKind.STREAMING_STATEFUL and not spec.split_window:
        return _STATE_FP16[output]
    return COREML_TOLERANCES[precision][spec.kind][output]


def tolerance(spec: ArtifactSpec, precision: str, output: str) -> float:
    """The parity bound on the max abs error of one output of one artifact, arm-span units (window_out: feature
    units)."""
    return _bounds(spec, precision, output)[0]


def tolerance_p99(spec: ArtifactSpec, precision: str, output: str) -> float:
    """The parity bound on the 99th percentile of the abs error (gated with ``tolerance``)."""
    return _bounds(spec, precision, output)[1]
