"""A recording as the model sees it: calibrate from its two phases, assemble the streams onto the 25 Hz
clock, and build feature frames, exactly as a live app does (``calibration``, ``assembler``, ``features``)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .assembler import AssembledFrame, FrameAssembler, assemble_streams
from .calibration import Calibration, calibrate
from .enums import Phase, SampleKind
from .errors import InputError, RecordingError
from .features import build_frames
from .recording import Recording


@dataclass
class ProcessedRecording:
    """Frames after the T-pose, from the first with a UWB reading on."""

    source: str
    wearer: str
    arm_span_m: float
    calibration: Calibration
    t: np.ndarray  # (T,) frame times
    features: np.ndarray  # (T, 25)
    usable: np.ndarray  # (T,) bool: watch and UWB fresh (FrameAssembler rules)
    raw_distance_m: np.ndarray  # (T,) held UWB distance
    gt_joints_m: np.ndarray | None  # (T, 3, 3)
    gt_distance_m: np.ndarray | None  # (T,)
    family: np.ndarray | None  # (T,)
    gt_phone_m: np.ndarray | None = None  # (T, 3), in the frame of gt_joints_m

    @property
    def true_joints_m(self) -> np.ndarray:
        """``gt_joints_m``, for code that trains or scores on it: a recording without it is refused by name."""
        if self.gt_joints_m is None:
            raise RecordingError(f"{self.source}: no 'gt_joints_m'; training and evaluation need ground truth")
        return self.gt_joints_m

    @property
    def true_distance_m(self) -> np.ndarray:
        """``gt_distance_m``, refused by name where it is missing (as ``true_joints_m``)."""
        if self.gt_distance_m is None:
            raise RecordingError(f"{self.source}: no 'gt_distance_m'; training and evaluation need ground truth")
        return self.gt_distance_m


def frame_features(frames: list[AssembledFrame], calibration: Calibration, arm_span: float) -> np.ndarray:
    """Assembled frames (each with a UWB distance) -> calibrated (N, 25) feature frames."""
    R_p, R_w, a_p, a_w = calibration.apply(
        np.stack([f.phone_quat for f in frames]),
        np.stack([f.phone_acc_g for f in frames]),
        np.stack([f.watch_quat for f in frames]),
        np.stack([f.watch_acc_g for f in frames]),
    )
    return build_frames(R_p, R_w, a_p, a_w, np.array([f.distance_m for f in frames]), arm_span)


def calibration_of(rec: Recording) -> Calibration:
    def within(t: np.ndarray, span: np.ndarray) -> np.ndarray:
        return (t >= span[0]) & (t <= span[1])

    ps, ws = within(rec.phone_t, rec.calib_still), within(rec.watch_t, rec.calib_still)
    pt, wt = within(rec.phone_t, rec.calib_tpose), within(rec.watch_t, rec.calib_tpose)
    try:
        return calibrate(
            rec.phone_quat[ps],
            rec.phone_acc_g[ps],
            rec.watch_quat[ws],
            rec.watch_acc_g[ws],
            rec.phone_quat[pt],
            rec.watch_quat[wt],
        )
    except InputError as exc:
        raise RecordingError(f"{rec.source}: calibration failed: {exc}") from None


def process_recording(rec: Recording, assembler: FrameAssembler | None = None) -> ProcessedRecording:
    cal = calibration_of(rec)
    frames = assemble_streams(
        (rec.phone_t, rec.phone_quat, rec.phone_acc_g),
        (rec.watch_t, rec.watch_quat, rec.watch_acc_g),
        (rec.uwb_t, rec.uwb_distance_m),
        rec.watch_arrival_t,
        rec.uwb_arrival_t,
        assembler,
    )
    t = np.array([f.t for f in frames])
    start = rec.calib_tpose[1]
    have_uwb = np.array([np.isfinite(f.distance_m) for f in frames])
    keep = (t > start) & have_uwb & np.maximum.accumulate(have_uwb)
    idx = np.flatnonzero(keep)
    if idx.size == 0:
        raise RecordingError(f"{rec.source}: no frame after the T-pose phase has a UWB reading")
    sel = [frames[i] for i in idx]
    raw = np.array([f.distance_m for f in sel])
    feats = frame_features(sel, cal, rec.arm_span_m)
    # frames are phone samples in order, so frame k is phone sample k
    phone_index = np.searchsorted(rec.phone_t, t[idx])
    return ProcessedRecording(
        source=rec.source,
        wearer=rec.wearer,
        arm_span_m=rec.arm_span_m,
        calibration=cal,
        t=t[idx],
        features=feats,
        usable=np.array([f.usable for f in sel]),
        raw_distance_m=raw,
        gt_joints_m=None if rec.gt_joints_m is None else rec.gt_joints_m[phone_index],
        gt_distance_m=None if rec.gt_distance_m is None else rec.gt_distance_m[phone_index],
        family=None if rec.family is None else rec.family[phone_index],
        gt_phone_m=None if rec.gt_phone_m is None else rec.gt_phone_m[phone_index],
    )


def live_frames(
    rec: Recording, calibration: Calibration, start: float, assembler: FrameAssembler | None = None
) -> tuple[list[AssembledFrame], np.ndarray]:
    """What a live app computes from the samples after ``start`` (the end of the T-pose): frames assembled
    from those samples only, then those with a UWB reading and fresh streams, calibrated into features.

    Returns the used frames and their (N, 25) features. The Swift ``SmartPoserSession`` and the live
    receiver follow the same rules; their tests compare against this.
    """
    sp, sw, su = rec.phone_t >= start, rec.watch_t >= start, rec.uwb_t >= start
    frames = assemble_streams(
        (rec.phone_t[sp], rec.phone_quat[sp], rec.phone_acc_g[sp]),
        (rec.watch_t[sw], rec.watch_quat[sw], rec.watch_acc_g[sw]),
        (rec.uwb_t[su], rec.uwb_distance_m[su]),
        None if rec.watch_arrival_t is None else rec.watch_arrival_t[sw],
        None if rec.uwb_arrival_t is None else rec.uwb_arrival_t[su],
        assembler,
    )
    used = [f for f in frames if np.isfinite(f.distance_m) and f.usable]
    if not used:
        raise RecordingError(f"{rec.source}: no usable frame after t = {start} s")
    return used, frame_features(used, calibration, rec.arm_span_m)


@dataclass(frozen=True)
class SampleEvent:
    """One raw sample as the phone receives it: when it arrived, which stream, its values and its phase."""

    arrival: float
    kind: SampleKind
    t: float
    quat: np.ndarray | None = None  # x, y, z, w
    acc_g: np.ndarray | None = None
    distance_m: float | None = None  # None: no reading (NaN in the recording)
    phase: Phase = Phase.LIVE  # IDLE: between and before the calibration phases


def recording_events(rec: Recording, start: float = -np.inf, end: float = np.inf) -> list[SampleEvent]:
    """A recording's samples with timestamps in [start, end), in arrival order (phone before watch before
    UWB at equal arrival times), each tagged with its calibration phase. The one source of the event
    streams that ``smartposer replay`` sends and the Swift fixtures replay."""

    def phase(t: float) -> Phase:
        if rec.calib_still[0] <= t <= rec.calib_still[1]:
            return Phase.STILL
        if rec.calib_tpose[0] <= t <= rec.calib_tpose[1]:
            return Phase.TPOSE
        return Phase.LIVE if t > rec.calib_tpose[1] else Phase.IDLE

    ev: list[tuple[float, int, SampleEvent]] = []
    for k, t in enumerate(rec.phone_t):
        if start <= t < end:
            ev.append(
                (
                    float(t),
                    0,
                    SampleEvent(
                        float(t), SampleKind.PHONE, float(t), rec.phone_quat[k], rec.phone_acc_g[k], phase=phase(t)
                    ),
                )
            )
    arr_w = rec.watch_arrival_t if rec.watch_arrival_t is not None else rec.watch_t
    for k, t in enumerate(rec.watch_t):
        if start <= t < end:
            ev.append(
                (
                    float(arr_w[k]),
                    1,
                    SampleEvent(
                        float(arr_w[k]),
                        SampleKind.WATCH,
                        float(t),
                        rec.watch_quat[k],
                        rec.watch_acc_g[k],
                        phase=phase(t),
                    ),
                )
            )
    arr_u = rec.uwb_arrival_t if rec.uwb_arrival_t is not None else rec.uwb_t
    for k, t in enumerate(rec.uwb_t):
        if start <= t < end:
            d = rec.uwb_distance_m[k]
            ev.append(
                (
                    float(arr_u[k]),
                    2,
                    SampleEvent(
                        float(arr_u[k]),
                        SampleKind.UWB,
                        float(t),
                        distance_m=None if np.isnan(d) else float(d),
                        phase=phase(t),
                    ),
                )
            )
    ev.sort(key=lambda e: (e[0], e[1]))
    return [e[2] for e in ev]
