"""The study's motions as arm-angle programs (SmartPoser paper, "Study procedure": both sets).

Arm angles (degrees), body frame x forward, y left, z up, left arm:
``az`` upper-arm azimuth (0 forward, 90 out to the left, negative across the body), ``el`` upper-arm
elevation (-90 hanging, 0 horizontal, 90 up), ``tw`` humeral twist, ``flex`` elbow flexion (0 straight,
145 fully bent), ``pro`` forearm pronation (0 palm down at T-pose).
"""

from __future__ import annotations

import numpy as np

LIMITS = np.array([[-50.0, 160.0], [-88.0, 88.0], [-90.0, 90.0], [0.0, 145.0], [-90.0, 90.0]])

IDLE = np.array([80.0, -82.0, 0.0, 10.0, 60.0])
TPOSE = np.array([90.0, 0.0, 0.0, 0.0, 0.0])

#: 20 terminal arm poses of the gross-motor phase (az, el, tw, flex, pro)
TERMINAL_POSES: dict[str, tuple[float, ...]] = {
    "arm down": (80, -82, 0, 5, 60),
    "arm forward": (0, 0, 0, 5, 0),
    "arm side": (90, 0, 0, 5, 0),
    "arm up": (60, 85, 0, 5, 30),
    "arm forward up": (10, 45, 0, 10, 0),
    "arm side up": (90, 45, 0, 5, 0),
    "arm forward down": (5, -45, 0, 5, 30),
    "arm back": (150, -60, 0, 10, 40),
    "hand on chest": (-10, -40, 40, 120, 40),
    "hand on right shoulder": (-30, -10, 30, 140, 30),
    "hand on head": (45, 40, -30, 135, 20),
    "hand on left hip": (110, -70, 20, 80, 70),
    "hand on right thigh": (-40, -70, 30, 40, 60),
    "hand behind back": (160, -70, 60, 90, 60),
    "salute": (40, 20, -40, 140, -20),
    "flexed biceps": (90, 0, -70, 120, 40),
    "elbow forward bent": (0, 0, 0, 90, 30),
    "arm across chest": (-45, 0, 0, 60, 0),
    "hand on mouth": (0, -30, 20, 140, 60),
    "wave up": (80, 30, -60, 100, 20),
}

#: Beyond the study's poses, for ``procedural_motion(extended=True)``: the shoulder's and elbow's range
#: (arm raised, reaching across and far forward, held away, behind the back), within ``LIMITS``
EXTRA_POSES: dict[str, tuple[float, ...]] = {
    "arm raised overhead": (80, 86, 0, 10, 40),
    "arm raised forward high": (20, 75, 0, 20, 20),
    "reach across high": (-45, 40, 20, 30, 20),
    "reach across low": (-45, -50, 30, 20, 60),
    "reach far forward": (10, 10, 0, 0, 60),
    "reach down to the floor": (10, -85, 0, 0, 70),
    "held away sideways": (100, 30, 0, 40, -30),
    "held away behind": (140, -30, 0, 20, 20),
    "hand behind head": (80, 60, -60, 145, 0),
    "hand on lower back": (150, -75, 70, 110, 70),
    "elbow raised, hand down": (90, 20, 80, 90, 0),
    "fully bent at the side": (80, -80, 0, 145, 60),
}

#: 20 daily activities: base pose, per-angle oscillation amplitude (deg), frequency (Hz), walking speed (m/s)
ACTIVITIES: dict[str, dict] = {
    "ironing": dict(base=(20, -45, 0, 60, 10), amp=(15, 5, 0, 15, 0), hz=0.8, walk=0.0),
    "open jar": dict(base=(0, -40, 10, 90, 0), amp=(0, 0, 0, 5, 45), hz=1.2, walk=0.0),
    "vacuum floor": dict(base=(20, -40, 0, 30, 30), amp=(10, 10, 0, 25, 0), hz=0.7, walk=0.4),
    "wipe table": dict(base=(15, -45, 0, 45, 0), amp=(25, 8, 0, 20, 0), hz=1.0, walk=0.0),
    "comb hair": dict(base=(60, 40, -30, 130, 20), amp=(10, 10, 0, 10, 0), hz=1.5, walk=0.0),
    "wipe forehead": dict(base=(10, 20, 0, 135, 40), amp=(15, 5, 0, 5, 0), hz=0.8, walk=0.0),
    "wash with loofa": dict(base=(-20, -20, 20, 120, 40), amp=(15, 15, 0, 15, 0), hz=1.3, walk=0.0),
    "stir pot": dict(base=(10, -40, 0, 80, 20), amp=(12, 6, 0, 10, 0), hz=1.0, walk=0.0),
    "pour teapot": dict(base=(10, -20, 0, 70, 10), amp=(0, 5, 0, 10, 40), hz=0.3, walk=0.0),
    "drink from cup": dict(base=(0, -35, 15, 110, 60), amp=(0, 10, 0, 30, 0), hz=0.25, walk=0.0),
    "move grocery bag": dict(base=(70, -80, 0, 15, 60), amp=(5, 3, 0, 10, 0), hz=0.9, walk=1.0),
    "lift box above head": dict(base=(20, 40, 0, 60, 30), amp=(5, 40, 0, 40, 0), hz=0.3, walk=0.0),
    "wear bag on shoulder": dict(base=(80, -20, -30, 130, 40), amp=(5, 20, 0, 10, 0), hz=0.3, walk=0.0),
    "jumping jacks": dict(base=(90, 5, 0, 10, 0), amp=(0, 55, 0, 5, 0), hz=1.0, walk=0.0),
    "biceps curls": dict(base=(85, -80, 0, 75, 60), amp=(0, 0, 0, 65, 0), hz=0.6, walk=0.0),
    "use screwdriver": dict(base=(10, -20, 0, 90, 0), amp=(0, 0, 0, 3, 70), hz=1.5, walk=0.0),
    "paint roller on wall": dict(base=(20, 20, 0, 60, 20), amp=(5, 35, 0, 30, 0), hz=0.6, walk=0.0),
    "check time on watch": dict(base=(-10, -20, 30, 110, -10), amp=(0, 5, 0, 5, 0), hz=0.2, walk=0.0),
    "read magazine": dict(base=(0, -40, 10, 100, 60), amp=(3, 3, 0, 5, 10), hz=0.2, walk=0.0),
    "flick light switch": dict(base=(40, 0, 0, 60, 60), amp=(10, 10, 0, 40, 0), hz=0.5, walk=0.0),
}


#: ``procedural_motion(wide=True)``: arm poses people hold for seconds to tens of seconds, as ranges
#: (az, el, tw, flex, pro), deg: a pose is drawn uniformly within one family's box
HELD_POSE_FAMILIES: dict[str, tuple[tuple[float, float], ...]] = {
    # carrying, holding a phone, a cup or a tool in front of the body, typing: elbow bent, forearm forward
    "held in front, elbow bent": ((-30, 40), (-75, -20), (-10, 50), (60, 120), (-20, 90)),
    # hands at the chest or the face (phone call, drinking, eating)
    "hand at chest or face": ((-35, 30), (-50, 10), (0, 50), (110, 145), (0, 90)),
    # aiming, pointing, holding something out at arm's length
    "aiming, arm out in front": ((-20, 40), (-15, 30), (-20, 20), (0, 40), (-30, 60)),
    # overhead reach and hold (shelf, changing a bulb, hanging washing)
    "overhead reach": ((10, 110), (55, 86), (-30, 30), (0, 60), (-20, 60)),
    # arm hanging, a bag carried at the side
    "carrying at the side": ((60, 100), (-88, -70), (-10, 10), (0, 30), (30, 80)),
}


def min_jerk(s: np.ndarray) -> np.ndarray:
    """Minimum-jerk profile 0 -> 1 on s in [0, 1] (smooth human reaching)."""
    s = np.clip(s, 0.0, 1.0)
    return s**3 * (10 - 15 * s + 6 * s**2)


def clip_angles(q: np.ndarray) -> np.ndarray:
    """Joint limits, soft near the ends: inside the limits less a 10 % margin the angle is unchanged;
    beyond, it approaches the limit smoothly (tanh), so a motion running into a limit slows down instead
    of stopping dead (a hard clip would put acceleration spikes into the simulated IMU)."""
    lo, hi = LIMITS[:, 0], LIMITS[:, 1]
    m = 0.1 * (hi - lo)
    top, bottom = hi - m, lo + m
    q = np.where(q > top, top + m * np.tanh((q - top) / m), q)
    return np.where(q < bottom, bottom - m * np.tanh((bottom - q) / m), q)
