"""Accuracy as the paper reports it, with its streaming protocol: every overlapping window, the n-5th frame's
prediction against the n-5th frame's ground truth (``runtime_ref.SmartPoserRuntime.predict_recording``).

Frames are scored once the window holds 125 real frames (no warm-up padding). Errors are Euclidean, in
centimetres, per joint; "elbow+wrist" pools both joints' errors. SD is across wearers (of each wearer's
median). On simulated data the figures are the simulator's, not the paper's: every report names its data's
source (``SOURCES``), and never calls a figure "real" unless the sensors were.

Joints are decoded as an app decodes them (``runtime_ref.bones.joints_in_metres``): on the bone lengths of
the arm span's proportions, unless ``measured_bones`` gives each wearer's true lengths (as a user who
measured their arm would). Bone-length error is |predicted length - true length| / true length per frame.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from smartposer.runtime_ref import SmartPoserRuntime, layout
from smartposer.runtime_ref.bones import BoneLengths, joints_in_metres
from smartposer.runtime_ref.errors import UsageError
from smartposer.runtime_ref.files import check_fixed_output, json_with_keys, matplotlib_png, write_json, write_plot
from smartposer.runtime_ref.recording import FAMILIES
from smartposer.runtime_ref.recording_pipeline import ProcessedRecording

PAPER = {  # SmartPoser (UIST '23), median errors in cm
    "shoulder": 0.17,
    "elbow": 8.7,
    "wrist": 13.3,
    "elbow+wrist": 11.0,
    "imu_only elbow": 11.7,
    "imu_only wrist": 16.7,
    "imu_only elbow+wrist": 14.2,
    "uwb raw mean": 21.0,
    "uwb corrected mean": 8.6,
}
#: where a data set's figures come from; every report carries one of these
SOURCES = {
    "procedural": "procedural simulation (simulated wearers and sensors)",
    "mocap": "motion capture with simulated sensors",
    "real": "real sensors",
}
CAVEAT = "these are not the paper's figures (which are from 10 real people with real sensors)"


@dataclass
class WearerErrors:
    wearer: str
    joint_cm: np.ndarray  # (N, 3) per scored frame
    family: np.ndarray  # (N,)
    raw_cm: np.ndarray  # (N,) |raw UWB - true|
    corrected_cm: np.ndarray  # (N,) |corrected - true|
    t: np.ndarray
    raw_m: np.ndarray
    corrected_m: np.ndarray
    true_m: np.ndarray
    upper_rel: np.ndarray = field(default_factory=lambda: np.zeros(0))  # (N,) |pred - true| / true upper-arm length
    fore_rel: np.ndarray = field(default_factory=lambda: np.zeros(0))


@dataclass
class Evaluation:
    label: str
    wearers: list[WearerErrors] = field(default_factory=list)
    source: str = SOURCES["procedural"]

    def bone_length(self) -> dict[str, float]:
        """Median and p99 relative bone-length error (fractions), pooled over every scored frame."""
        up = np.concatenate([w.upper_rel for w in self.wearers])
        fo = np.concatenate([w.fore_rel for w in self.wearers])
        return {
            "upper_arm_median": float(np.median(up)),
            "upper_arm_p99": float(np.percentile(up, 99)),
            "forearm_median": float(np.median(fo)),
            "forearm_p99": float(np.percentile(fo, 99)),
        }

    def per_recording(self) -> list[dict]:
        rows = []
        for w in self.wearers:
            rows.append(
                {
                    "recording": w.wearer,
                    "frames": int(len(w.family)),
                    "elbow median": float(np.median(w.joint_cm[:, 1])),
                    "wrist median": float(np.median(w.joint_cm[:, 2])),
                    "elbow+wrist median": float(np.median(w.joint_cm[:, 1:])),
                    "uwb raw mean": float(np.mean(w.raw_cm)),
                    "uwb corrected mean": float(np.mean(w.corrected_cm)),
                    "upper_arm_p99": float(np.percentile(w.upper_rel, 99)),
                    "forearm_p99": float(np.percentile(w.fore_rel, 99)),
                }
            )
        return rows

    def pooled(self, family: str | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        sel = [w.family == FAMILIES.index(family) if family else np.ones(len(w.family), bool) for w in self.wearers]
        joints = np.concatenate([w.joint_cm[s] for w, s in zip(self.wearers, sel)])
        raw = np.concatenate([w.raw_cm[s] for w, s in zip(self.wearers, sel)])
        cor = np.concatenate([w.corrected_cm[s] for w, s in zip(self.wearers, sel)])
        return joints, raw, cor

    def summary(self) -> dict:
        out: dict = {
            "label": self.label,
            "source": self.source,
            "frames": int(sum(len(w.family) for w in self.wearers)),
            "wearers": len(self.wearers),
            "bone_length": self.bone_length(),
            "per_recording": self.per_recording(),
        }
        for fam in (None, "daily", "gross"):
            joints, raw, cor = self.pooled(fam)
            if len(joints) == 0:
                continue
            key = fam or "all"
            ew = joints[:, 1:].ravel()
            per_wearer = [
                np.median(w.joint_cm[(w.family == FAMILIES.index(fam)) if fam else slice(None)][:, 1:])
                for w in self.wearers
            ]
            per_wearer = [p for p in per_wearer if np.isfinite(p)]
            out[key] = {
                **{f"{j} median": float(np.median(joints[:, k])) for k, j in enumerate(layout.JOINTS)},
                **{f"{j} mean": float(np.mean(joints[:, k])) for k, j in enumerate(layout.JOINTS)},
                "elbow+wrist median": float(np.median(ew)),
                "elbow+wrist mean": float(np.mean(ew)),
                "elbow+wrist SD across wearers": float(np.std(per_wearer)) if len(per_wearer) > 1 else 0.0,
                "uwb raw mean": float(np.mean(raw)),
                "uwb corrected mean": float(np.mean(cor)),
                "uwb raw median": float(np.median(raw)),
                "uwb corrected median": float(np.median(cor)),
                "frames": int(len(joints)),
            }
        return out


def _segment_lengths(j: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    return np.linalg.norm(j[:, 1] - j[:, 0], axis=-1), np.linalg.norm(j[:, 2] - j[:, 1], axis=-1)


def evaluate(
    runtime: SmartPoserRuntime,
    recs: list[ProcessedRecording],
    label: str,
    imu_only: bool = False,
    source: str = SOURCES["procedural"],
    measured_bones: bool = False,
) -> Evaluation:
    ev = Evaluation(label, source=source)
    W, lag = runtime.config.window, runtime.config.lag
    for r in recs:
        feats = r.features.copy()
        if imu_only:
            feats[:, 0] = 0.0
        joints, distance = runtime.predict_recording(feats)
        k: np.ndarray = np.arange(len(joints))
        scored = k + lag >= W - 1  # window full of real frames
        k = k[scored]
        true_j, true_d = r.true_joints_m[k], r.true_distance_m[k]
        true_up, true_fo = _segment_lengths(true_j)
        bones = (
            BoneLengths(float(np.median(true_up)), float(np.median(true_fo)))
            if measured_bones
            else BoneLengths.for_wearer(r.arm_span_m)
        )
        pred = joints_in_metres(joints[scored], r.arm_span_m, bones, bool(runtime.config.project_bones))
        err = np.linalg.norm(pred - true_j, axis=-1) * 100
        pred_up, pred_fo = _segment_lengths(pred)
        corrected = distance[scored] * r.arm_span_m
        ev.wearers.append(
            WearerErrors(
                wearer=r.wearer,
                joint_cm=err,
                family=r.family[k] if r.family is not None else np.full(len(k), 1),
                raw_cm=np.abs(r.raw_distance_m[k] - true_d) * 100,
                corrected_cm=np.abs(corrected - true_d) * 100,
                t=r.t[k],
                raw_m=r.raw_distance_m[k],
                corrected_m=corrected,
                true_m=true_d,
                upper_rel=np.abs(pred_up - true_up) / true_up,
                fore_rel=np.abs(pred_fo - true_fo) / true_fo,
            )
        )
    return ev


#: bins of the IMU-only elbow+wrist error (cm) and of the corrected distance's error (cm) for ``uwb_gain``
GAIN_IMU_BINS = ((0.0, 10.0), (10.0, 20.0), (20.0, float("inf")))
GAIN_DISTANCE_BINS = ((0.0, 3.0), (3.0, 6.0), (6.0, 10.0), (10.0, 20.0), (20.0, float("inf")))


def uwb_gain(full: Evaluation, ablation: Evaluation) -> dict:
    """Where UWB helps: 1 - mean(UWB+IMU error) / mean(IMU-only error) of the per-frame elbow+wrist error,
    overall, by how far the IMU-only model is off, and by how good the corrected distance is.

    Why means and bins: a median sees the frames where the IMU alone is already close, where there is
    little to gain; the paper's 22.5 % compares means. Both evaluations must cover the same frames."""
    f = np.concatenate([w.joint_cm[:, 1:].mean(1) for w in full.wearers])
    i = np.concatenate([w.joint_cm[:, 1:].mean(1) for w in ablation.wearers])
    if f.shape != i.shape:
        raise ValueError("uwb_gain: the two evaluations cover different frames")
    corr = np.concatenate([w.corrected_cm for w in full.wearers])

    def row(mask: np.ndarray) -> dict:
        n = int(mask.sum())
        gain = float(1.0 - f[mask].mean() / i[mask].mean()) if n else float("nan")
        return {
            "share": n / len(f),
            "full_mean_cm": float(f[mask].mean()) if n else float("nan"),
            "imu_only_mean_cm": float(i[mask].mean()) if n else float("nan"),
            "gain": gain,
        }

    return {
        "all": row(np.ones(len(f), bool)),
        "by_imu_only_error_cm": {f"{lo:g}-{hi:g}": row((i >= lo) & (i < hi)) for lo, hi in GAIN_IMU_BINS},
        "by_corrected_distance_error_cm": {
            f"{lo:g}-{hi:g}": row((corr >= lo) & (corr < hi)) for lo, hi in GAIN_DISTANCE_BINS
        },
    }


def format_report(full: Evaluation, ablation: Evaluation | None) -> str:
    s = full.summary()
    lines = [
        f"SmartPoser evaluation, streaming protocol (n-5th frame), {s['wearers']} recordings, {s['frames']} frames",
        f"data: {full.source}; {CAVEAT}",
        "",
    ]
    head = f"{'':<26}{'shoulder':>10}{'elbow':>10}{'wrist':>10}{'elb+wri':>10}{'SD':>8}"
    lines.append("median error (cm)")
    lines.append(head)
    for fam in ("all", "daily", "gross"):
        if fam in s:
            r = s[fam]
            lines.append(
                f"{'UWB+IMU, ' + fam:<26}{r['shoulder median']:10.2f}{r['elbow median']:10.2f}{r['wrist median']:10.2f}"
                f"{r['elbow+wrist median']:10.2f}{r['elbow+wrist SD across wearers']:8.2f}"
            )
    if ablation is not None:
        a = ablation.summary()
        for fam in ("all", "daily", "gross"):
            if fam in a:
                r = a[fam]
                lines.append(
                    f"{'IMU only, ' + fam:<26}{r['shoulder median']:10.2f}{r['elbow median']:10.2f}"
                    f"{r['wrist median']:10.2f}"
                    f"{r['elbow+wrist median']:10.2f}{r['elbow+wrist SD across wearers']:8.2f}"
                )
    lines.append(
        f"{'paper (real people), all':<26}{PAPER['shoulder']:10.2f}{PAPER['elbow']:10.2f}{PAPER['wrist']:10.2f}"
        f"{PAPER['elbow+wrist']:10.2f}{0.9:8.2f}"
    )
    lines.append(
        f"{'paper IMU only':<26}{'':>10}{PAPER['imu_only elbow']:10.2f}{PAPER['imu_only wrist']:10.2f}"
        f"{PAPER['imu_only elbow+wrist']:10.2f}"
    )
    lines.append("")
    lines.append("mean error (cm)")
    lines.append(head[:-8])
    r = s["all"]
    lines.append(
        f"{'UWB+IMU, all':<26}{r['shoulder mean']:10.2f}{r['elbow mean']:10.2f}{r['wrist mean']:10.2f}"
        f"{r['elbow+wrist mean']:10.2f}"
    )
    lines.append("")
    lines.append(
        f"UWB distance, mean abs error: raw {r['uwb raw mean']:.1f} cm -> corrected {r['uwb corrected mean']:.1f} cm "
        f"(paper: {PAPER['uwb raw mean']} -> {PAPER['uwb corrected mean']} cm); median {r['uwb raw median']:.1f} -> "
        f"{r['uwb corrected median']:.1f} cm (a corrector that worsens the typical reading shows here, not in the mean)"
    )
    b = s["bone_length"]
    lines.append(
        f"bone length error (|pred - true| / true): upper arm median {b['upper_arm_median']:.1%}, p99 "
        f"{b['upper_arm_p99']:.1%}; "
        f"forearm median {b['forearm_median']:.1%}, p99 {b['forearm_p99']:.1%}"
    )
    if ablation is not None:
        g = uwb_gain(full, ablation)
        lines.append(f"where UWB helps (mean elbow+wrist error, UWB+IMU vs IMU only): {g['all']['gain']:.1%} overall")
        for title, key in (
            ("IMU-only error", "by_imu_only_error_cm"),
            ("corrected distance error", "by_corrected_distance_error_cm"),
        ):
            parts = [
                f"{k} cm: {v['gain']:.0%} ({v['share']:.0%} of frames)" for k, v in g[key].items() if v["share"] > 0
            ]
            lines.append(f"  by {title}: " + "; ".join(parts))
    lines.append("")
    lines.append("per recording (UWB+IMU; cm, bone p99 as a fraction)")
    lines.append(
        f"{'recording':<28}{'frames':>8}{'elbow':>8}{'wrist':>8}{'elb+wri':>9}{'UWB raw':>9}{'corr.':>7}"
        f"{'upper p99':>10}{'fore p99':>10}"
    )
    for row in s["per_recording"]:
        lines.append(
            f"{row['recording'][:27]:<28}{row['frames']:>8}{row['elbow median']:8.2f}{row['wrist median']:8.2f}"
            f"{row['elbow+wrist median']:9.2f}{row['uwb raw mean']:9.1f}{row['uwb corrected mean']:7.1f}"
            f"{row['upper_arm_p99']:10.3f}{row['forearm_p99']:10.3f}"
        )
    return "\n".join(lines)


def plots(full: Evaluation, ablation: Evaluation | None, out: Path) -> list[Path]:
    """The paper's Figure 9 (error CDF of elbow and wrist) and Figure 3 (one minute of raw, corrected and
    true distance), as PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    paths = []
    fig, ax = plt.subplots(figsize=(6, 4))
    for ev, style in ((full, "-"), (ablation, "--")):
        if ev is None:
            continue
        joints, _, _ = ev.pooled()
        for k, name in ((1, "elbow"), (2, "wrist")):
            x = np.sort(joints[:, k])
            ax.plot(x, np.arange(1, len(x) + 1) / len(x), style, label=f"{name} ({ev.label})")
    ax.set_xlabel("error (cm)")
    ax.set_ylabel("fraction of frames")
    ax.set_xlim(0, 40)
    ax.grid(alpha=0.3)
    ax.legend()
    ax.set_title(f"Joint error CDF ({full.source})", fontsize=9)
    fig.tight_layout()
    paths.append(out / "error_cdf.png")
    try:
        write_plot(fig, paths[-1], dpi=120)
    finally:
        plt.close(fig)
    w = full.wearers[0]
    sel = w.t - w.t[0] < 60
    fig, ax = plt.subplots(figsize=(8, 3.5))
    ax.plot(w.t[sel] - w.t[0], w.raw_m[sel] * 100, lw=0.8, label="raw UWB")
    ax.plot(w.t[sel] - w.t[0], w.corrected_m[sel] * 100, lw=1.2, label="corrected")
    ax.plot(w.t[sel] - w.t[0], w.true_m[sel] * 100, lw=1.2, label="true")
    ax.set_xlabel("time (s)")
    ax.set_ylabel("phone-watch distance (cm)")
    ax.legend()
    ax.grid(alpha=0.3)
    ax.set_title(f"One minute of UWB distance, {w.wearer} ({full.source})", fontsize=9)
    fig.tight_layout()
    paths.append(out / "uwb_distance.png")
    try:
        write_plot(fig, paths[-1], dpi=120)
    finally:
        plt.close(fig)
    return paths


EVALUATION_JSON = "evaluation.json"
#: an earlier ``evaluation.json``, by its fields: the only file of that name evaluate replaces
EVALUATION_RECOGNISER = json_with_keys("source", "full", "imu_only")
PLOTS = ("error_cdf.png", "uwb_distance.png")


def check_evaluation_out(out: Path) -> None:
    """``--out`` a folder (or absent) whose fixed names are absent or earlier outputs of ours (by content)."""
    if out.is_symlink() and not out.is_dir():
        raise UsageError(f"--out {out}: is a symbolic link that is not to a folder")
    if out.exists() and not out.is_dir():
        raise UsageError(
            f"--out {out}: exists and is not a folder; evaluate writes a folder of plots and {EVALUATION_JSON}"
        )
    for name in PLOTS:
        check_fixed_output(out / name, matplotlib_png, "plot")
    check_fixed_output(out / EVALUATION_JSON, EVALUATION_RECOGNISER, "evaluation summary")


@dataclass
class EvaluationRun:
    """What ``smartposer evaluate`` reports: the text table, the plots and the JSON it wrote."""

    report: str
    plots: list[Path]
    json_path: Path
    summary: dict


#: ``smartposer evaluate --sensors``: the simulated sets' IMU error models
SENSOR_MODELS = ("fixed", "realistic")


def held_out_sensors(family: str | None, sensors: str = "fixed"):
    """seed -> the ``SensorProfile`` of a simulated evaluation session, or None (the fixed models): with
    ``sensors`` "realistic" the IMU errors of ``SensorProfile.realistic``, and with ``family`` that UWB error
    family switched on (its size drawn per session)."""
    if family is None and sensors == "fixed":
        return None
    from smartposer.runtime_ref.errors import UsageError
    from smartposer.training.simulator.sensors import UWB_FAMILIES, SensorProfile

    if family is not None and family not in UWB_FAMILIES:
        raise UsageError(f"--uwb-family {family!r}: choose one of {', '.join(UWB_FAMILIES)}")
    if sensors not in SENSOR_MODELS:
        raise UsageError(f"--sensors {sensors!r}: choose one of {', '.join(SENSOR_MODELS)}")

    def profile(seed: int) -> SensorProfile:
        if sensors == "realistic":
            base = SensorProfile.realistic(np.random.default_rng([int(seed), 2828]))
        else:
            base = SensorProfile(seed=int(seed))
        if family is None:
            return base
        return replace(base, families=(family,)).with_family(family, np.random.default_rng([int(seed), 2626]))

    return profile


def run_evaluation(
    checkpoint: Path | None = None,
    ablation_checkpoint: Path | None = None,
    data: Path | None = None,
    out: Path = Path("evaluation"),
    source: str | None = None,
    measured_bones: bool = False,
    data_set: str = "procedural",
    runtime: str = "torch",
    sdists: Path | None = None,
    uwb_family: str | None = None,
    motion_dir: Path | None = None,
    people: str = "validation",
    recipe: Path | None = None,
    sensors: str = "fixed",
) -> EvaluationRun:
    """Evaluate the model (and the IMU-only ablation, when one is available) on ``data`` or the simulated
    test wearers; write the plots and ``evaluation.json`` (through a temporary file) into ``out``.

    ``data_set`` "fresh": the fresh test set (``mocap_sets.FRESH_CLIPS``, real motion capture from two PyPI
    sdists in ``sdists``; the model card's protocol). ``uwb_family``: the simulated sets with only this UWB
    error family switched on (the held-out sensor family check). ``data_set`` "library": the motion library's
    ``people`` ("validation" or "test", as ``recipe``'s ``[real]`` splits them) from ``motion_dir``.

    ``runtime``: "torch" (the checkpoint's model, batched; ~5x faster here) or "numpy" (runtime_ref, the
    reference); they agree to 1e-7 arm spans, so the tables are the same to the digit."""
    from smartposer.export.checkpoint import IMU_ONLY_CHECKPOINT, load_runtime
    from smartposer.training.data import SESSION_S, TEST_SEEDS, load_dir, processed

    if source is not None and source not in SOURCES:
        raise UsageError(f"--source {source!r}: choose one of {', '.join(SOURCES)}")
    check_evaluation_out(Path(out))  # a file, a link or someone else's file at a fixed name: before evaluating
    if data and uwb_family:
        raise UsageError("--uwb-family sets the simulated sensors of a built-in set: not with --data")
    if (data_set == "fresh") != (sdists is not None) and not data:
        raise UsageError("--set fresh reads the sdists in --sdists DIR (and --sdists needs --set fresh)")
    if (data_set == "library") != (motion_dir is not None) and not data:
        raise UsageError("--set library reads the motion library in --motion-dir DIR (and --motion-dir needs it)")
    if people not in ("validation", "test"):
        raise UsageError(f"--people {people!r}: validation or test")
    if data and sensors != "fixed":
        raise UsageError("--sensors sets the simulated sensors of a built-in set: not with --data")
    profiles = held_out_sensors(uwb_family, sensors)
    family_note = f"; UWB error family {uwb_family} switched on (never in the recipe's training)" if uwb_family else ""
    if sensors != "fixed":
        family_note += "; realistic IMU errors (SensorProfile.realistic, never in the recipe's training)"
    if data:
        label = SOURCES[source] if source else f"recordings in {data} (source not stated: pass --source)"
        recs = processed(load_dir(data))
    elif data_set == "fresh":
        from smartposer.training.simulator import mocap_sets

        label = (
            SOURCES["mocap"] + ": the fresh test set, real motion capture from PyPI sdists "
            f"({', '.join(mocap_sets.FRESH_CLIPS)}), "
            f"wearers {mocap_sets.FRESH_SEEDS.start}-{mocap_sets.FRESH_SEEDS.stop - 1}"
        ) + family_note
        recs = processed(mocap_sets.fresh_sessions(sdists, sensors=profiles))
    elif data_set == "library":
        from smartposer.training.real_motion import REAL_RECIPE, held_out_sessions
        from smartposer.training.recipe import parse_recipe

        r = parse_recipe(recipe or REAL_RECIPE)
        if r.real is None:
            raise UsageError(f"--recipe {r.path}: has no [real] table to split the motion library by")
        who = r.real.validation_people if people == "validation" else r.real.test_people
        label = SOURCES["mocap"] + f": the motion library's {people} people ({', '.join(who)}), by source" + family_note
        assert motion_dir is not None  # checked above: --set library needs --motion-dir
        recs = processed(held_out_sessions(motion_dir, r.real, people, sensors=profiles))
    elif data_set == "mocap":
        from smartposer.training.simulator import mocap_sets

        label = SOURCES["mocap"] + f": DeepMimic development clips {', '.join(mocap_sets.TEST_CLIPS)}" + family_note
        recs = processed(mocap_sets.test_sessions(sensors=profiles))
    else:
        from smartposer.training.simulator.procedural import simulate_session

        label = SOURCES["procedural"] + f": held-out wearers {TEST_SEEDS.start}-{TEST_SEEDS.stop - 1}" + family_note
        recs = processed(
            [simulate_session(int(s), SESSION_S, sensors=profiles(s) if profiles else None) for s in TEST_SEEDS]
        )
    short = [r.wearer for r in recs if len(r.t) < layout.WINDOW]
    if short:  # a recording shorter than one window has no frame the streaming protocol scores: counted, left out
        recs = [r for r in recs if len(r.t) >= layout.WINDOW]
        label += f"; {len(short)} recording(s) shorter than a {layout.WINDOW}-frame window left out ({short[0]}, ...)"
    if not recs:
        raise UsageError(f"{label}: no recording holds a whole {layout.WINDOW}-frame window to score")
    full = evaluate(
        load_runtime(checkpoint, backend=runtime), recs, "UWB+IMU", source=label, measured_bones=measured_bones
    )
    ablation = None
    abl_path = ablation_checkpoint or (IMU_ONLY_CHECKPOINT if IMU_ONLY_CHECKPOINT.exists() else None)
    if abl_path:
        ablation = evaluate(
            load_runtime(abl_path, backend=runtime),
            recs,
            "IMU only",
            imu_only=True,
            source=label,
            measured_bones=measured_bones,
        )
    paths = plots(full, ablation, out)
    baseline = constant_pose_baseline(full, recs)
    summary = {
        "source": label,
        "bones": "measured (true lengths)" if measured_bones else "from the arm span",
        "constant_pose_elbow_wrist_median_cm": baseline,
        "full": full.summary(),
        "imu_only": ablation.summary() if ablation else None,
        "uwb_gain": uwb_gain(full, ablation) if ablation else None,
        "bone_length": full.bone_length(),
    }
    json_path = write_json(out / EVALUATION_JSON, _finite_or_null(summary), EVALUATION_RECOGNISER, "evaluation summary")
    report = format_report(full, ablation) + (
        f"\nconstant pose (the mean pose of the procedural training wearers, every frame): "
        f"elbow+wrist median {baseline:.2f} cm"
    )
    if ablation is not None:
        report += "\n" + by_source_table(full, ablation, recs)
    return EvaluationRun(report, paths, json_path, summary)


def constant_pose_baseline(
    ev: Evaluation, recs: list[ProcessedRecording], train: list[ProcessedRecording] | None = None
) -> float:
    """Median elbow+wrist error (cm) over ``ev``'s scored frames of predicting one arm pose for every frame: the
    mean pose (arm-span units) of ``train`` (default: ``training_mean_pose``), scaled by each wearer's span. A
    model must beat this to be of use."""
    mean = _mean_pose(train) if train is not None else training_mean_pose()
    errs = []
    for r, w in zip(recs, ev.wearers):
        k = np.searchsorted(r.t, w.t)
        errs.append(np.linalg.norm(mean * r.arm_span_m - r.true_joints_m[k], axis=-1)[:, 1:].ravel() * 100)
    return float(np.median(np.concatenate(errs)))


def _mean_pose(train: list[ProcessedRecording]) -> np.ndarray:
    return np.concatenate([r.true_joints_m / r.arm_span_m for r in train]).mean(0)


@functools.lru_cache(maxsize=1)
def training_mean_pose() -> np.ndarray:
    """The constant pose: the mean (3, 3) joints, arm-span units, of 8 procedural training wearers. Made once per
    process and read-only: simulating the wearers takes longer than scoring most recordings."""
    from smartposer.training.data import TRAIN_SEEDS, processed, simulated

    mean = _mean_pose(processed(simulated(TRAIN_SEEDS[:8])))
    mean.setflags(write=False)
    return mean


def clip_of(wearer: str) -> str:
    """A test session's clip: its recording id less the trailing ``-seed``; a motion library session's
    (``source:person:take#piece``): its source."""
    if ":" in wearer:
        return wearer.split(":", 1)[0]
    return wearer.rsplit("-", 1)[0] if "-" in wearer else wearer


def by_source_table(
    full: Evaluation,
    ablation: Evaluation,
    recs: list[ProcessedRecording],
    train: list[ProcessedRecording] | None = None,
) -> str:
    """Per clip (the recording id less its seed) and pooled: median and mean elbow+wrist of the model and the
    IMU-only ablation, the constant pose's median (the mean pose of ``train``, default: ``training_mean_pose``)
    and the UWB gain by the mean."""
    groups: dict[str, list[int]] = {}
    for k, w in enumerate(full.wearers):
        groups.setdefault(clip_of(w.wearer), []).append(k)
    lines = [
        f"{'by clip (elbow+wrist, cm)':<28}{'median':>8}{'mean':>8}{'IMU med':>9}{'IMU mean':>9}{'const':>8}{'gain':>8}"
    ]
    keys = list(groups) + (["pooled"] if len(groups) > 1 else [])
    for name in keys:
        idx = list(range(len(full.wearers))) if name == "pooled" else groups[name]
        f = np.concatenate([full.wearers[k].joint_cm[:, 1:].ravel() for k in idx])
        i = np.concatenate([ablation.wearers[k].joint_cm[:, 1:].ravel() for k in idx])
        sub = Evaluation(full.label, [full.wearers[k] for k in idx], full.source)
        const = constant_pose_baseline(sub, [recs[k] for k in idx], train)
        lines.append(
            f"{name[:27]:<28}{np.median(f):8.2f}{np.mean(f):8.2f}{np.median(i):9.2f}{np.mean(i):9.2f}"
            f"{const:8.2f}"
            f"{1 - np.mean(f) / np.mean(i):8.1%}"
        )
    return "\n".join(lines)


def _finite_or_null(value: Any) -> Any:
    """The summary with every NaN or infinity as ``null``: a figure with no frames behind it (an activity family
    absent from the data, a gain without an ablation) has no value, and strict JSON carries none."""
    if isinstance(value, dict):
        return {k: _finite_or_null(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_finite_or_null(v) for v in value]
    if isinstance(value, float | np.floating) and not np.isfinite(value):
        return None
    return value
