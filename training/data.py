"""Training data: recordings (simulated or a team's own) -> processed frames -> non-overlapping windows.

Wearers are split, never frames: a wearer's sessions are all in one split (the paper's
leave-one-participant-out spirit: no test wearer in training).
"""

from __future__ import annotations

import logging
import os
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Literal, TypeVar, overload

import numpy as np

from smartposer.runtime_ref import layout
from smartposer.runtime_ref.errors import RecordingError
from smartposer.runtime_ref.recording import Recording, load_recording
from smartposer.runtime_ref.recording_pipeline import ProcessedRecording, process_recording

from .simulator.procedural import simulate_session

logger = logging.getLogger(__name__)

#: Default simulated sets: disjoint seed ranges, so no simulated wearer is in two splits.
TRAIN_SEEDS = range(1000, 1036)
VAL_SEEDS = range(2000, 2006)
TEST_SEEDS = range(3000, 3008)
SESSION_S = 150.0

T = TypeVar("T")


@dataclass
class Split:
    name: str
    recordings: list[ProcessedRecording]

    @property
    def frames(self) -> int:
        return sum(len(r.t) for r in self.recordings)


@overload
def processed(recs: list[Recording], drop_failed: Literal[False] = False) -> list[ProcessedRecording]: ...


@overload
def processed(recs: list[Recording], drop_failed: Literal[True]) -> tuple[list[ProcessedRecording], list[str]]: ...


def processed(recs, drop_failed=False):
    """Each recording through the reference pipeline. With ``drop_failed``, (the ones it accepts, a message per
    one it refused) instead of raising on the first refusal."""
    out, dropped = [], []
    for rec in recs:
        if rec.gt_joints_m is None or rec.gt_distance_m is None:
            raise RecordingError(f"{rec.source}: training and evaluation need 'gt_joints_m' and 'gt_distance_m'")
        try:
            out.append(process_recording(rec))
        except RecordingError as exc:
            if not drop_failed:
                raise
            dropped.append(str(exc))
    return (out, dropped) if drop_failed else out


def simulated(seeds, duration_s: float = SESSION_S, extended: bool = False) -> list[Recording]:
    return [simulate_session(int(s), duration_s, extended=extended) for s in seeds]


def _procedural_validation() -> list[Recording]:
    """Validation wearers in both programs: the extended one trained on, and the study's plain one, so that a
    checkpoint is chosen for the study's motions too (a regression there is what the procedural test checks)."""
    return simulated(VAL_SEEDS, extended=True) + simulated(VAL_SEEDS)


def default_validation_set(mocap: bool = True) -> list[Recording]:
    """The default mix's validation recordings alone (``default_training_sets``' second item, in its order),
    without simulating the training sessions: what ``smartposer average --validate`` scores checkpoints on."""
    val = _procedural_validation()
    if mocap:
        from .simulator import mocap_sets as ms

        train_clips, _ = ms.split(ms.clips())
        val += ms.training_sessions(ms.MOCAP_VAL_SEEDS, train_clips=train_clips)
    return val


def default_training_sets(
    mocap: bool = True, val_clips: tuple[str, ...] = ()
) -> tuple[list[Recording], list[Recording], str]:
    """What the shipped checkpoint trains on: (training, validation recordings, a note of their provenance).

    The mix: procedural wearers with the extended arm and posture range, plus motion-capture sessions
    made from the training clips only (``mocap_sets``; the held-out test clips never appear, mirrored or
    not). Validation: other procedural wearers (in the extended and the plain program) and other mocap
    sessions of the training clips. ``val_clips``: validate on mocap sessions of these training clips alone,
    held out of training (``mocap_sets.split_validation``): a choice for new motion, not new sessions.
    """
    if val_clips and not mocap:
        from smartposer.runtime_ref.errors import UsageError

        raise UsageError("--val-clips needs the motion-capture sessions (drop --procedural-only)")
    if mocap:
        from .simulator import mocap_sets as ms

        train_clips, _ = ms.split(ms.clips())
        # names checked before any simulation; validation by clip: those clips' sessions are all of it
        train_clips, val_source = (
            ms.split_validation(train_clips, tuple(val_clips)) if val_clips else (train_clips, train_clips)
        )
    train = simulated(TRAIN_SEEDS, extended=True)
    note = f"procedural simulation (extended range), wearers {TRAIN_SEEDS.start}-{TRAIN_SEEDS.stop - 1} (train), "
    if val_clips:
        val = []
        note += f"{SESSION_S:.0f} s each"
    else:
        val = _procedural_validation()
        note += (
            f"{VAL_SEEDS.start}-{VAL_SEEDS.stop - 1} (validation, extended and plain programs), {SESSION_S:.0f} s each"
        )
    if mocap:
        train += ms.training_sessions(
            ms.MOCAP_TRAIN_SEEDS, train_clips=train_clips, transplant=ms.TRANSPLANT, twist=ms.TWIST
        )
        val += ms.training_sessions(ms.MOCAP_VAL_SEEDS, train_clips=val_source)
        held = f" of the clips {sorted(val_source)}, held out of training" if val_clips else ""
        note += (
            f"; motion capture with simulated sensors: DeepMimic clips {sorted(train_clips)} (held out: "
            f"{list(ms.TEST_CLIPS)}), sessions {ms.MOCAP_TRAIN_SEEDS.start}-{ms.MOCAP_TRAIN_SEEDS.stop - 1} (train), "
            f"{ms.MOCAP_VAL_SEEDS.start}-{ms.MOCAP_VAL_SEEDS.stop - 1} (validation{held}), {ms.SESSION_S:.0f} s each, "
            f"time warp 0.8-1.25x, random heading, mirrored clips, the left arm from another chain in "
            f"{ms.TRANSPLANT:.0%} of the training sessions"
            + (f", the upper body twisted about the spine in {ms.TWIST:.0%}" if ms.TWIST else "")
        )
    return train, val, note


def recording_files(folder: str | os.PathLike) -> list[Path]:
    """The ``.npz`` recordings of ``folder``, sorted: what ``load_dir`` loads and ``windows.FolderWindows`` streams."""
    folder = Path(folder)
    if not folder.is_dir():
        raise RecordingError(f"{folder}: data folder not found")
    files: list[Path] = []
    skipped: list[Path] = []
    for f in sorted(folder.glob("*.npz")):
        (skipped if f.name.startswith(".") else files).append(f)
    if skipped:  # .tmp-*.npz: a write that was killed; hidden files are never recordings we wrote
        logger.warning(
            "%s: ignored %d hidden file(s) (%s%s): leftovers of an interrupted write, not recordings; delete them",
            folder,
            len(skipped),
            skipped[0].name,
            ", ..." if len(skipped) > 1 else "",
        )
    if not files:
        raise RecordingError(f"{folder}: no .npz recordings in the folder")
    return files


def load_dir(folder: str | os.PathLike) -> list[Recording]:
    return [load_recording(f) for f in recording_files(folder)]


def split_keys(items: list[T], wearer: Callable[[T], str], val_fraction: float, seed: int) -> tuple[list[T], list[T]]:
    """(training, validation) items, ``val_fraction`` of the wearers (at least one) held out, drawn by
    ``seed``: one rule for loaded recordings and for files streamed later (``stream.split_files_by_wearer``)."""
    wearers = sorted({wearer(x) for x in items})
    if len(wearers) < 2:
        raise RecordingError(
            f"need recordings of at least 2 wearers to hold one out for validation, got {len(wearers)}"
        )
    rng = np.random.default_rng(seed)
    rng.shuffle(wearers)
    n_val = max(1, int(round(val_fraction * len(wearers))))
    val = set(wearers[:n_val])
    return [x for x in items if wearer(x) not in val], [x for x in items if wearer(x) in val]


def split_by_wearer(recs: list[Recording], val_fraction: float, seed: int) -> tuple[list[Recording], list[Recording]]:
    return split_keys(recs, lambda r: r.wearer or r.source, val_fraction, seed)


def windows(recs: list[ProcessedRecording], window: int, offset: int = 0) -> dict[str, np.ndarray]:
    """Non-overlapping windows (starting ``offset`` frames into each recording), with targets in arm-span units.

    ``phone``: the phone's true position in the joints' frame (the geometry loss's anchor), NaN for a
    recording without ``gt_phone_m`` (a team's own recordings rarely have it; the loss skips those)."""
    feats, joints, dist, phone = [], [], [], []
    for r in recs:
        T = len(r.t)
        for start in range(offset, T - window + 1, window):
            sl = slice(start, start + window)
            feats.append(r.features[sl])
            joints.append(r.true_joints_m[sl].reshape(window, layout.N_OUTPUTS) / r.arm_span_m)
            dist.append(r.true_distance_m[sl] / r.arm_span_m)
            phone.append(np.full((window, 3), np.nan) if r.gt_phone_m is None else r.gt_phone_m[sl] / r.arm_span_m)
    if not feats:
        return {
            "features": np.zeros((0, window, layout.N_FEATURES)),
            "joints": np.zeros((0, window, 9)),
            "distance": np.zeros((0, window)),
            "phone": np.zeros((0, window, 3)),
        }
    return {
        "features": np.stack(feats),
        "joints": np.stack(joints),
        "distance": np.stack(dist),
        "phone": np.stack(phone),
    }


def _write_recordings(out: Path, jobs: list, force: bool, log, note: str = "") -> tuple[list[Path], int, float]:
    """Write ``jobs`` ((path, make) pairs; ``make()`` gives a Recording) into ``out``: refuse a non-folder
    ``out``, and any existing file of those names unless ``force``, before making anything; one line each.
    Returns the paths, the number of phone frames and the seconds taken."""
    import time

    from smartposer.runtime_ref.errors import UsageError
    from smartposer.runtime_ref.files import check_replaceable

    out = Path(out)
    if out.exists() and not out.is_dir():
        raise UsageError(f"--out {out}: exists and is not a folder")
    names = [path for path, _ in jobs]
    clash = [p for p in names if p.exists() or p.is_symlink()]
    if clash and not force:
        raise UsageError(
            f"--out {out}: {clash[0].name} already exists ({len(clash)} of {len(names)}); pass --force to replace"
        )
    for p in clash:  # --force replaces recordings, and only recordings (by content), checked before any is made
        check_replaceable(p, True, load_recording, "recording", UsageError)
    t0, frames = time.perf_counter(), 0
    for k, (path, make) in enumerate(jobs):
        rec = make()
        rec.save(path, new_only=not force)  # checked again at the rename
        frames += len(rec.phone_t)
        log(f"  [{k + 1}/{len(jobs)}] {path} ({len(rec.phone_t)} frames{note})")
    return names, frames, time.perf_counter() - t0


def write_simulated(
    out: Path,
    wearers: int,
    seconds: float,
    seed: int = 0,
    force: bool = False,
    log: Callable[[str], None] = logger.info,
) -> tuple[list[Path], int, float]:
    """``smartposer simulate``: ``wearers`` simulated sessions as recordings in ``out`` (one line each).

    An existing recording is replaced only with ``force``, and only a file we name ``wearer_*.npz``.
    Returns the paths, the number of phone frames and the seconds taken.
    """
    jobs = [
        (Path(out) / f"wearer_{seed + k:05d}.npz", lambda s=seed + k: simulate_session(s, seconds))
        for k in range(wearers)
    ]
    return _write_recordings(out, jobs, force, log)


def write_from_motions(
    out: Path,
    motion_path: Path,
    wearers: int = 1,
    seed: int = 0,
    force: bool = False,
    min_seconds: float = 30.0,
    log: Callable[[str], None] = logger.info,
) -> tuple[list[Path], int, float]:
    """``smartposer simulate --motion``: recordings from motion files (``.bvh``, ``.npz``; a file or a folder),
    or from ``deepmimic`` (every clip pybullet ships). Each motion, for each of ``wearers`` simulated
    wearers: repeated (chained) to at least ``min_seconds``, retargeted to the wearer, behind the calibration
    phases, through the sensor stages. Files are named ``<motion>_<seed>.npz``; existing ones need ``force``."""
    from .simulator.kinematics import chain, lowpass
    from .simulator.mocap import load_motions
    from .simulator.procedural import simulate_motion

    if str(motion_path) == "deepmimic":
        from .simulator import mocap_sets

        motions = list(mocap_sets.clips().values())
    else:
        motions = [lowpass(m, 6.0) for m in load_motions(motion_path)]

    def make(m, s):
        reps = max(1, int(np.ceil(min_seconds / max(m.duration_s + 1.0, 0.5))))
        motion = chain([m] * reps, name=m.name) if reps > 1 else m
        return simulate_motion(motion, s, wearer_id=f"{m.name}-{s}")

    jobs = [
        (
            Path(out) / f"{(m.name or 'motion').replace('/', '_').replace(' ', '_')}_{seed + k:05d}.npz",
            lambda m=m, s=seed + k: make(m, s),
        )
        for m in motions
        for k in range(wearers)
    ]
    return _write_recordings(out, jobs, force, log, ", motion capture with simulated sensors")
