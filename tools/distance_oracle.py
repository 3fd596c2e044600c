"""Does the pose network use the distance? The UWB+IMU model on the recipe's validation parts with its corrected
distance kept, replaced by the true phone-watch distance (an oracle corrector) or by the raw UWB reading (no
corrector), beside the IMU-only ablation.

``python tools/distance_oracle.py [--recipe R] [--checkpoint C ...] [--ablation-checkpoint A ...] [--motion-dir
DIR]`` builds the recipe's validation set (procedural wearers in its first block's program with randomised
sensors, in the study's plain program with the fixed ones, and the DeepMimic development clips; a few minutes)
and prints validation MPJPE (1.7 m span) per part, with the corrector's and the raw reading's mean distance
error. With ``--motion-dir`` (the motion library's folder) it adds the ``[real]`` validation people, one part per
source, as ``smartposer evaluate --set library --people validation`` simulates them (never the test people). Every
figure is a development figure: the recipe chooses its epochs on this set. Where the true distance does not
beat the corrected one, a better corrector cannot help; the pose network is what does not use the distance.
Several checkpoints (one per seed) are scored as their ensemble, the mean of their outputs (``MeanOf``): whether
a gain that changes sign between seeds survives in their mean.

The geometric ceiling (two more columns): the IMU-only model's wrist moved along the line from the phone onto
the sphere the distance draws about it (``onto_sphere``), with the phone's **true** position (``gt_phone_m``,
which only the simulator knows) and the true or the corrected distance. It bounds what the distance can give as
geometry alone, whatever network reads it: the one fact UWB measures is the wrist's distance to the phone. A
part whose recordings lack ``gt_phone_m`` gets NaN there.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from smartposer.runtime_ref import layout

ROWS = ("UWB+IMU", "true distance", "raw distance", "IMU-only", "IMU+sphere true", "IMU+sphere corr.")


class MeanOf:
    """Models scored as one: every output (joints, distance) is the mean of theirs (an analysis ensemble,
    never exported)."""

    def __init__(self, models: list[Any]) -> None:
        if not models:
            raise ValueError("MeanOf needs at least one model")
        self.models = models

    def __call__(self, x: Any) -> tuple[Any, Any]:
        outs = [m(x) for m in self.models]
        n = len(outs)
        return sum(o[0] for o in outs) / n, sum(o[1] for o in outs) / n

    def pose_from(self, x: Any, distance: Any) -> Any:
        return sum(m.pose_from(x, distance) for m in self.models) / len(self.models)


def onto_sphere(pred: Any, phone: Any, distance: Any) -> Any:
    """``pred`` (..., 9: shoulder, elbow, wrist) with the wrist moved along the phone-wrist line to ``distance``
    (..., 1) from ``phone`` (..., 3); shoulder and elbow unchanged, and frames whose phone is NaN unchanged."""
    import torch

    out = pred.clone()
    wrist = pred[..., 6:9]
    away = wrist - phone
    moved = phone + away * (distance / away.norm(dim=-1, keepdim=True).clamp(min=1e-9))
    out[..., 6:9] = torch.where(torch.isfinite(phone).all(-1, keepdim=True), moved, wrist)
    return out


def oracle_rows(full: Any, imu_only: Any, recs: list, window: int = layout.WINDOW) -> dict[str, float]:
    """MPJPE (arm spans) of ``full`` as it is, with the true and with the raw distance in place of its corrected
    one, and of ``imu_only``, alone and with its wrist put on the true or the corrected distance from the true
    phone (NaN where no recording has the phone's position); and the corrected and raw distances' mean absolute
    error (arm spans)."""
    import torch

    from smartposer.training.data import windows
    from smartposer.training.train import _inputs, mpjpe

    w = windows(recs, window)
    x, j, d, phone = (torch.from_numpy(w[k]).float() for k in ("features", "joints", "distance", "phone"))
    raw = x[..., layout.DISTANCE]
    known = torch.isfinite(phone).all(-1)
    with torch.no_grad():
        pj, pd = full(x)
        pi = imu_only(_inputs(x, True))[0]

        def ceiling(distance: Any) -> float:
            if not bool(known.any()):
                return float("nan")
            return float(mpjpe(onto_sphere(pi, phone, distance)[known], j[known]))

        return {
            "UWB+IMU": float(mpjpe(pj, j)),
            "true distance": float(mpjpe(full.pose_from(x, d[..., None]), j)),
            "raw distance": float(mpjpe(full.pose_from(x, raw), j)),
            "IMU-only": float(mpjpe(pi, j)),
            "IMU+sphere true": ceiling(d[..., None]),
            "IMU+sphere corr.": ceiling(pd[..., None]),
            "corrected distance error": float((pd - d).abs().mean()),
            "raw distance error": float((raw[..., 0] - d).abs().mean()),
        }


def library_parts(recipe: Any, motion_dir: Path) -> dict[str, list]:
    """The recipe's ``[real]`` validation people's recordings (``held_out_sessions``, fixed sensor models), processed
    and split by source as ``smartposer evaluate`` splits them (``clip_of``), in the order the sources first appear."""
    from smartposer.training.data import processed
    from smartposer.training.real_motion import held_out_sessions
    from smartposer.validation.accuracy import clip_of

    if recipe.real is None:
        return {}
    parts: dict[str, list] = {}
    for rec in processed(held_out_sessions(motion_dir, recipe.real, "validation")):
        parts.setdefault(f"validation people, {clip_of(rec.wearer)}", []).append(rec)
    return parts


def main(argv: list[str] | None = None) -> int:
    from smartposer.export.checkpoint import DEFAULT_CHECKPOINT, IMU_ONLY_CHECKPOINT, load_checkpoint
    from smartposer.training.recipe import parse_recipe, validation_parts

    p = argparse.ArgumentParser(prog="python tools/distance_oracle.py", description=__doc__)
    p.add_argument("--recipe", type=Path, default=Path("training/recipes/default.toml"))
    p.add_argument("--checkpoint", type=Path, nargs="+", default=[DEFAULT_CHECKPOINT])
    p.add_argument("--ablation-checkpoint", type=Path, nargs="+", default=[IMU_ONLY_CHECKPOINT])
    p.add_argument("--motion-dir", type=Path, help="the motion library's folder: add the validation people")
    args = p.parse_args(argv)
    full = MeanOf([load_checkpoint(c).model for c in args.checkpoint])
    imu = MeanOf([load_checkpoint(c).model for c in args.ablation_checkpoint])
    cm = layout.REPORT_ARM_SPAN_M * 100
    names = ", ".join(str(c) for c in args.checkpoint)
    print(f"validation MPJPE (cm, 1.7 m span), development figures; {names}")
    print(f"{'part':<40}" + "".join(f"{k:>17}" for k in ROWS) + f"{'dist. err corr/raw':>22}")
    recipe = parse_recipe(args.recipe)
    parts = validation_parts(recipe)
    if args.motion_dir is not None:
        parts |= library_parts(recipe, args.motion_dir)
    for name, recs in parts.items():
        row = oracle_rows(full, imu, recs)
        cells = "".join(f"{row[k] * cm:17.2f}" for k in ROWS)
        errs = f"{row['corrected distance error'] * cm:.2f} / {row['raw distance error'] * cm:.2f}"
        print(f"{name:<40}{cells}{errs:>22}", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
