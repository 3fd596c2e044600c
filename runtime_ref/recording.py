"""Recordings: one ``.npz`` per session, as phone, watch and radio report them; written and read here.

The same reader takes a team's own recordings. Arrays (``N_p`` phone samples, ``N_w`` watch, ``N_u`` UWB):

==========================  ==============  ========================================================
name                        shape           meaning
==========================  ==============  ========================================================
``format``                  ()              the string ``smartposer-recording``
``format_version``          ()              1
``arm_span_m``              ()              the wearer's arm span, metres
``phone_t``                 (N_p,)          seconds, increasing (one clock for all streams)
``phone_quat``              (N_p, 4)        Core Motion attitude quaternion x, y, z, w
``phone_acc_g``             (N_p, 3)        Core Motion user acceleration, device frame, g
``watch_t``/``watch_quat``  (N_w,)/(N_w,4)  the same for the watch
``watch_acc_g``             (N_w, 3)
``uwb_t``                   (N_u,)          seconds, increasing
``uwb_distance_m``          (N_u,)          Nearby Interaction distance, metres; NaN = no reading
``calib_still``             (2,)            start, end time of the side-by-side phase
``calib_tpose``             (2,)            start, end time of the T-pose phase
optional:
``watch_arrival_t``         (N_w,)          when each watch sample reached the phone
``uwb_arrival_t``           (N_u,)
``gt_joints_m``             (N_p, 3, 3)     true shoulder, elbow, wrist at each phone sample, metres,
                                            shoulder-origin body frame
``gt_distance_m``           (N_p,)          true phone-watch distance at each phone sample
``gt_phone_m``              (N_p, 3)        true phone position at each phone sample, metres, in the
                                            frame of ``gt_joints_m`` (training's geometry loss)
``family``                  (N_p,)          int: 0 calibration, 1 daily activity, 2 gross motor, 3 idle
``wearer``                  ()              a wearer id string (for leave-one-wearer-out splits)
==========================  ==============  ========================================================
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .checks import check_arm_span
from .errors import InputError, RecordingError
from .files import atomic_write, read_npz

RECORDING_FORMAT = "smartposer-recording"
RECORDING_VERSION = 1
FAMILIES = ("calibration", "daily", "gross", "idle")
MAX_GAP_S = 1.0  # a phone stream gap longer than this is refused (the paper's 25 Hz stream has none)
#: ground truth farther than this from the shoulder (metres) is not an arm: refused, so that no error
#: figure overflows (1e308 would give inf errors and a page that never draws)
MAX_GT_M = 10.0

_REQUIRED = (
    "arm_span_m",
    "phone_t",
    "phone_quat",
    "phone_acc_g",
    "watch_t",
    "watch_quat",
    "watch_acc_g",
    "uwb_t",
    "uwb_distance_m",
    "calib_still",
    "calib_tpose",
)


@dataclass
class Recording:
    arm_span_m: float
    phone_t: np.ndarray
    phone_quat: np.ndarray
    phone_acc_g: np.ndarray
    watch_t: np.ndarray
    watch_quat: np.ndarray
    watch_acc_g: np.ndarray
    uwb_t: np.ndarray
    uwb_distance_m: np.ndarray
    calib_still: np.ndarray
    calib_tpose: np.ndarray
    watch_arrival_t: np.ndarray | None = None
    uwb_arrival_t: np.ndarray | None = None
    gt_joints_m: np.ndarray | None = None
    gt_distance_m: np.ndarray | None = None
    gt_phone_m: np.ndarray | None = None
    family: np.ndarray | None = None
    wearer: str = ""
    source: str = field(default="<memory>", compare=False)

    def save(self, path: str | os.PathLike, new_only: bool = False) -> Path:
        """Write the recording atomically. An existing file is replaced only if it is a recording (checked
        at the rename), and with ``new_only`` not at all (one that appeared meanwhile is kept)."""
        data: dict[str, Any] = {"format": np.array(RECORDING_FORMAT), "format_version": np.array(RECORDING_VERSION)}
        for name in self.__dataclass_fields__:
            value = getattr(self, name)
            if name == "source" or value is None:
                continue
            data[name] = np.asarray(value)

        def write(tmp: Path) -> None:
            with open(tmp, "wb") as fh:
                np.savez_compressed(fh, **data)

        return atomic_write(
            path, write, check=load_recording, replaces=load_recording, what="recording", new_only=new_only
        )


def _arr(data: Any, name: str, where: str, shape: tuple[int | None, ...], dtype: type = np.float64) -> np.ndarray:
    if name not in data:
        raise RecordingError(f"{where}: missing array {name!r}")
    a = np.asarray(data[name])
    if a.dtype.kind not in "fiu":
        raise RecordingError(f"{where}: array {name!r} has dtype {a.dtype}, expected numbers")
    if a.ndim != len(shape) or any(w is not None and g != w for g, w in zip(a.shape, shape)):
        want = "(" + ", ".join("N" if w is None else str(w) for w in shape) + ")"
        raise RecordingError(f"{where}: array {name!r} has shape {a.shape}, expected {want}")
    if np.dtype(dtype).kind in "iu" and a.size:  # codes: whole numbers in range, never truncated (3.99 is no 3)
        if a.dtype.kind == "f":
            bad = ~np.isfinite(a) | (a != np.round(a)) | (np.abs(a) > 2**31)
            if bad.any():
                idx = int(np.argmax(bad.reshape(-1)))
                raise RecordingError(
                    f"{where}: array {name!r} holds {a.reshape(-1)[idx]!r} at index {idx}; expected whole numbers"
                )
        elif a.dtype.kind == "u" and a.max() > np.iinfo(np.int64).max:
            raise RecordingError(f"{where}: array {name!r} holds a code beyond int64")
    return a.astype(dtype)


def _finite(a: np.ndarray, name: str, where: str, allow_nan: bool = False) -> None:
    bad = ~np.isfinite(a) if not allow_nan else np.isinf(a)
    if bad.any():
        idx = int(np.argwhere(bad)[0][0])
        raise RecordingError(f"{where}: array {name!r} has {'inf' if allow_nan else 'NaN/inf'} at index {idx}")


def _increasing(t: np.ndarray, name: str, where: str) -> None:
    d = np.diff(t)
    if (d <= 0).any():
        idx = int(np.argmax(d <= 0)) + 1
        raise RecordingError(
            f"{where}: array {name!r} does not increase at index {idx} ({t[idx - 1]:.4f} -> {t[idx]:.4f} s)"
        )


def validate(rec: Recording) -> Recording:
    """Check lengths, values and timestamps; every problem names the file, the array and the index."""
    where = rec.source
    try:
        check_arm_span(rec.arm_span_m, "arm_span_m")
    except InputError as exc:
        raise RecordingError(f"{where}: {exc}") from None
    n_p, n_w, n_u = len(rec.phone_t), len(rec.watch_t), len(rec.uwb_t)
    for name, arr, n, tail in (
        ("phone_quat", rec.phone_quat, n_p, (4,)),
        ("phone_acc_g", rec.phone_acc_g, n_p, (3,)),
        ("watch_quat", rec.watch_quat, n_w, (4,)),
        ("watch_acc_g", rec.watch_acc_g, n_w, (3,)),
        ("uwb_distance_m", rec.uwb_distance_m, n_u, ()),
    ):
        if arr.shape != (n,) + tail:
            raise RecordingError(
                f"{where}: array {name!r} has shape {arr.shape}, expected {(n,) + tail} (one per timestamp)"
            )
    for name in ("phone_t", "phone_quat", "phone_acc_g", "watch_t", "watch_quat", "watch_acc_g", "uwb_t"):
        _finite(getattr(rec, name), name, where)
    _finite(rec.uwb_distance_m, "uwb_distance_m", where, allow_nan=True)
    for name in ("phone_t", "watch_t", "uwb_t"):
        _increasing(getattr(rec, name), name, where)
    if n_p < 2:
        raise RecordingError(f"{where}: array 'phone_t' has {n_p} samples; a recording needs at least 2")
    gaps = np.diff(rec.phone_t)
    if (gaps > MAX_GAP_S).any():
        idx = int(np.argmax(gaps > MAX_GAP_S)) + 1
        raise RecordingError(
            f"{where}: array 'phone_t' has a gap of {gaps[idx - 1]:.2f} s at index {idx} (> {MAX_GAP_S} s)"
        )
    for name in ("phone_quat", "watch_quat"):
        norm = np.linalg.norm(getattr(rec, name), axis=1)
        bad = np.abs(norm - 1) > 1e-2
        if bad.any():
            raise RecordingError(
                f"{where}: array {name!r} is not a unit quaternion at index {int(np.argmax(bad))} (norm "
                f"{norm[bad][0]:.3g})"
            )
    for name, extra, n in (
        ("gt_joints_m", (3, 3), n_p),
        ("gt_distance_m", (), n_p),
        ("gt_phone_m", (3,), n_p),
        ("family", (), n_p),
        ("watch_arrival_t", (), n_w),
        ("uwb_arrival_t", (), n_u),
    ):
        value = getattr(rec, name)
        if value is not None:
            if value.shape != (n,) + extra:
                raise RecordingError(f"{where}: array {name!r} has shape {value.shape}, expected {(n,) + extra}")
            _finite(value, name, where)
    if rec.family is not None:
        unknown = (rec.family < 0) | (rec.family >= len(FAMILIES))
        if unknown.any():
            idx = int(np.argmax(unknown))
            raise RecordingError(
                f"{where}: array 'family' has the unknown code {int(rec.family[idx])} at index {idx} "
                f"(codes: {', '.join(f'{k} {n}' for k, n in enumerate(FAMILIES))})"
            )
    for name in ("gt_joints_m", "gt_distance_m", "gt_phone_m"):
        value = getattr(rec, name)
        if value is not None and value.size and np.abs(value).max() > MAX_GT_M:
            idx = int(np.argmax((np.abs(value) > MAX_GT_M).reshape(len(value), -1).any(axis=1)))
            raise RecordingError(
                f"{where}: array {name!r} at index {idx} is farther than {MAX_GT_M:g} m from the "
                "shoulder; not an arm's ground truth"
            )
    for name in ("calib_still", "calib_tpose"):
        span = getattr(rec, name)
        if span.shape != (2,) or not span[0] < span[1]:
            raise RecordingError(f"{where}: array {name!r} must be (start, end) with start < end, got {span.tolist()}")
    return rec


def load_recording(path: str | os.PathLike) -> Recording:
    path = Path(path)
    where = str(path)
    data = read_npz(path, RecordingError, "recording")
    if str(data.get("format", "")) != RECORDING_FORMAT:
        raise RecordingError(f"{where}: array 'format' missing or not {RECORDING_FORMAT!r}")
    version = data.get("format_version", -1)
    if (
        not (isinstance(version, np.ndarray) and version.shape == () and version.dtype.kind in "iu")
        or int(version) != RECORDING_VERSION
    ):
        raise RecordingError(
            f"{where}: recording format version {data.get('format_version')}, this toolkit reads {RECORDING_VERSION}"
        )
    for name in _REQUIRED:
        if name not in data:
            raise RecordingError(f"{where}: missing array {name!r}")
    rec = Recording(
        arm_span_m=float(_arr(data, "arm_span_m", where, ())),
        phone_t=_arr(data, "phone_t", where, (None,)),
        phone_quat=_arr(data, "phone_quat", where, (None, 4)),
        phone_acc_g=_arr(data, "phone_acc_g", where, (None, 3)),
        watch_t=_arr(data, "watch_t", where, (None,)),
        watch_quat=_arr(data, "watch_quat", where, (None, 4)),
        watch_acc_g=_arr(data, "watch_acc_g", where, (None, 3)),
        uwb_t=_arr(data, "uwb_t", where, (None,)),
        uwb_distance_m=_arr(data, "uwb_distance_m", where, (None,)),
        calib_still=_arr(data, "calib_still", where, (2,)),
        calib_tpose=_arr(data, "calib_tpose", where, (2,)),
        watch_arrival_t=_arr(data, "watch_arrival_t", where, (None,)) if "watch_arrival_t" in data else None,
        uwb_arrival_t=_arr(data, "uwb_arrival_t", where, (None,)) if "uwb_arrival_t" in data else None,
        gt_joints_m=_arr(data, "gt_joints_m", where, (None, 3, 3)) if "gt_joints_m" in data else None,
        gt_distance_m=_arr(data, "gt_distance_m", where, (None,)) if "gt_distance_m" in data else None,
        gt_phone_m=_arr(data, "gt_phone_m", where, (None, 3)) if "gt_phone_m" in data else None,
        family=_arr(data, "family", where, (None,), np.int64) if "family" in data else None,
        wearer=str(data.get("wearer", "")),
        source=where,
    )
    return validate(rec)
