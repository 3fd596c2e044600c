"""Real people's motion in a recipe: sessions made from the motion library's takes, split by person.

The recipe's ``[real]`` table names the people who validate and those set aside for the test (every other
person the library permits for training trains; HDM05 never does). Training sessions chain pieces of the
training people's takes, augmented as the DeepMimic sessions are (time warp, mirror, heading), drawn by
source with the recipe's weights (standing idle is most of the minutes and least of the motion); in a share
of them the left arm is a TUM-HRC take's (``transplant_arm``: tool work on another source's body). TUM-HRC
names no people: its takes are split whole, every ``TUM_VALIDATION_EVERY``-th into validation. Validation and
test sessions are the takes as recorded, in pieces of ``PIECE_S``, each on its own simulated wearer; their
recording ids name the source and the person, so every report is per source. Figures from these sessions are
"motion capture with simulated sensors".
"""

from __future__ import annotations

import os
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from smartposer.runtime_ref.errors import UsageError
from smartposer.runtime_ref.recording import Recording

from .simulator.kinematics import Motion, lowpass
from .simulator.mocap_sets import _session
from .simulator.sensors import SensorProfile

#: the shipped recipe with a ``[real]`` table: what ``evaluate --set library`` and ``coverage --motion-dir`` split by
REAL_RECIPE = Path(__file__).parent / "recipes" / "default.toml"
#: takes are cut into pieces of at most this long: a session chains several, a validation piece is a session
PIECE_S = 12.0
VALIDATION_PIECE_S = 40.0
#: a held-out piece shorter than this would leave less than one 5 s window to score: left out
MIN_HELD_OUT_S = 6.0
#: TUM-HRC has one unnamed person: every this-th take (in the manifest's order) validates
TUM_VALIDATION_EVERY = 6
BODY_SOURCES = ("reactidle", "cmu")


@dataclass(frozen=True)
class RealPlan:
    """A recipe's ``[real]`` table: which people do what, and the sessions made of them."""

    train_seeds: range
    seconds: float
    weights: dict[str, float]  # body source -> share of the training pieces drawn from it
    arm_transplant: float  # share of training sessions whose left arm is a TUM-HRC take's
    validation_people: tuple[str, ...]
    test_people: tuple[str, ...]
    validation_seed: int
    realistic_imu: float | None = None  # share of the random profiles with realistic IMU errors (None: [data]'s)

    def check_people(self) -> None:
        from .motion_library import entries

        known = {e.person for e in entries() if e.is_take}
        for who in (*self.validation_people, *self.test_people):
            if who not in known:
                raise UsageError(f"[real]: no person {who!r} in the motion library")
        both = set(self.validation_people) & set(self.test_people)
        if both:
            raise UsageError(f"[real]: {sorted(both)[0]} is both a validation and a test person")
        group = {e.person: e.group for e in entries() if e.is_take}
        for named in (self.validation_people, self.test_people):
            for who in named:  # a take's partners (salsa couples) stay on one side of the split
                apart = sorted(p for p, g in group.items() if g == group[who] and p not in named)
                if apart:
                    raise UsageError(f"[real]: {who} and {apart[0]} are one take's partners: name both or neither")


def _pieces(m: Motion, length_s: float, name: str) -> list[Motion]:
    """``m`` low-passed at 6 Hz (as every clip) and cut into consecutive pieces of at most ``length_s`` (frames
    sliced, never resampled); a tail under 2 s is left out."""
    m = lowpass(m, 6.0)
    n = max(1, int(np.ceil(m.duration_s / length_s - 1e-9)))
    edges = np.linspace(0, m.n_frames, n + 1).astype(int)
    return [
        Motion(
            joints={j: v[a:b] for j, v in m.joints.items()},
            rate_hz=m.rate_hz,
            name=f"{name}#{k}",
            source=m.source,
            orientations={j: v[a:b] for j, v in m.orientations.items()},
        )
        for k, (a, b) in enumerate(zip(edges[:-1], edges[1:], strict=True))
        if (b - a - 1) / m.rate_hz >= 2.0
    ]


def _name(entry) -> str:
    return f"{entry.source}:{entry.person}:{os.path.basename(entry.file)}"


def training_pool(root: str | os.PathLike, plan: RealPlan) -> tuple[dict[str, list[Motion]], list[Motion]]:
    """(training pieces by body source, TUM-HRC arm pieces): every permitted person not named for validation or test."""
    from .motion_library import load

    held = set(plan.validation_people) | set(plan.test_people)
    bodies: dict[str, list[Motion]] = {s: [] for s in plan.weights}
    for m, e in load(root, sources=list(plan.weights), purpose="train"):
        if e.person not in held:
            bodies[e.source] += _pieces(m, PIECE_S, _name(e))
    arms = [
        p
        for k, (m, e) in enumerate(_arm_takes(root, "train"))
        if k % TUM_VALIDATION_EVERY
        for p in _pieces(m, PIECE_S, _name(e))
    ]
    return bodies, arms


def _arm_takes(root: str | os.PathLike, purpose: str) -> list:
    """The library's arm-only takes (TUM-HRC), none if its manifest has none."""
    from .motion_library import entries, load

    if not any(e.is_take and e.use == "arm" for e in entries()):
        return []
    return load(root, sources=["tum_hrc"], purpose=purpose, arms=True)


def training_sessions(
    bodies: dict[str, list[Motion]],
    arms: list[Motion],
    plan: RealPlan,
    sensors: Callable[[int], SensorProfile | None],
) -> list[Recording]:
    """One session per training seed: pieces drawn by source weight, chained and augmented; a share of them
    with a TUM-HRC arm chain transplanted onto the body."""
    from .simulator.kinematics import transplant_arm
    from .simulator.procedural import simulate_motion

    sources = [s for s in plan.weights if bodies.get(s)]
    p = np.array([plan.weights[s] for s in sources])
    recs = []
    for seed in plan.train_seeds:
        rng = np.random.default_rng([int(seed), 42])
        source = sources[int(rng.choice(len(sources), p=p / p.sum()))]
        motion = _session(bodies[source], rng, plan.seconds, augment=True, name=f"real-train-{seed}")
        arm_rng = np.random.default_rng([int(seed), 43])
        if arms and arm_rng.random() < plan.arm_transplant:
            arm = _session(arms, arm_rng, plan.seconds, augment=True, name=f"real-arm-{seed}")
            motion = transplant_arm(motion, arm, name=f"real-train-{seed}")
        recs.append(simulate_motion(motion, int(seed), wearer_id=f"real-{source}-{seed}", sensors=sensors(int(seed))))
    return recs


def held_out_sessions(
    root: str | os.PathLike,
    plan: RealPlan,
    purpose: str,
    sensors: Callable[[int], SensorProfile | None] | None = None,
) -> list[Recording]:
    """The validation or test people's takes as recorded (no augmentation), in pieces of ``VALIDATION_PIECE_S``,
    each on its own simulated wearer with the fixed sensor models (or ``sensors``' profile for its seed, as
    ``smartposer evaluate --sensors`` asks); the recording id is
    ``source:person:take#piece``. Validation also gets every ``TUM_VALIDATION_EVERY``-th TUM-HRC take as an arm
    on a validation person's body."""
    from .motion_library import load
    from .simulator.procedural import simulate_motion

    people = plan.validation_people if purpose == "validation" else plan.test_people
    if not people:
        return []
    takes = load(root, persons=list(people), purpose=purpose)
    pieces = [p for m, e in takes for p in _pieces(m, VALIDATION_PIECE_S, _name(e)) if p.duration_s >= MIN_HELD_OUT_S]
    if purpose == "validation":
        pieces += _tum_validation(root, pieces)
    seeds = np.random.default_rng(plan.validation_seed if purpose == "validation" else plan.validation_seed + 1)
    out = []
    for piece in pieces:
        seed = int(seeds.integers(2**31 - 1))
        out.append(simulate_motion(piece, seed, wearer_id=piece.name, sensors=sensors(seed) if sensors else None))
    return out


def _tum_validation(root: str | os.PathLike, bodies: list[Motion]) -> list[Motion]:
    """The held-out TUM-HRC takes, each as an arm on a validation body piece (in turn)."""
    from .simulator.kinematics import transplant_arm

    arms = [
        p
        for k, (m, e) in enumerate(_arm_takes(root, "validation"))
        if k % TUM_VALIDATION_EVERY == 0
        for p in _pieces(m, VALIDATION_PIECE_S, _name(e))
    ]
    if not bodies:
        return []
    return [transplant_arm(bodies[k % len(bodies)], a, name=a.name) for k, a in enumerate(arms)]


def coverage_sources(root: str | os.PathLike, plan: RealPlan) -> dict[str, list[Motion]]:
    """The library's motion by role, for coverage plots (``smartposer coverage --motion-dir``): the training
    people's pieces by source and the TUM-HRC training arms, then each held-out source's validation and test
    people (their takes as recorded). Never for choosing a model."""
    from .motion_library import load

    bodies, arms = training_pool(root, plan)
    out = {f"real motion capture, training people ({s})": v for s, v in bodies.items() if v}
    if arms:
        out["real motion capture, training arms (tum_hrc)"] = arms
    for purpose, people in (("validation", plan.validation_people), ("test", plan.test_people)):
        if not people:
            continue
        by_source: dict[str, list[Motion]] = {}
        for m, e in load(root, persons=list(people), purpose=purpose):
            by_source.setdefault(e.source, []).append(lowpass(m, 6.0))
        for source, motions in by_source.items():
            out[f"real motion capture, {purpose} people ({source})"] = motions
    return out
