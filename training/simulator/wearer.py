"""A simulated wearer: body proportions from the arm span, and how the phone sits in the pocket and the
watch on the wrist (the pocket and strap rotations the sensor stage needs). Its own module so the motion
stages (trajectories, sensors) and the simulator all read it without importing one another."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from .activities import ACTIVITIES


@dataclass(frozen=True)
class Wearer:
    arm_span: float
    shoulder: np.ndarray  # left shoulder in the body frame (pelvis origin), m
    hip: np.ndarray
    upper_arm: float
    forearm: float
    thigh: float
    pocket: np.ndarray  # phone-in-pocket rotation (phone -> thigh frame)
    strap: np.ndarray  # watch-on-wrist rotation (watch -> forearm frame)
    pose_jitter: np.ndarray  # per-wearer style offsets of the activity base poses, deg

    @classmethod
    def random(cls, rng: np.random.Generator) -> Wearer:
        H = float(rng.uniform(1.5, 1.95))  # arm span ~ height
        prop = rng.normal(1.0, 0.03, 5)
        top_up = rng.random() < 0.5
        screen_out = rng.random() < 0.5
        y = np.array([0, 0, 1.0]) if top_up else np.array([0, 0, -1.0])
        z = np.array([1.0, 0, 0]) if screen_out else np.array([-1.0, 0, 0])
        base = np.stack([np.cross(y, z), y, z], axis=1)
        tilt = Rotation.from_rotvec(rng.normal(0, np.radians(10), 3)).as_matrix()
        strap = Rotation.from_euler(
            "xyz", [rng.normal(0, 12), rng.normal(0, 4), rng.normal(0, 4)], degrees=True
        ).as_matrix()
        return cls(
            arm_span=H,
            shoulder=np.array([0.0, 0.105 * H * prop[0], 0.29 * H]),
            hip=np.array([0.0, 0.09 * H, 0.0]),
            upper_arm=0.186 * H * prop[1],
            forearm=0.146 * H * prop[2],
            thigh=0.245 * H * prop[3],
            pocket=base @ tilt,
            strap=strap,
            pose_jitter=rng.normal(0, 8, (len(ACTIVITIES), 5)),
        )
