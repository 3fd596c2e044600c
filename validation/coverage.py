"""How much of the arm's and the thigh's range a training set covers: histograms of upper-arm elevation and
thigh pitch, from ``Motion`` objects or ``Recording`` objects.

Why: a model trained on arms that never go above the shoulder, or on a phone whose thigh never leaves the
vertical, fails silently on raised arms or sitting wearers. The two angles are the ones that matter most
for this sensing setup (the watch's reach around the body; the pocket phone's orientation).

* upper-arm elevation: angle of shoulder -> elbow from straight down, degrees (0 hanging, 90 horizontal,
  180 straight up); from joints or from a recording's ``gt_joints_m``.
* thigh pitch: angle of hip -> knee from straight down in the body's sagittal plane, degrees, positive
  with the knee forward (0 standing, 90 sitting, negative with the leg behind); from a ``Motion`` only (a
  recording has no thigh ground truth).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from smartposer.runtime_ref.files import check_fixed_output, matplotlib_png, write_plot
from smartposer.runtime_ref.recording import Recording
from smartposer.training.simulator.kinematics import Motion, line_heading
from smartposer.training.simulator.trajectories import body_frame

ARM_BINS = np.arange(0.0, 181.0, 10.0)
THIGH_BINS = np.arange(-60.0, 131.0, 10.0)


def upper_arm_elevation_deg(shoulder: np.ndarray, elbow: np.ndarray) -> np.ndarray:
    """(N,) degrees from straight down (z up)."""
    d = elbow - shoulder
    d = d / np.linalg.norm(d, axis=1, keepdims=True)
    return np.degrees(np.arccos(np.clip(-d[:, 2], -1.0, 1.0)))


def thigh_pitch_deg(m: Motion) -> np.ndarray:
    """(N,) degrees, knee forward positive (module docstring)."""
    _, R = body_frame(m)
    d = np.einsum("tji,tj->ti", R, m.joints["left_knee"] - m.joints["left_hip"])
    return np.degrees(np.arctan2(d[:, 0], -d[:, 2]))


def _angle_deg(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(N,) wrapped |a - b| of two angle series in radians, in degrees 0..180."""
    return np.degrees(np.abs(np.angle(np.exp(1j * (a - b)))))


def clip_postures(m: Motion) -> dict[str, float]:
    """What decides whether the pocket phone shows the body frame, per clip: the thigh's angle from hanging
    (unsigned, any direction), how far the thigh's own heading (its frame's forward axis) turns off the pelvis
    heading that the ground truth is expressed in, the torso's pitch (pelvis -> mid-shoulders from vertical),
    and how far the shoulder line's heading turns off the hip line's (the spine's twist: the arm turns with
    the shoulders, the target frame with the pelvis). Needs the clip's ``left_thigh`` orientation (DeepMimic,
    or any source that gives it)."""
    j = m.joints
    # upper_arm_elevation_deg is any segment's angle from straight down: hip -> knee, and mid-shoulders ->
    # pelvis (whose angle from down is the torso's from up)
    thigh = upper_arm_elevation_deg(j["left_hip"], j["left_knee"])
    torso = upper_arm_elevation_deg(0.5 * (j["left_shoulder"] + j["right_shoulder"]), j["pelvis"])
    yaw, _ = body_frame(m)
    fwd = m.orientations["left_thigh"][:, :, 0]
    off = _angle_deg(np.arctan2(fwd[:, 1], fwd[:, 0]), yaw)
    twist = _angle_deg(line_heading(j["left_shoulder"], j["right_shoulder"]), yaw)  # as the hip line is the pelvis'
    return {
        "thigh_from_hanging_deg": float(np.median(thigh)),
        "thigh_heading_off_pelvis_median_deg": float(np.median(off)),
        "thigh_heading_off_pelvis_p90_deg": float(np.percentile(off, 90)),
        "torso_pitch_deg": float(np.median(torso)),
        "torso_twist_median_deg": float(np.median(twist)),
        "torso_twist_p90_deg": float(np.percentile(twist, 90)),
    }


def clip_posture_table(clips: dict[str, Motion], held_out: tuple[str, ...] = ()) -> str:
    rows = [
        f"{'clip':<24} {'thigh from hanging':>19} {'thigh heading off pelvis (median / p90)':>40} {'torso pitch':>12} "
        f"{'shoulders off hips (median / p90)':>34}"
    ]
    for name, m in sorted(clips.items(), key=lambda kv: (kv[0] not in held_out, kv[0])):
        c = clip_postures(m)
        label = f"{name} (held out)" if name in held_out else name
        rows.append(
            f"{label:<24} {c['thigh_from_hanging_deg']:18.0f}° {c['thigh_heading_off_pelvis_median_deg']:31.0f}° / "
            f"{c['thigh_heading_off_pelvis_p90_deg']:4.0f}° {c['torso_pitch_deg']:11.0f}° "
            f"{c['torso_twist_median_deg']:25.0f}° / {c['torso_twist_p90_deg']:4.0f}°"
        )
    return "\n".join(rows)


@dataclass
class Coverage:
    arm_edges: np.ndarray
    arm_fraction: np.ndarray  # share of frames per elevation bin
    thigh_edges: np.ndarray
    thigh_fraction: np.ndarray | None  # None when only recordings were given
    frames: int

    def table(self) -> str:
        rows = [f"upper-arm elevation ({self.frames} frames)"]
        rows += [
            f"  {a:5.0f}-{b:<5.0f} {f * 100:5.1f} %"
            for a, b, f in zip(self.arm_edges, self.arm_edges[1:], self.arm_fraction)
        ]
        if self.thigh_fraction is not None:
            rows.append("thigh pitch")
            rows += [
                f"  {a:5.0f}-{b:<5.0f} {f * 100:5.1f} %"
                for a, b, f in zip(self.thigh_edges, self.thigh_edges[1:], self.thigh_fraction)
            ]
        return "\n".join(rows)


def coverage(
    items: Sequence[Motion | Recording], arm_bins: np.ndarray = ARM_BINS, thigh_bins: np.ndarray = THIGH_BINS
) -> Coverage:
    """Histograms over all frames of ``items`` (a recording's calibration frames, family 0, left out).
    Values outside the bins are counted in the end bins."""
    arm, thigh, have_thigh = [], [], True
    for it in items:
        if isinstance(it, Motion):
            arm.append(upper_arm_elevation_deg(it.joints["left_shoulder"], it.joints["left_elbow"]))
            thigh.append(thigh_pitch_deg(it))
        else:
            if it.gt_joints_m is None:
                raise ValueError(f"{it.source}: recording has no gt_joints_m")
            keep = slice(None) if it.family is None else it.family != 0
            g = it.gt_joints_m[keep]
            arm.append(upper_arm_elevation_deg(g[:, 0], g[:, 1]))
            have_thigh = False
    a = np.concatenate(arm) if arm else np.zeros(0)

    def hist(v, bins):
        counts = np.histogram(np.clip(v, bins[0], bins[-1]), bins)[0].astype(float)
        return counts / max(len(v), 1)

    th = hist(np.concatenate(thigh), thigh_bins) if have_thigh and thigh else None
    return Coverage(np.asarray(arm_bins), hist(a, arm_bins), np.asarray(thigh_bins), th, len(a))


def plot_coverage(cov: Coverage, path, title: str = "") -> None:
    """Two bar charts (arm elevation, thigh pitch) into an image file."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n = 2 if cov.thigh_fraction is not None else 1
    fig, axes = plt.subplots(1, n, figsize=(5 * n, 3.2), squeeze=False)
    panels = [("upper-arm elevation from straight down (deg)", cov.arm_edges, cov.arm_fraction)]
    if cov.thigh_fraction is not None:
        panels.append(("thigh pitch, knee forward + (deg)", cov.thigh_edges, cov.thigh_fraction))
    for ax, (label, edges, frac) in zip(axes[0], panels):
        ax.bar(edges[:-1], frac * 100, width=np.diff(edges), align="edge", edgecolor="k")
        ax.set_xlabel(label)
        ax.set_ylabel("% of frames")
    fig.suptitle(title or f"coverage over {cov.frames} frames")
    fig.tight_layout()
    try:
        write_plot(fig, path, dpi=100)
    finally:
        plt.close(fig)


#: figure labels of the coverage sources (every figure names where its data came from)
SOURCE_PROCEDURAL = "procedural simulation"
SOURCE_PROCEDURAL_EXTENDED = "procedural simulation, extended"
SOURCE_MOCAP = "motion capture (DeepMimic training clips)"


def source_coverage(
    wearers: int = 3,
    seconds: float = 120.0,
    seed: int = 0,
    mocap: bool = True,
    all_clips: dict[str, Motion] | None = None,
) -> dict[str, Coverage]:
    """Coverage of each motion source the training sets draw on: the procedural program (plain, as the
    shipped checkpoint was trained, and ``extended``) over ``wearers`` sessions of ``seconds``, and the
    DeepMimic training clips (``mocap_sets.split``; needs pybullet) as recorded. Motions, not recordings,
    so the thigh pitch is there too. ``all_clips``: ``mocap_sets.clips()`` if the caller already read them."""
    from smartposer.training.simulator.procedural import procedural_motion
    from smartposer.training.simulator.wearer import Wearer

    out: dict[str, Coverage] = {}
    for label, extended in ((SOURCE_PROCEDURAL, False), (SOURCE_PROCEDURAL_EXTENDED, True)):
        motions = []
        for k in range(wearers):
            rng = np.random.default_rng(seed + k)
            motions.append(procedural_motion(rng, seconds, Wearer.random(rng), extended)[0])
        out[label] = coverage(motions)
    if mocap:
        from smartposer.training.simulator.mocap_sets import clips, split

        out[SOURCE_MOCAP] = coverage(list(split(all_clips if all_clips is not None else clips())[0].values()))
    return out


COVERAGE_PNG = "coverage.png"


def check_plot_out(path: Path) -> Path:
    """Before any work: ``path`` absent or a plot written earlier (never a link, nor a file of someone else's)."""
    return check_fixed_output(path, matplotlib_png, "plot")


def plot_coverage_sources(covs: dict[str, Coverage], path, title: str = "") -> None:
    """Arm elevation and thigh pitch histograms of several sources overlaid (one line each, labelled by
    its source), so a gap in one source shows against another."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(12, 3.8))
    for k, (label, cov) in enumerate(covs.items()):
        style = {"color": f"C{k}", "lw": 1.8 - 0.3 * k, "where": "post"}
        name = f"{label} ({cov.frames} frames)"
        axes[0].step(cov.arm_edges, np.append(cov.arm_fraction, cov.arm_fraction[-1]) * 100, label=name, **style)
        if cov.thigh_fraction is not None:
            axes[1].step(
                cov.thigh_edges, np.append(cov.thigh_fraction, cov.thigh_fraction[-1]) * 100, label=name, **style
            )
    axes[0].set_xlabel("upper-arm elevation from straight down (deg)")
    axes[1].set_xlabel("thigh pitch, knee forward + (deg)")
    for ax in axes:
        ax.set_ylabel("% of frames")
    axes[1].legend(fontsize=8)
    fig.suptitle(title or "coverage of the training motion sources: " + ", ".join(covs))
    fig.tight_layout()
    try:
        write_plot(fig, path, dpi=100)
    finally:
        plt.close(fig)


# ------------------------------------------------------------------------------ the arm's four angles

#: (name, bin edges in deg) of ``arm_angles``
ARM_ANGLE_BINS = {
    "upper-arm elevation from straight down": np.arange(0.0, 181.0, 10.0),
    "upper-arm azimuth (0 forward, 90 out to the left)": np.arange(-180.0, 181.0, 20.0),
    "elbow flexion (0 straight)": np.arange(0.0, 181.0, 10.0),
    "forearm elevation from straight down": np.arange(0.0, 181.0, 10.0),
}
SOURCE_PROCEDURAL_WIDE = "procedural simulation, wide (the recipe's)"


def arm_angles(m: Motion) -> dict[str, np.ndarray]:
    """Per frame of a motion, deg: the upper arm's elevation and azimuth in the body's heading frame, the elbow's
    flexion and the forearm's elevation (``ARM_ANGLE_BINS``' names)."""
    _, R_body = body_frame(m)
    sh, el, wr = (np.einsum("tji,tj->ti", R_body, m.joints[k]) for k in ("left_shoulder", "left_elbow", "left_wrist"))
    up, fo = el - sh, wr - el

    def between(a: np.ndarray, b: np.ndarray) -> np.ndarray:  # angle between direction series, deg
        cos = np.einsum("ti,ti->t", a, b) / np.maximum(np.linalg.norm(a, axis=1) * np.linalg.norm(b, axis=1), 1e-12)
        return np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))

    down = np.broadcast_to([0.0, 0.0, -1.0], up.shape)
    names = list(ARM_ANGLE_BINS)
    return {
        names[0]: between(up, down),
        names[1]: np.degrees(np.arctan2(up[:, 1], up[:, 0])),
        names[2]: between(up, fo),
        names[3]: between(fo, down),
    }


def arm_angle_histograms(motions: list[Motion]) -> tuple[dict[str, np.ndarray], int]:
    """Share of frames per bin of each of ``arm_angles``, over all frames of ``motions``; and the frame count."""
    per = [arm_angles(m) for m in motions]
    out = {}
    for name, bins in ARM_ANGLE_BINS.items():
        v = np.concatenate([p[name] for p in per])
        out[name] = np.histogram(np.clip(v, bins[0], bins[-1]), bins)[0] / max(len(v), 1)
    return out, int(sum(m.n_frames for m in motions))


def arm_sources(
    wearers: int = 3,
    seconds: float = 120.0,
    seed: int = 0,
    all_clips: dict[str, Motion] | None = None,
    fresh: dict[str, Motion] | None = None,
    real: dict[str, list[Motion]] | None = None,
) -> dict[str, list[Motion]]:
    """The motions of every source, by label: the procedural program (plain, extended, wide), the DeepMimic
    training and development clips (motion capture) and the fresh test set's clips (``fresh``, real motion capture
    from the PyPI sdists) and the motion library's roles (``real``, ``real_motion.coverage_sources``) when given. For
    coverage only: never for choosing a model."""
    from smartposer.training.simulator.procedural import procedural_motion
    from smartposer.training.simulator.wearer import Wearer

    out: dict[str, list[Motion]] = {}
    for label, ext, wide in (
        (SOURCE_PROCEDURAL, False, False),
        (SOURCE_PROCEDURAL_EXTENDED, True, False),
        (SOURCE_PROCEDURAL_WIDE, True, True),
    ):
        out[label] = []
        for k in range(wearers):
            rng = np.random.default_rng(seed + k)
            out[label].append(procedural_motion(rng, seconds, Wearer.random(rng), ext, wide)[0])
    if all_clips is not None:
        from smartposer.training.simulator.mocap_sets import split

        train, dev = split(all_clips)
        out[SOURCE_MOCAP] = list(train.values())
        out["motion capture (DeepMimic development clips)"] = list(dev.values())
    if fresh is not None:
        out["motion capture (the fresh test set, PyPI sdists)"] = list(fresh.values())
    return out | (real or {})


def plot_arm_sources(sources: dict[str, list[Motion]], path) -> None:
    """The four arm angles' histograms, one line per source (labelled by its source)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 4, figsize=(20, 4 + 0.15 * len(sources)))
    for k, (label, motions) in enumerate(sources.items()):
        hists, frames = arm_angle_histograms(motions)
        for ax, (name, frac) in zip(axes, hists.items()):
            edges = ARM_ANGLE_BINS[name]
            ax.step(
                edges,
                np.append(frac, frac[-1]) * 100,
                where="post",
                color=plt.get_cmap("tab20")(k % 20),
                lw=1.6,
                label=f"{label} ({frames} frames)",
            )
            ax.set_xlabel(name + " (deg)")
    axes[0].set_ylabel("% of frames")
    axes[-1].legend(fontsize=7)
    fig.suptitle("arm coverage by source (procedural simulation; motion capture)")
    fig.tight_layout()
    try:
        write_plot(fig, path, dpi=100)
    finally:
        plt.close(fig)
