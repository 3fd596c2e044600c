"""How far training on a motion carries: the held-out clips' own motion put into training (analysis only).

Why: the held-out mocap clips are split from training by clip, a harder test than the paper's, which split by
participant over the same activities. This trains with sessions of the held-out clips added (other simulated
wearers, augmented as training sessions are; the test wearers' sessions are never made here), so the test
clips then measure split by wearer, as the paper did. The gap between the two figures says how much of the
error is motion no training clip covers, and how much the sensors cannot tell apart even on motion seen in
training. A checkpoint from here has seen the test clips: its ``data`` note says so, and it must never ship
nor choose anything.

``python tools/ceiling.py --init CHECKPOINT --out ceiling.pt [--epochs N --seed S --threads T]``
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

#: sessions of the held-out clips added to training: 45 of 60 s, so that each of the 5 clips gets about the
#: share of frames each of the 10 training clips has in the 90 default sessions
CEILING_SEEDS = range(6200, 6245)


def ceiling_training_sets():
    """(training, validation recordings, note): the default mix plus ``CEILING_SEEDS`` sessions chaining the
    held-out clips (augmented, half with a transplanted arm). Validation is the default's."""
    from smartposer.training.data import default_training_sets
    from smartposer.training.simulator import mocap_sets as ms

    train, val, note = default_training_sets()
    _, test_clips = ms.split(ms.clips())
    train += ms.training_sessions(CEILING_SEEDS, train_clips=test_clips, transplant=ms.TRANSPLANT, twist=ms.TWIST)
    note = (
        f"ANALYSIS ONLY, NEVER SHIP: trained on the held-out test clips {list(test_clips)} (sessions "
        f"{CEILING_SEEDS.start}-{CEILING_SEEDS.stop - 1}, other wearers than the test's), plus {note}"
    )
    return train, val, note


def main(argv: list[str] | None = None) -> int:
    import torch

    from smartposer.export.checkpoint import load_checkpoint
    from smartposer.training.config import TrainConfig
    from smartposer.training.data import processed
    from smartposer.training.train import save_trained, train

    p = argparse.ArgumentParser(prog="python tools/ceiling.py", description=__doc__.split("\n\n")[0])
    p.add_argument("--init", type=Path, required=True)
    p.add_argument("--out", type=Path, required=True)
    p.add_argument("--epochs", type=int, default=100)
    p.add_argument("--patience", type=int, default=20)
    p.add_argument("--seed", type=int, default=6)
    p.add_argument("--threads", type=int, default=1)
    args = p.parse_args(argv)
    if args.out.exists():
        p.error(f"--out {args.out}: exists; choose a new path")
    torch.set_num_threads(args.threads)
    t0 = time.perf_counter()
    train_recs, val_recs, note = ceiling_training_sets()
    tr, va = processed(train_recs), processed(val_recs)
    print(
        f"data: {len(tr)} training and {len(va)} validation sessions, prepared in {time.perf_counter() - t0:.1f} s",
        flush=True,
    )
    result = train(
        tr,
        va,
        TrainConfig(epochs=args.epochs, seed=args.seed, patience=args.patience),
        init=load_checkpoint(args.init).model,
        log=lambda m: print(m, flush=True),
    )
    save_trained(
        result,
        args.out,
        {
            "command": f"python tools/ceiling.py --init {args.init} --epochs {args.epochs} "
            f"--patience {args.patience} --seed {args.seed}",
            "seed": args.seed,
            "data": note,
            "imu_only": False,
            "train_seconds": round(time.perf_counter() - t0, 1),
        },
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
