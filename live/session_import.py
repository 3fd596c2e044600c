"""``smartposer import``: a session log (``runtime_ref.session_log``) -> a recording (``runtime_ref.recording``),
with ground truth from a motion-capture take aligned to the devices' clock from the data itself.

Without a take the recording has the sensor streams and the calibration spans only (for ``view``,
``replay``); with one (``--mocap``: a ``.bvh`` or ``.npz`` take, ``simulator.mocap``) it also has what
``train --data`` and ``evaluate --data`` need:

* **Offset** (device time = take time + offset): the watch's user-acceleration magnitude (Core Motion
  removes gravity; the magnitude does not depend on how the watch sits on the wrist) against the take's
  wrist acceleration magnitude (the watch's point, 6 Hz low-pass, second differences), by normalised
  cross-correlation: first over every offset on the 25 Hz grid (FFT), then within two grid steps on the
  watch's own timestamps at a quarter of the take's frame, the peak refined by a parabola. The T-pose
  checks it: when the take holds one (left arm straight out to the side for ``TPOSE_MIN_S``), the offset
  it implies (its middle against the middle of the session's ``tpose`` phase) must agree within
  ``TPOSE_AGREE_S``.
* **Refused** (``AlignmentError``, nothing written): a correlation peak below ``MIN_CORRELATION``, a peak
  that does not stand out from the best offset more than ``AMBIGUOUS_S`` away by ``MIN_MARGIN`` (when there
  is no T-pose to decide), a T-pose that contradicts the acceleration, a take that overlaps the session's
  motion for less than ``MIN_OVERLAP_S``, or one that starts after the session's T-pose ended.
* **Ground truth**: each phone sample gets the take frame nearest to it (the offset is used to the nearest
  take frame, no interpolation, as the simulator takes one frame): ``gt_joints_m`` the left shoulder, elbow
  and wrist in the shoulder-origin body frame (``trajectories.body_joints``), ``gt_distance_m`` the distance
  between where the simulator puts the phone (the left front pocket) and the watch (the back of the left
  wrist) on that frame (``trajectories``' placement: an estimate; a take with markers on the devices would
  measure it). Phone samples before the take began are calibration frames (never scored) and get its first
  frame; the session is cut where the take ends.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from smartposer.runtime_ref.errors import AlignmentError, SessionLogError, UsageError
from smartposer.runtime_ref.files import check_replaceable
from smartposer.runtime_ref.layout import GRAVITY_M_S2, RATE_HZ
from smartposer.runtime_ref.recording import FAMILIES, Recording, load_recording
from smartposer.runtime_ref.session_log import PHASES, SessionLog, Stream, read_session_log

log = logging.getLogger(__name__)

MAX_BAD_FRACTION = 0.01  # more bad sample lines than this and the session is refused
MIN_CORRELATION = 0.5
MIN_MARGIN = 0.15
AMBIGUOUS_S = 1.5
TPOSE_AGREE_S = 1.5
TPOSE_MIN_S = 1.0
TPOSE_MAX_ANGLE_DEG = 25.0
MIN_OVERLAP_S = 20.0
LOWPASS_HZ = 6.0
SYNC_LEAD_S = 1.0  # the sync signal starts this long before the T-pose phase (the devices are on by then)


@dataclass
class Alignment:
    offset_s: float  # device time - take time, to a quarter take frame
    used_offset_s: float  # to the nearest take frame: what the ground truth is sampled with
    correlation: float  # normalised cross-correlation at the peak
    next_best: float  # the best more than AMBIGUOUS_S away
    next_best_offset_s: float
    tpose_offset_s: float | None  # the offset the T-pose implies, if the take holds one
    frame_s: float  # one take frame

    def describe(self) -> str:
        tpose = (
            "no T-pose in the take"
            if self.tpose_offset_s is None
            else f"the T-pose agrees within {abs(self.tpose_offset_s - self.offset_s):.2f} s"
        )
        return (
            f"offset {self.offset_s:.4f} s (device time - take time; used {self.used_offset_s:.4f} s, one take frame "
            f"= {self.frame_s * 1000:.1f} ms); confidence: correlation {self.correlation:.2f}, next best "
            f"{self.next_best:.2f} at {self.next_best_offset_s:.2f} s; {tpose}"
        )


@dataclass
class ImportResult:
    path: Path
    recording: Recording
    log: SessionLog
    alignment: Alignment | None
    cropped_s: float  # seconds of the session after the take's end, left out


# ------------------------------------------------------------------------------------------ session -> streams


def _sorted(s: Stream, name: str, where: str) -> tuple[np.ndarray, int]:
    """Indices of the stream in time order without repeated timestamps (the first kept), and how many repeated."""
    order = np.argsort(s.t, kind="stable")
    t = s.t[order]
    keep = np.ones(len(t), bool)
    keep[1:] = np.diff(t) > 0
    return order[keep], int((~keep).sum())


def _span(log_: SessionLog, phase: str) -> np.ndarray:
    code = PHASES.index(phase)
    t = np.concatenate([log_.phone.t[log_.phone.phase == code], log_.watch.t[log_.watch.phase == code]])
    if len(t) < 2 or not t.max() > t.min():
        raise SessionLogError(
            f"{log_.source}: no samples of the '{phase}' calibration phase (the app must tag them; "
            f"docs/collect.md, calibration poses)"
        )
    return np.array([t.min(), t.max()])


def _column(values: np.ndarray | None, name: str, where: str) -> np.ndarray:
    """A stream's column the recording needs (the reader fills it for that kind; a log built otherwise may not)."""
    if values is None:
        raise SessionLogError(f"{where}: no {name} samples")
    return values


def session_recording(log_: SessionLog, wearer: str = "") -> Recording:
    """The session's streams as a recording without ground truth: each stream in time order (repeated
    timestamps dropped), the calibration spans from the samples tagged ``still`` and ``tpose``, arrival times
    on the devices' clock (the recorder's arrival minus the median phone delay, never before the sample)."""
    where = log_.source
    for name, s, need in (("phone", log_.phone, 2), ("watch", log_.watch, 2), ("uwb", log_.uwb, 1)):
        if len(s) < need:
            raise SessionLogError(f"{where}: {len(s)} {name} samples; a session needs at least {need}")
    ip, rp = _sorted(log_.phone, "phone", where)
    iw, rw = _sorted(log_.watch, "watch", where)
    iu, ru = _sorted(log_.uwb, "uwb", where)
    if rp + rw + ru:
        log.info("%s: %d repeated timestamps dropped", where, rp + rw + ru)
    delay = float(np.median(log_.phone.rx - log_.phone.t))
    w, u = log_.watch, log_.uwb
    rec = Recording(
        arm_span_m=log_.arm_span,
        phone_t=log_.phone.t[ip],
        phone_quat=_column(log_.phone.quat, "phone quat", where)[ip],
        phone_acc_g=_column(log_.phone.acc_g, "phone acc_g", where)[ip],
        watch_t=w.t[iw],
        watch_quat=_column(w.quat, "watch quat", where)[iw],
        watch_acc_g=_column(w.acc_g, "watch acc_g", where)[iw],
        uwb_t=u.t[iu],
        uwb_distance_m=_column(u.distance_m, "uwb distance_m", where)[iu],
        calib_still=_span(log_, "still"),
        calib_tpose=_span(log_, "tpose"),
        watch_arrival_t=np.maximum(w.rx[iw] - delay, w.t[iw]),
        uwb_arrival_t=np.maximum(u.rx[iu] - delay, u.t[iu]),
        wearer=wearer or str(log_.header.get("wearer", "")) or Path(where).stem,
        source=where,
    )
    return rec


def read_checked(path: Path, partial: bool = False) -> SessionLog:
    """The session log, refused when it was cut short (unless ``partial``) or has too many bad lines."""
    log_ = read_session_log(path)
    if not log_.complete and not partial:
        raise SessionLogError(
            f"{path}: truncated after line {log_.lines} (no end line: the recording stopped before the "
            f"session ended); pass --partial to import the {log_.samples} samples before it"
        )
    if log_.over_limit and not partial:
        raise SessionLogError(
            f"{path}: the recorder dropped {log_.over_limit} samples at its size limit (end line's over_limit: "
            f"the session is cut short); pass --partial to import the {log_.samples} samples before them"
        )
    bad = sum(log_.dropped.values())
    if bad > MAX_BAD_FRACTION * max(log_.lines, 1):
        raise SessionLogError(
            f"{path}: {bad} of {log_.lines} lines are bad (more than {MAX_BAD_FRACTION:.0%}); first: {log_.first_bad}"
        )
    return log_


# ------------------------------------------------------------------------------------------------- the take


def _devices(take):
    """(phone, watch) world positions (N, 3) on the take's frames, by the simulator's placement, and the body
    frames (N, 3, 3). Slow for a long take (the forearm's frames are derived frame by frame): made once."""
    from smartposer.training.simulator.kinematics import body_frame
    from smartposer.training.simulator.trajectories import (
        PHONE_ALONG_THIGH,
        PHONE_FRONT_M,
        WATCH_OUT_M,
        complete_orientations,
    )

    m = complete_orientations(take)
    j = m.joints
    R_thigh, R_fore = m.orientations["left_thigh"], m.orientations["left_forearm"]
    thigh = np.linalg.norm(j["left_hip"] - j["left_knee"], axis=1)
    local = np.stack([np.full_like(thigh, PHONE_FRONT_M), np.zeros_like(thigh), -PHONE_ALONG_THIGH * thigh], -1)
    phone = j["left_hip"] + np.einsum("tij,tj->ti", R_thigh, local)
    watch = j["left_wrist"] + np.einsum("tij,j->ti", R_fore, np.array([0.0, 0.0, WATCH_OUT_M]))
    return phone, watch, body_frame(m)[1]


def _acc_magnitude(p: np.ndarray, rate: float) -> np.ndarray:
    """|second difference| of positions (N, 3) in g, after a zero-phase 6 Hz low-pass."""
    from scipy.signal import butter, filtfilt

    if LOWPASS_HZ < rate / 2 and len(p) > 12:
        b, a = butter(2, LOWPASS_HZ / (rate / 2))
        p = filtfilt(b, a, p, axis=0)
    acc = np.gradient(np.gradient(p, 1 / rate, axis=0), 1 / rate, axis=0)
    return np.linalg.norm(acc, axis=1) / GRAVITY_M_S2


def take_tpose(take, R_body: np.ndarray) -> tuple[float, float] | None:
    """(start, end) take time of the longest stretch (at least ``TPOSE_MIN_S``) with the left upper arm and
    forearm both within ``TPOSE_MAX_ANGLE_DEG`` of the body's left, or None."""
    from smartposer.training.simulator.trajectories import body_joints

    j = body_joints(take, R_body)
    cos = np.cos(np.radians(TPOSE_MAX_ANGLE_DEG))

    def left(v):
        return v[:, 1] / np.maximum(np.linalg.norm(v, axis=1), 1e-9)

    ok = (left(j[:, 1] - j[:, 0]) > cos) & (left(j[:, 2] - j[:, 1]) > cos)
    best, start = (0, 0), None
    for k, v in enumerate(np.append(ok, False)):
        if v and start is None:
            start = k
        elif not v and start is not None:
            if k - start > best[1] - best[0]:
                best = (start, k)
            start = None
    if (best[1] - best[0]) / take.rate_hz < TPOSE_MIN_S:
        return None
    return best[0] / take.rate_hz, (best[1] - 1) / take.rate_hz


def _ncc_all_lags(x: np.ndarray, y: np.ndarray, min_overlap: int) -> tuple[np.ndarray, np.ndarray]:
    """Normalised cross-correlation of x (n,) against y (m,) at every lag L (y index = x index + L) where they
    overlap by at least ``min_overlap`` samples: (lags, ncc)."""
    n, m = len(x), len(y)
    size = 1 << int(np.ceil(np.log2(n + m)))
    sxy_full = np.fft.irfft(np.fft.rfft(y, size) * np.conj(np.fft.rfft(x, size)), size)
    lags = np.arange(-(n - 1), m)
    sxy = sxy_full[lags % size]
    lo, hi = np.maximum(0, -lags), np.minimum(n, m - lags)  # overlap of x indices [lo, hi)
    k = hi - lo
    cx, cx2 = np.concatenate([[0], np.cumsum(x)]), np.concatenate([[0], np.cumsum(x * x)])
    cy, cy2 = np.concatenate([[0], np.cumsum(y)]), np.concatenate([[0], np.cumsum(y * y)])
    valid = k >= min_overlap
    lags, lo, hi, k, sxy = lags[valid], lo[valid], hi[valid], k[valid], sxy[valid]
    sx, sx2 = cx[hi] - cx[lo], cx2[hi] - cx2[lo]
    sy, sy2 = cy[hi + lags] - cy[lo + lags], cy2[hi + lags] - cy2[lo + lags]
    den = np.sqrt(np.maximum(sx2 - sx * sx / k, 1e-12) * np.maximum(sy2 - sy * sy / k, 1e-12))
    return lags, (sxy - sx * sy / k) / den


def _ncc(a: np.ndarray, b: np.ndarray) -> float:
    a, b = a - a.mean(), b - b.mean()
    return float(a @ b / max(np.sqrt((a @ a) * (b @ b)), 1e-12))


def align(rec: Recording, take, devices=None) -> Alignment:
    """The offset between the devices' clock and the take (module docstring), or ``AlignmentError``.
    ``devices``: ``_devices(take)``, if already made."""
    where = f"{rec.source} against {take.source}"
    rate = float(take.rate_hz)
    phone_w, watch_w, R_body = _devices(take) if devices is None else devices
    mag = _acc_magnitude(watch_w, rate)
    take_t = np.arange(len(mag)) / rate
    start = rec.calib_tpose[0] - SYNC_LEAD_S
    sel = rec.watch_t >= start
    wt, wa = rec.watch_t[sel], np.linalg.norm(rec.watch_acc_g[sel], axis=1)
    if len(wt) < MIN_OVERLAP_S * RATE_HZ / 2:
        raise AlignmentError(
            f"{where}: {len(wt)} watch samples from the T-pose on; too few to align (need {MIN_OVERLAP_S:g} s)"
        )
    h = 1.0 / RATE_HZ
    grid = np.arange(wt[0], wt[-1], h)
    x = np.interp(grid, wt, wa)
    y = np.interp(np.arange(0, take_t[-1], h), take_t, mag)
    min_overlap = int(min(MIN_OVERLAP_S / h, 0.5 * len(x)))
    if len(y) < min_overlap:
        raise AlignmentError(
            f"{where}: the take is {take_t[-1]:.1f} s long; it must overlap the session for {MIN_OVERLAP_S:g} s"
        )
    lags, ncc = _ncc_all_lags(x, y, min_overlap)
    offsets = grid[0] - lags * h  # device time - take time
    tpose = take_tpose(take, R_body)
    tpose_offset = None if tpose is None else float(rec.calib_tpose.mean() - np.mean(tpose))
    if tpose_offset is not None:
        near = np.abs(offsets - tpose_offset) <= TPOSE_AGREE_S + 2 * h
        if not near.any():
            raise AlignmentError(
                f"{where}: the take's T-pose implies an offset of {tpose_offset:.2f} s, where the take does not "
                f"overlap the session for {MIN_OVERLAP_S:g} s"
            )
        best_global = int(np.argmax(ncc))
        i = int(np.flatnonzero(near)[np.argmax(ncc[near])])
        if ncc[best_global] > ncc[i] + MIN_MARGIN and abs(offsets[best_global] - tpose_offset) > TPOSE_AGREE_S:
            raise AlignmentError(
                f"{where}: the acceleration matches best at an offset of {offsets[best_global]:.2f} s "
                f"(correlation {ncc[best_global]:.2f}) but the T-pose says {tpose_offset:.2f} s; not aligned"
            )
    else:
        i = int(np.argmax(ncc))
    far = np.abs(offsets - offsets[i]) > AMBIGUOUS_S
    j = int(np.flatnonzero(far)[np.argmax(ncc[far])]) if far.any() else i
    next_best, next_off = (float(ncc[j]), float(offsets[j])) if far.any() else (float("nan"), float("nan"))
    # fine: on the watch's own timestamps, a quarter take frame apart, within two grid steps
    step = 1.0 / (4 * rate)
    cands = offsets[i] + np.arange(-2 * h, 2 * h + step / 2, step)
    fine = []
    for o in cands:
        inside = (wt - o >= 0) & (wt - o <= take_t[-1])
        fine.append(_ncc(wa[inside], np.interp(wt[inside] - o, take_t, mag)) if inside.sum() > 10 else -1.0)
    f = np.array(fine)
    k = int(np.argmax(f))
    offset = float(cands[k])
    if 0 < k < len(f) - 1:
        den = f[k - 1] - 2 * f[k] + f[k + 1]
        if den < 0:
            offset += float(0.5 * (f[k - 1] - f[k + 1]) / den * step)
    peak = float(f[k])
    if peak < MIN_CORRELATION:
        raise AlignmentError(
            f"{where}: no clear match: the best correlation of the watch's and the take's wrist acceleration "
            f"is {peak:.2f} (need {MIN_CORRELATION}); is it the same session?"
        )
    if tpose_offset is None and far.any() and peak - next_best < MIN_MARGIN:
        raise AlignmentError(
            f"{where}: ambiguous: correlation {peak:.2f} at {offset:.2f} s and {next_best:.2f} at {next_off:.2f} s, "
            f"and no T-pose in the take to decide"
        )
    if tpose_offset is not None and abs(offset - tpose_offset) > TPOSE_AGREE_S:
        raise AlignmentError(
            f"{where}: the acceleration aligns at {offset:.2f} s but the take's T-pose at {tpose_offset:.2f} s"
        )
    used = round(offset * rate) / rate
    return Alignment(offset, used, peak, next_best, next_off, tpose_offset, 1.0 / rate)


def with_ground_truth(
    rec: Recording, take, al: Alignment, family: str = "daily", devices=None
) -> tuple[Recording, float]:
    """The recording with the take's ground truth on every phone sample, cut where the take ends; returns it
    and the seconds cut."""
    from smartposer.training.simulator.trajectories import body_joints

    where = f"{rec.source} against {take.source}"
    phone_w, watch_w, R_body = _devices(take) if devices is None else devices
    n = take.n_frames
    take_start, take_end = al.used_offset_s, al.used_offset_s + (n - 1) / take.rate_hz
    if take_start > rec.calib_tpose[1]:
        raise AlignmentError(
            f"{where}: the take starts {take_start - rec.calib_tpose[1]:.2f} s after the T-pose ended; "
            f"start motion capture before the T-pose (docs/collect.md)"
        )
    last = rec.phone_t[-1]
    end = min(last, take_end)
    if end - rec.calib_tpose[1] < MIN_OVERLAP_S:
        raise AlignmentError(
            f"{where}: the take covers {max(end - rec.calib_tpose[1], 0):.1f} s after the T-pose (need "
            f"{MIN_OVERLAP_S:g} s)"
        )

    def cut(t, *arrays):
        keep = t <= end
        return [a[keep] if a is not None else None for a in (t, *arrays)]

    phone = cut(rec.phone_t, rec.phone_quat, rec.phone_acc_g)
    watch = cut(rec.watch_t, rec.watch_quat, rec.watch_acc_g, rec.watch_arrival_t)
    uwb = cut(rec.uwb_t, rec.uwb_distance_m, rec.uwb_arrival_t)
    frame = np.clip(
        np.round(phone[0] * take.rate_hz - round(al.used_offset_s * take.rate_hz)).astype(np.int64), 0, n - 1
    )
    joints = body_joints(take, R_body)[frame]
    dist = np.linalg.norm(watch_w - phone_w, axis=1)[frame]
    fam = np.where(phone[0] <= rec.calib_tpose[1], 0, FAMILIES.index(family)).astype(np.int64)
    out = Recording(
        arm_span_m=rec.arm_span_m,
        phone_t=phone[0],
        phone_quat=phone[1],
        phone_acc_g=phone[2],
        watch_t=watch[0],
        watch_quat=watch[1],
        watch_acc_g=watch[2],
        uwb_t=uwb[0],
        uwb_distance_m=uwb[1],
        calib_still=rec.calib_still,
        calib_tpose=rec.calib_tpose,
        watch_arrival_t=watch[3],
        uwb_arrival_t=uwb[2],
        gt_joints_m=joints,
        gt_distance_m=dist,
        family=fam,
        wearer=rec.wearer,
        source=rec.source,
    )
    return out, float(last - end)


def load_take(path: Path):
    """One take (a ``.bvh`` or ``.npz`` file; ``simulator.mocap``), never a folder."""
    from smartposer.training.simulator.mocap import load_motions

    path = Path(path)
    if path.is_dir():
        raise UsageError(f"--mocap {path}: one take (a .bvh or .npz file), not a folder")
    return load_motions(path)[0]


def import_session(
    session: Path,
    out: Path,
    take_path: Path | None = None,
    wearer: str = "",
    family: str = "daily",
    partial: bool = False,
    force: bool = False,
) -> ImportResult:
    """``smartposer import``: the recording ``out/<session name>.npz`` (never over a file that is not one)."""
    if family not in FAMILIES[1:]:
        raise UsageError(f"--family {family!r}: choose one of {', '.join(FAMILIES[1:])}")
    session = Path(session)
    target = Path(out) / (session.stem + ".npz")
    if Path(out).exists() and not Path(out).is_dir():
        raise UsageError(f"--out {out}: exists and is not a folder")
    check_replaceable(target, force, load_recording, "recording", UsageError)
    log_ = read_checked(session, partial)
    rec = session_recording(log_, wearer)
    from smartposer.runtime_ref.recording import validate

    validate(rec)
    al, cropped = None, 0.0
    if take_path is not None:
        take = load_take(take_path)
        devices = _devices(take)
        al = align(rec, take, devices)
        rec, cropped = with_ground_truth(rec, take, al, family, devices)
    rec.save(target)
    return ImportResult(target, rec, log_, al, cropped)
