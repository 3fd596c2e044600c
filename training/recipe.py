"""One recipe, from scratch: ``smartposer train --recipe training/recipes/default.toml`` makes both shipped
checkpoints (the UWB+IMU model and its IMU-only ablation, trained the same way) from a versioned TOML file.

The file (``training/recipes/default.toml`` documents every key) names the data mix and its seeds, the
validation set (wearers and whole clips never trained on: the by-clip rule), the stages (epochs, patience,
step size, weight averaging), which stages' checkpoints are averaged, and a ``[quick]`` table for a
CI-sized smoke run (``--quick``). Parsing is strict, as for any input from outside: an unknown key, a wrong
type or a number out of range is one ``UsageError`` line naming the file and the key.

Both checkpoints record the recipe's path, its sha256 and the git commit in their provenance (``meta``).
"""

from __future__ import annotations

import hashlib
import json
import logging
import math
import subprocess
import time
import tomllib
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any, NoReturn, cast

import numpy as np

from smartposer.runtime_ref.errors import DatasetTooSmall, UsageError
from smartposer.runtime_ref.files import atomic_write, check_replaceable, json_with_keys

from .real_motion import RealPlan

if TYPE_CHECKING:
    from smartposer.export.model import SmartPoser

logger = logging.getLogger(__name__)

RECIPE_VERSION = 3
#: recipe versions this smartposer reads (3 differs from 2 only by the experiments' tables, now gone)
READ_VERSIONS = (2, 3)
MAX_RECIPE_BYTES = 64 * 1024
PROGRAMS = ("plain", "extended", "wide")
MAX_SEED = 2**31 - 1
MAX_SESSIONS = 5000
MAX_STAGES = 16
MAX_BLOCKS = 8
MODELS = ("full", "imu_only")
FILES = {"full": "smartposer_default.pt", "imu_only": "smartposer_imu_only.pt"}
RUN_SUMMARY = "recipe_run.json"


@dataclass(frozen=True)
class Stage:
    name: str
    epochs: int
    patience: int
    lr: float
    average_from: int | None = None


@dataclass(frozen=True)
class ProceduralBlock:
    """One ``[[data.procedural]]`` table: training wearers simulated in one program, this share of them with
    randomised sensors (the rest keep the fixed sensor models)."""

    program: str
    seeds: range
    seconds: float
    sensor_randomisation: float

    @property
    def label(self) -> str:
        return (
            f"{self.program} program, wearers {_span(self.seeds)}, {self.seconds:g} s, "
            f"{self.sensor_randomisation:.0%} with randomised sensors"
        )


@dataclass(frozen=True)
class Recipe:
    path: Path
    sha256: str
    name: str
    procedural: tuple[ProceduralBlock, ...]
    mocap_train_seeds: range
    mocap_seconds: float
    transplant: float
    sensor_randomisation: float
    sensor_seed: int
    held_out_uwb_family: str | None
    val_procedural_seeds: range
    val_procedural_seconds: float
    val_mocap_seeds: range
    val_mocap_seconds: float
    seed: int
    batch_size: int
    stages: tuple[Stage, ...]
    average: tuple[str, ...]
    imu_only: bool
    quick: dict[str, Any] = field(default_factory=dict)
    real: RealPlan | None = None
    """Real people's motion capture from the motion library (``real_motion``); None: none."""
    realistic_imu: float = 0.0
    """The share of the randomised training sessions whose IMU errors are ``SensorProfile.realistic``'s."""

    @property
    def program(self) -> str:
        """The first block's program: the validation wearers with randomised sensors are simulated in it."""
        return self.procedural[0].program

    @property
    def procedural_train_seeds(self) -> list[int]:
        return [s for b in self.procedural for s in b.seeds]

    def quick_version(self) -> Recipe:
        """The ``[quick]`` smoke run: a few short procedural wearers of the first block, no motion capture
        unless asked, each stage ``epochs`` long."""
        q = self.quick
        mocap = q.get("mocap", False)
        first = self.procedural[0]
        return replace(
            self,
            procedural=(
                replace(
                    first,
                    seeds=q.get("procedural_train_seeds", range(first.seeds.start, first.seeds.start + 3)),
                    seconds=q.get("procedural_seconds", 80.0),  # 3 x 80 s: enough windows to train on
                ),
            ),
            val_procedural_seeds=q.get(
                "validation_procedural_seeds",
                range(self.val_procedural_seeds.start, self.val_procedural_seeds.start + 1),
            ),
            val_procedural_seconds=q.get("procedural_seconds", 80.0),
            mocap_train_seeds=self.mocap_train_seeds[:2] if mocap else range(0),
            val_mocap_seeds=self.val_mocap_seeds[:1] if mocap else range(0),
            stages=tuple(
                replace(s, epochs=q.get("epochs", 1), patience=1, average_from=None if s.average_from is None else 0)
                for s in self.stages
            ),
            real=None
            if self.real is None or not q.get("real", False)
            else replace(self.real, train_seeds=self.real.train_seeds[:3]),
        )


# ------------------------------------------------------------------------------------------- parsing
# A small strict loader: each table is a spec of key -> (checker, default); REQUIRED keys must be there, an
# unknown key is an error, and every checker refuses by type first (a bool is not a number, 2.0 is not a
# version), so any failure is one ``UsageError`` line naming the file and the key.

REQUIRED = object()
Check = Callable[[Any, str], Any]


def _fail(where: str, msg: str) -> NoReturn:
    raise UsageError(f"{where}: {msg}")


def _shown(v: Any) -> str:
    """``v`` for an error line: a huge integer by its size (its repr would need thousands of digits, or fail),
    anything else cut to 60 characters."""
    if isinstance(v, int) and not isinstance(v, bool) and abs(v) > 10**30:
        return f"an integer of about {int(v.bit_length() * 0.30103) + 1} digits"
    if isinstance(v, (dict, list)):
        return f"a {'table' if isinstance(v, dict) else 'list'}"
    text = repr(v)
    return text if len(text) <= 60 else text[:57] + "..."


def _read(table: Any, spec: dict[str, tuple[Check, Any]], where: str, top: bool = False) -> dict[str, Any]:
    """``table`` checked against ``spec``; keys are named as the file writes them (``file: [data].transplant``,
    ``file: stages[0].lr``)."""
    if not isinstance(table, dict):
        _fail(where, f"must be a table, got {_shown(table)}")
    unknown = sorted(set(table) - set(spec))
    if unknown:
        _fail(where, f"unknown key {_shown(unknown[0])} (known: {', '.join(sorted(spec))})")
    out = {}
    for key, (check, default) in spec.items():
        if key in table:
            v = table[key]
            out[key] = check(
                v, (f"{where}: [{key}]" if isinstance(v, dict) else f"{where}: {key}") if top else f"{where}.{key}"
            )
        elif default is REQUIRED:
            _fail(where, f"missing key {key!r}")
        else:
            out[key] = default
    return out


def Int(lo: int, hi: int) -> Check:
    def check(v: Any, where: str) -> int:
        if type(v) is not int or not lo <= v <= hi:
            _fail(where, f"needs a whole number from {lo:,} to {hi:,}, got {_shown(v)}")
        return v

    return check


def Num(lo: float, hi: float, open_lo: bool = False) -> Check:
    def check(v: Any, where: str) -> float:
        ok = (
            type(v) in (int, float)
            and (type(v) is int or math.isfinite(v))
            and lo <= v <= hi
            and not (open_lo and v == lo)
        )
        if not ok:
            _fail(
                where,
                f"needs a number {'above' if open_lo else 'from'} {lo:g} {'and at most' if open_lo else 'to'} {hi:g}, "
                f"got {_shown(v)}",
            )
        return float(v)

    return check


def Str(choices: tuple[str, ...] | None = None) -> Check:
    def check(v: Any, where: str) -> str:
        if not isinstance(v, str) or not 1 <= len(v) <= 100 or not v.isprintable() or (choices and v not in choices):
            _fail(
                where,
                f"needs {'one of ' + ', '.join(choices) if choices else 'a name (1-100 printable characters)'}, "
                f"got {_shown(v)}",
            )
        return v

    return check


def Seeds(allow_empty: bool = False) -> Check:
    def check(v: Any, where: str) -> range:
        if not isinstance(v, list) or len(v) != 2:
            _fail(where, f"needs [first, stop): two whole numbers, got {_shown(v)}")
        a, b = (Int(0, MAX_SEED)(x, where) for x in v)
        if b < a or (b == a and not allow_empty) or b - a > MAX_SESSIONS:
            _fail(
                where,
                f"needs first <= stop{'' if allow_empty else ' (at least one seed)'} and at most {MAX_SESSIONS:,} "
                f"seeds, got {v!r}",
            )
        return range(a, b)

    return check


def Bool(v: Any, where: str) -> bool:
    if not isinstance(v, bool):
        _fail(where, f"needs true or false, got {_shown(v)}")
    return v


def Tables(spec: dict[str, tuple[Check, Any]], most: int) -> Check:
    def check(v: Any, where: str) -> list[dict[str, Any]]:
        if not isinstance(v, list) or not 1 <= len(v) <= most:
            _fail(where, f"needs 1 to {most} tables")
        return [_read(t, spec, f"{where}[{k}]") for k, t in enumerate(v)]

    return check


def Names(v: Any, where: str) -> tuple[str, ...]:
    if not isinstance(v, list) or len(v) > MAX_STAGES:
        _fail(where, f"needs a list of at most {MAX_STAGES} stage names, got {_shown(v)}")
    return tuple(Str()(x, where) for x in v)


def _version(v: Any, where: str) -> int:
    if type(v) is not int or v not in READ_VERSIONS:
        _fail(where, f"this smartposer reads recipe versions {', '.join(map(str, READ_VERSIONS))}, got {_shown(v)}")
    return v


STAGE = {
    "name": (Str(), REQUIRED),
    "epochs": (Int(1, 10_000), REQUIRED),
    "patience": (Int(0, 10_000), None),
    "lr": (Num(0.0, 0.1, open_lo=True), REQUIRED),
    "average_from": (Int(0, 9_999), None),
}
BLOCK = {
    "program": (Str(PROGRAMS), REQUIRED),
    "seeds": (Seeds(), REQUIRED),
    "seconds": (Num(20.0, 3600.0), REQUIRED),
    "sensor_randomisation": (Num(0.0, 1.0), None),
}
DATA = {
    "procedural": (Tables(BLOCK, MAX_BLOCKS), REQUIRED),
    "mocap_train_seeds": (Seeds(allow_empty=True), range(0)),
    "mocap_seconds": (Num(10.0, 3600.0), 60.0),
    "transplant": (Num(0.0, 1.0), 0.0),
    "sensor_randomisation": (Num(0.0, 1.0), 0.0),
    "sensor_seed": (Int(0, MAX_SEED), 0),
    "held_out_uwb_family": (Str(), None),
    "realistic_imu": (Num(0.0, 1.0), 0.0),
}
VALIDATION = {
    "procedural_seeds": (Seeds(), REQUIRED),
    "procedural_seconds": (Num(20.0, 3600.0), 150.0),
    "mocap_seeds": (Seeds(allow_empty=True), range(0)),
    "mocap_seconds": (Num(10.0, 3600.0), 40.0),
}
TRAIN = {"seed": (Int(0, MAX_SEED), 0), "batch_size": (Int(1, 65_536), 32)}
QUICK = {
    "procedural_train_seeds": (Seeds(), None),
    "procedural_seconds": (Num(20.0, 600.0), None),
    "validation_procedural_seeds": (Seeds(), None),
    "mocap": (Bool, None),
    "epochs": (Int(1, 100), None),
    "real": (Bool, None),
}


def People(v: Any, where: str) -> tuple[str, ...]:
    if not isinstance(v, list) or len(v) > 200:
        _fail(where, f"needs a list of at most 200 person ids, got {_shown(v)}")
    return tuple(Str()(x, where) for x in v)


def Weights(v: Any, where: str) -> dict[str, float]:
    from .real_motion import BODY_SOURCES

    if not isinstance(v, dict) or not v:
        _fail(where, f"needs a table of source = weight ({', '.join(BODY_SOURCES)}), got {_shown(v)}")
    out = {Str(BODY_SOURCES)(k, f"{where}.{k}"): Num(0.0, 1.0)(x, f"{where}.{k}") for k, x in v.items()}
    if not sum(out.values()) > 0:
        _fail(where, "needs a weight above 0")
    return out


REAL = {
    "train_seeds": (Seeds(), REQUIRED),
    "seconds": (Num(10.0, 600.0), 60.0),
    "weights": (Weights, REQUIRED),
    "arm_transplant": (Num(0.0, 1.0), 0.0),
    "validation_people": (People, ()),
    "test_people": (People, ()),
    "validation_seed": (Int(0, MAX_SEED), 0),
    "realistic_imu": (Num(0.0, 1.0), None),
}


def _table(spec: dict[str, tuple[Check, Any]]) -> Check:
    return lambda v, where: _read(v, spec, where)


RECIPE = {
    "version": (_version, REQUIRED),
    "name": (Str(), REQUIRED),
    "data": (_table(DATA), REQUIRED),
    "validation": (_table(VALIDATION), REQUIRED),
    "train": (_table(TRAIN), REQUIRED),
    "stages": (Tables(STAGE, MAX_STAGES), REQUIRED),
    "average": (_table({"stages": (Names, REQUIRED)}), {"stages": ()}),
    "ablation": (_table({"imu_only": (Bool, True)}), {"imu_only": True}),
    "quick": (_table(QUICK), {}),
    "real": (_table(REAL), None),
}


def _stages(raw: list[dict[str, Any]], average: tuple[str, ...], w: str) -> tuple[Stage, ...]:
    stages = []
    for k, s in enumerate(raw):
        if s["average_from"] is not None and s["average_from"] >= s["epochs"]:
            _fail(
                f"{w}: stages[{k}].average_from", f"needs an epoch from 0 to {s['epochs'] - 1}, got {s['average_from']}"
            )
        stages.append(
            Stage(
                s["name"],
                s["epochs"],
                s["epochs"] if s["patience"] is None else s["patience"],
                s["lr"],
                s["average_from"],
            )
        )
    names = [s.name for s in stages]
    if len(set(names)) != len(names):
        _fail(f"{w}: stages", f"stage names must differ, got {names}")
    if any(n not in names for n in average) or len(set(average)) != len(average):
        _fail(f"{w}: [average].stages", f"needs distinct stage names among {names}, got {list(average)}")
    if len(average) == 1:
        _fail(f"{w}: [average].stages", "needs two or more stages, or none")
    return tuple(stages)


def _load_toml(path: Path) -> tuple[dict[str, Any], bytes]:
    """The file's TOML, read only as far as the size bound (a huge file is refused, never read whole)."""
    if path.is_symlink() or not path.is_file():
        raise UsageError(f"--recipe {path}: not a regular file")
    try:
        with path.open("rb") as f:
            raw = f.read(MAX_RECIPE_BYTES + 1)
    except OSError as exc:
        raise UsageError(f"--recipe {path}: cannot read it ({exc.strerror})") from None
    if len(raw) > MAX_RECIPE_BYTES:
        raise UsageError(f"--recipe {path}: larger than {MAX_RECIPE_BYTES // 1024} KiB, not a recipe")
    try:
        return tomllib.loads(raw.decode("utf-8")), raw
    except (UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
        raise UsageError(f"--recipe {path}: not valid TOML: {exc}") from None
    except RecursionError:
        raise UsageError(f"--recipe {path}: not valid TOML: arrays or tables nested too deeply") from None
    except ValueError as exc:  # an integer of more digits than Python converts (over 4,300)
        raise UsageError(f"--recipe {path}: not valid TOML: {exc}") from None


def parse_recipe(path: str | Path) -> Recipe:
    """Read and check a recipe file: every failure is one ``UsageError`` line naming the file and the key."""
    from smartposer.training.simulator.sensors import UWB_FAMILIES

    path = Path(path)
    doc, raw = _load_toml(path)
    w = str(path)
    r = _read(doc, RECIPE, w, top=True)
    d, v, t = r["data"], r["validation"], r["train"]
    blocks: list[ProceduralBlock] = []
    for k, b in enumerate(d["procedural"]):
        share = d["sensor_randomisation"] if b["sensor_randomisation"] is None else b["sensor_randomisation"]
        block = ProceduralBlock(b["program"], b["seeds"], b["seconds"], share)
        for other in blocks:
            if set(block.seeds) & set(other.seeds):
                _fail(
                    f"{w}: [data].procedural[{k}].seeds",
                    f"overlaps the seeds of an earlier block ({_span(other.seeds)})",
                )
        blocks.append(block)
    held = d["held_out_uwb_family"]
    if held is not None:
        Str(UWB_FAMILIES)(held, f"{w}: [data].held_out_uwb_family")
    quick = {k: x for k, x in r["quick"].items() if x is not None}
    recipe = Recipe(
        path=path,
        sha256=hashlib.sha256(raw).hexdigest(),
        name=r["name"],
        procedural=tuple(blocks),
        mocap_train_seeds=d["mocap_train_seeds"],
        mocap_seconds=d["mocap_seconds"],
        transplant=d["transplant"],
        sensor_randomisation=d["sensor_randomisation"],
        sensor_seed=d["sensor_seed"],
        held_out_uwb_family=held,
        realistic_imu=d["realistic_imu"],
        val_procedural_seeds=v["procedural_seeds"],
        val_procedural_seconds=v["procedural_seconds"],
        val_mocap_seeds=v["mocap_seeds"],
        val_mocap_seconds=v["mocap_seconds"],
        seed=t["seed"],
        batch_size=t["batch_size"],
        stages=_stages(r["stages"], r["average"]["stages"], w),
        average=r["average"]["stages"],
        imu_only=r["ablation"]["imu_only"],
        quick=quick,
        real=None if r["real"] is None else _real(r["real"], w),
    )
    _check_seeds(recipe, w)
    _check_seeds(recipe.quick_version(), f"{w}: [quick]")  # the smoke run keeps the same rules
    return recipe


def _real(t: dict[str, Any], w: str) -> RealPlan:
    plan = RealPlan(**t)
    try:
        plan.check_people()
    except UsageError as exc:
        raise UsageError(f"{w}: {exc}") from None
    return plan


def _check_seeds(recipe: Recipe, w: str) -> None:
    """Validation wearers and sessions are new, and the procedural test wearers are never trained or validated on."""
    from smartposer.training.data import TEST_SEEDS

    train_seeds = set(recipe.procedural_train_seeds)
    if train_seeds & set(recipe.val_procedural_seeds):
        _fail(
            f"{w}: [validation].procedural_seeds",
            "overlaps the training wearers' seeds: validation wearers must be new",
        )
    if set(recipe.mocap_train_seeds) & set(recipe.val_mocap_seeds):
        _fail(f"{w}: [validation].mocap_seeds", "overlaps [data].mocap_train_seeds")
    if (train_seeds | set(recipe.val_procedural_seeds)) & set(TEST_SEEDS):
        _fail(
            f"{w}: [data]",
            f"procedural seeds {TEST_SEEDS.start}-{TEST_SEEDS.stop - 1} are the test wearers: never train or "
            "validate on them",
        )


# ---------------------------------------------------------------------------------------------- data


def sensor_profile_for(recipe: Recipe, seed: int, share: float | None = None, realistic: float | None = None):
    """The ``SensorProfile`` of training session ``seed`` (None: the fixed models), from its own stream;
    ``share``: the chance of a random profile (a procedural block's; default the recipe's); ``realistic``: the
    chance that a random profile takes realistic IMU errors (``[real]``'s own; default ``[data].realistic_imu``)."""
    from smartposer.training.simulator.sensors import SensorProfile

    rng = np.random.default_rng([recipe.sensor_seed, int(seed)])
    if rng.random() >= (recipe.sensor_randomisation if share is None else share):
        return None
    exclude = (recipe.held_out_uwb_family,) if recipe.held_out_uwb_family else ()
    profile = SensorProfile.random(rng, exclude=exclude)
    # drawn after random's own draws, so a recipe without the key makes the same profiles as before it existed
    realistic = recipe.realistic_imu if realistic is None else realistic
    if realistic and rng.random() < realistic:
        profile = profile.with_realistic_imu(rng)
    return profile


#: work for ``_parallel``'s forked processes (set just before the fork, cleared after)
_TASKS: list[Callable[[], Any]] = []


def _run_task(k: int) -> Any:
    return _TASKS[k]()


def _close(pool: Any) -> None:
    """Let a finished pool's workers exit on their own before the ``with`` block's ``terminate``: a worker inherits the
    CLI's SIGTERM handler, and when the kernel hands terminate's SIGTERM to one of its other threads (tqdm's monitor)
    while the main thread waits in C for the next task, the handler never runs and ``terminate`` joins it forever
    (run 12's ``train --jobs 2`` hung so after writing both checkpoints, before ``recipe_run.json``)."""
    pool.close()
    pool.join()


def _parallel(tasks: list[Callable[[], Any]], workers: int) -> list:
    """``[t() for t in tasks]``, in order, by ``workers`` forked processes when more than one."""
    if workers <= 1 or len(tasks) <= 1:
        return [t() for t in tasks]
    import multiprocessing as mp

    _TASKS[:] = tasks
    try:
        with mp.get_context("fork").Pool(min(workers, len(tasks))) as pool:
            done = pool.map(_run_task, range(len(tasks)), chunksize=1)
            _close(pool)
            return done
    finally:
        _TASKS.clear()


def build_sets(
    recipe: Recipe, log: Callable[[str], None] = logger.info, workers: int = 1, motion_dir: Path | None = None
) -> tuple[list, list, str]:
    """(training recordings, validation recordings, a provenance note) as the recipe declares them; ``workers``
    processes simulate the sessions (each session is made from its own seed: the same recordings either way);
    ``motion_dir``: the motion library's folder, for a recipe with ``[real]``."""
    from smartposer.training.simulator.procedural import simulate_session

    t0 = time.perf_counter()

    def session(s: int, seconds: float, program: str, share: float | None = None) -> Callable[[], Any]:
        wide, extended = program == "wide", program in ("extended", "wide")
        return lambda: _named(
            simulate_session(s, seconds, extended=extended, wide=wide, sensors=sensor_profile_for(recipe, s, share)),
            f"procedural wearer {s} ({program} program)",
        )

    n_train, n_val = len(recipe.procedural_train_seeds), len(recipe.val_procedural_seeds)
    made = _parallel(
        [session(s, b.seconds, b.program, b.sensor_randomisation) for b in recipe.procedural for s in b.seeds]
        + [session(s, recipe.val_procedural_seconds, recipe.program) for s in recipe.val_procedural_seeds]
        + [session(s, recipe.val_procedural_seconds, "plain", 0.0) for s in recipe.val_procedural_seeds],
        workers,
    )
    train, val = made[:n_train], made[n_train : n_train + 2 * n_val]
    log(f"procedural: {len(train)} training, {len(val)} validation sessions in {time.perf_counter() - t0:.0f} s")
    note = (
        "procedural simulation: "
        + "; ".join(b.label for b in recipe.procedural)
        + f" (train, UWB family {recipe.held_out_uwb_family or 'none'} held out"
        + (f", {recipe.realistic_imu:.0%} of the randomised with realistic IMU errors" if recipe.realistic_imu else "")
        + "), wearers "
        f"{_span(recipe.val_procedural_seeds)} (validation, {recipe.program} program with randomised sensors and "
        "the plain program with the fixed ones)"
    )
    if len(recipe.mocap_train_seeds) or len(recipe.val_mocap_seeds):
        from smartposer.training.simulator import mocap_sets as ms

        t1 = time.perf_counter()
        train_clips, dev_clips = ms.split(ms.clips())

        def mocap_train(s: int) -> Callable[[], Any]:
            return lambda: _named(
                ms.training_sessions(
                    [s],
                    recipe.mocap_seconds,
                    train_clips=train_clips,
                    transplant=recipe.transplant,
                    sensors=lambda x: sensor_profile_for(recipe, x),
                )[0],
                f"mocap session {s}",
            )

        def mocap_val(name: str, s: int) -> Callable[[], Any]:
            return lambda: _named(
                ms.test_sessions([s], recipe.val_mocap_seconds, test_clips={name: dev_clips[name]})[0],
                f"mocap session {s} ({name})",
            )

        n = len(recipe.mocap_train_seeds)
        made = _parallel(
            [mocap_train(s) for s in recipe.mocap_train_seeds]
            + [mocap_val(c, s) for c in dev_clips for s in recipe.val_mocap_seeds],
            workers,
        )
        train += made[:n]
        val += made[n:]
        log(
            f"motion capture: {len(recipe.mocap_train_seeds)} training, {len(recipe.val_mocap_seeds) * len(dev_clips)} "
            f"validation sessions in {time.perf_counter() - t1:.0f} s"
        )
        note += (
            f"; motion capture with simulated sensors: DeepMimic training clips {sorted(train_clips)}, sessions "
            f"{_span(recipe.mocap_train_seeds)} ({recipe.mocap_seconds:g} s, transplant {recipe.transplant:g}); "
            f"validation on the development clips {list(dev_clips)} (whole clips never trained on), wearers "
            f"{_span(recipe.val_mocap_seeds)}, {recipe.val_mocap_seconds:g} s"
        )
    if recipe.real is not None:
        t2 = time.perf_counter()
        more_train, more_val, real_note = _real_sets(recipe, recipe.real, motion_dir, workers)
        train += more_train
        val += more_val
        note += real_note
        took = time.perf_counter() - t2
        log(f"real motion: {len(more_train)} training, {len(more_val)} validation sessions in {took:.0f} s")
    return train, val, note


def _real_sets(recipe: Recipe, plan: RealPlan, motion_dir: Path | None, workers: int) -> tuple[list, list, str]:
    """The ``[real]`` table's training and validation sessions (``real_motion``), from ``motion_dir``."""
    from . import real_motion

    if motion_dir is None:
        raise UsageError(
            f"{recipe.path}: [real] trains on the motion library: pass --motion-dir DIR (the folder of its archives "
            "or files; `smartposer data check DIR` verifies it)"
        )
    bodies, arms = real_motion.training_pool(motion_dir, plan)

    def one(seed: int) -> Callable[[], Any]:
        plan_one = replace(plan, train_seeds=range(seed, seed + 1))
        return lambda: real_motion.training_sessions(bodies, arms, plan_one, lambda x: real_profile_for(recipe, x))[0]

    train = _parallel([one(s) for s in plan.train_seeds], workers)
    val = real_motion.held_out_sessions(motion_dir, plan, "validation")
    n_bodies = sum(len(v) for v in bodies.values())
    note = (
        f"; motion capture with simulated sensors, real people (motion library): sessions {_span(plan.train_seeds)} "
        f"({plan.seconds:g} s) of {n_bodies} pieces of the training people's takes (weights {plan.weights}), "
        f"{plan.arm_transplant:g} of them with a TUM-HRC arm ({len(arms)} pieces); validation people "
        f"{', '.join(plan.validation_people)} and every {real_motion.TUM_VALIDATION_EVERY}th TUM-HRC take; test "
        f"people (never trained on or chosen by) {', '.join(plan.test_people)}"
        + (f"; {plan.realistic_imu:.0%} of their randomised with realistic IMU errors" if plan.realistic_imu else "")
    )
    return train, val, note


def real_profile_for(recipe: Recipe, seed: int):
    """The ``SensorProfile`` of ``[real]`` training session ``seed``: ``sensor_profile_for``'s, with the table's own
    ``realistic_imu`` share where it sets one (a recipe without the key makes the same profiles as before it)."""
    return sensor_profile_for(recipe, seed, realistic=recipe.real.realistic_imu if recipe.real else None)


def validation_parts(recipe: Recipe) -> dict[str, list]:
    """The recipe's validation recordings, processed, by part (in ``build_sets``' order), without simulating
    its training set: the first block's program with randomised sensors, the plain program with the fixed
    ones, and the development clips when the recipe has them (never the ``[real]`` people: those are
    ``smartposer evaluate --set library``'s, which reads the motion library)."""
    from .data import processed

    bare = replace(
        recipe,
        procedural=tuple(replace(b, seeds=range(0)) for b in recipe.procedural),
        mocap_train_seeds=range(0),
        real=None,
    )
    _, val, _ = build_sets(bare, log=lambda _m: None)
    recs, n = processed(val), len(recipe.val_procedural_seeds)
    parts = {f"{recipe.program} program, randomised sensors": recs[:n], "plain program, fixed sensors": recs[n : 2 * n]}
    if len(recs) > 2 * n:
        parts["development clips"] = recs[2 * n :]
    return parts


def _named(rec: Any, source: str) -> Any:
    """``rec`` with its source named (a simulated recording is ``<memory>``), so a dropped one can be told."""
    return replace(rec, source=source)


def _span(r: range) -> str:
    return "none" if not len(r) else f"{r.start}-{r.stop - 1}"


# ------------------------------------------------------------------------------------------ training


def git_commit(repo: Path | None = None) -> str:
    """``git rev-parse HEAD`` of the code's repository, ``+dirty`` when tracked files differ from it."""
    repo = repo or Path(__file__).resolve().parents[1]
    try:
        head = subprocess.run(["git", "-C", str(repo), "rev-parse", "HEAD"], capture_output=True, text=True, timeout=10)
        dirty = subprocess.run(
            ["git", "-C", str(repo), "status", "--porcelain", "--untracked-files=no"],
            capture_output=True,
            text=True,
            timeout=10,
        )
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    if head.returncode != 0:
        return "unknown"
    return head.stdout.strip() + ("+dirty" if dirty.stdout.strip() else "")


@dataclass
class ModelRun:
    kind: str
    path: Path
    val_cm: float
    kept: str
    stages: list[dict]
    seconds: float


def prepare(
    recipe: Recipe,
    quick: bool = False,
    log: Callable[[str], None] = logger.info,
    workers: int = 1,
    motion_dir: Path | None = None,
) -> tuple[list, list, str]:
    """The recipe's (or its ``[quick]`` run's) training and validation sets, processed, and their note."""
    from .data import processed

    t0 = time.perf_counter()
    tr_recs, va_recs, note = build_sets(recipe.quick_version() if quick else recipe, log, workers, motion_dir)
    # a simulated session the reference pipeline refuses (as it would a real one: e.g. a wearer who moved
    # during calibration) is counted and dropped; the validation set must be whole
    tr, dropped = processed(tr_recs, drop_failed=True)
    va = processed(va_recs)
    for msg in dropped:
        log(f"dropped a training session: {msg}")
    if dropped:
        note += f"; {len(dropped)} of {len(tr_recs)} training sessions dropped by the pipeline ({'; '.join(dropped)})"
    if len(tr) < max(1, len(tr_recs) // 2):
        raise DatasetTooSmall(f"{len(dropped)} of {len(tr_recs)} training sessions failed processing")
    log(
        f"data: {len(tr)} training, {len(va)} validation sessions, {sum(len(x.t) for x in tr)} training frames, "
        f"ready in {time.perf_counter() - t0:.0f} s"
    )
    return tr, va, note


def train_model(
    recipe: Recipe,
    kind: str,
    out_dir: Path,
    quick: bool = False,
    seed_offset: int = 0,
    threads: int = 1,
    log: Callable[[str], None] = logger.info,
    commit: str | None = None,
    data: tuple[list, list, str] | None = None,
    motion_dir: Path | None = None,
) -> ModelRun:
    """One of the recipe's models (``full``: UWB+IMU, or ``imu_only``): data (``data``: ``prepare``'s, made once
    for both models), stages in order, each from the last one's kept weights, then the stages' weight mean
    (``swa_utils.AveragedModel``) if it validates better, saved as ``out_dir / FILES[kind]`` with the
    recipe's provenance (``commit``: the code's, read when the run began)."""
    import torch
    from torch.optim.swa_utils import AveragedModel

    from smartposer.export.checkpoint import save_checkpoint
    from smartposer.runtime_ref import layout

    from .config import TrainConfig
    from .train import train, validation_mpjpe

    commit = commit or git_commit()
    torch.set_num_threads(threads)
    t0 = time.perf_counter()
    r = recipe.quick_version() if quick else recipe
    imu_only = kind == "imu_only"
    tr, va, note = data if data is not None else prepare(recipe, quick, log, motion_dir=motion_dir)
    cm = layout.REPORT_ARM_SPAN_M * 100
    model, kept, history, mean = None, "", [], None
    for k, st in enumerate(r.stages):
        cfg = TrainConfig(
            epochs=st.epochs,
            patience=st.patience,
            seed=r.seed + seed_offset + 101 * k,
            imu_only=imu_only,
            batch_size=r.batch_size,
            lr=st.lr,
            average_from=st.average_from,
            threads=threads,
        )

        def stage_log(m: str, name: str = st.name) -> None:
            log(f"[{kind}/{name}] {m}")

        res = train(tr, va, cfg, progress=False, log=stage_log, init=model)
        model, kept = res.model, st.name
        if st.name in r.average:
            mean = AveragedModel(model) if mean is None else mean
            mean.update_parameters(model)
        history.append(
            {
                "stage": st.name,
                "epochs_run": res.epochs,
                "best_epoch": res.best_epoch,
                "averaged_epochs": res.averaged_epochs,
                "val_cm_at_1p7m": round(res.best_val_mpjpe_span * cm, 3),
                "seconds_per_epoch": round(res.seconds_per_epoch, 2),
                "lr": st.lr,
                "seed": cfg.seed,
            }
        )
        log(f"[{kind}/{st.name}] {res.epochs} epochs, validation {res.best_val_mpjpe_span * cm:.2f} cm (1.7 m span)")
    assert model is not None
    best_val = validation_mpjpe(model, va, imu_only)
    if mean is not None:
        averaged = cast("SmartPoser", mean.module)  # AveragedModel's deep copy of the SmartPoser it was built on
        mean_val = validation_mpjpe(averaged, va, imu_only)
        log(
            f"[{kind}] the mean of stages {', '.join(r.average)}: validation {mean_val * cm:.2f} cm against the last "
            f"stage's {best_val * cm:.2f}"
        )
        history.append({"stage": "average of " + "+".join(r.average), "val_cm_at_1p7m": round(mean_val * cm, 3)})
        if mean_val < best_val:
            model, best_val, kept = averaged.eval(), mean_val, "the mean of stages " + ", ".join(r.average)
    seconds = time.perf_counter() - t0
    out = out_dir / FILES[kind]
    meta = {
        "trained": "yes",
        "command": f"smartposer train --recipe {recipe.path}"
        + (" --quick" if quick else "")
        + (f" --seed-offset {seed_offset}" if seed_offset else "")
        + (f" --motion-dir {motion_dir}" if motion_dir is not None and r.real is not None else ""),
        "recipe": str(recipe.path),
        "recipe_sha256": recipe.sha256,
        "git_commit": commit,
        "quick": quick,
        "seed": r.seed + seed_offset,
        "imu_only": imu_only,
        "init": "scratch",
        "data": note,
        "kept": kept,
        "best_val_mpjpe_cm_at_1p7m": round(best_val * cm, 2),
        "stages": json.dumps(history),
        "train_seconds": round(seconds, 1),
    }
    save_checkpoint(model, out, meta=meta)
    log(f"[{kind}] wrote {out}: {kept}, validation {best_val * cm:.2f} cm, {seconds / 60:.1f} min")
    return ModelRun(kind, out, round(best_val * cm, 3), kept, history, seconds)


#: the prepared sets a forked job trains on (``run_recipe`` with ``jobs`` 2: made once, shared copy-on-write)
_SHARED: dict[str, Any] = {}


def _job(args: tuple) -> ModelRun:
    kind, out_dir, quick, seed_offset, threads, commit, motion_dir = args
    return train_model(
        _SHARED["recipe"],
        kind,
        Path(out_dir),
        quick,
        seed_offset,
        threads,
        log=lambda m: logger.info("%s %s", time.strftime("%H:%M:%S"), m),  # the CLI's pipe-safe handler, forked
        commit=commit,
        data=_SHARED["data"],
        motion_dir=motion_dir,
    )


def is_run_summary(path: Path) -> None:
    """Accepts a ``recipe_run.json`` this command wrote (a JSON object with its keys); raises on anything else."""
    json_with_keys("recipe", "recipe_sha256", "models", max_bytes=1 << 20)(path)


def check_outputs(out_dir: Path, kinds: list[str], force: bool) -> None:
    """Before any data is made: ``out_dir`` is a folder (or will be), and each output in it (the checkpoints and
    ``recipe_run.json``) is new, or with ``force`` one of ours; a link, a foreign file or folder is refused."""
    from smartposer.export.checkpoint import load_checkpoint

    if out_dir.is_symlink() or (out_dir.exists() and not out_dir.is_dir()):
        raise UsageError(f"--out-dir {out_dir}: exists and is not a folder")
    for k in kinds:
        check_replaceable(out_dir / FILES[k], force, load_checkpoint, "checkpoint", UsageError)
    check_replaceable(out_dir / RUN_SUMMARY, force, is_run_summary, "recipe run summary", UsageError)


def run_recipe(
    recipe_path: Path,
    out_dir: Path,
    quick: bool = False,
    force: bool = False,
    jobs: int = 1,
    seed_offset: int = 0,
    threads: int = 1,
    log: Callable[[str], None] = logger.info,
    data_workers: int = 1,
    motion_dir: Path | None = None,
) -> list[ModelRun]:
    """``smartposer train --recipe``: every model of the recipe into ``out_dir``; the data made once (by
    ``data_workers`` processes), then ``jobs`` 2 trains the two models in parallel processes. Writes
    ``recipe_run.json``."""
    recipe = parse_recipe(recipe_path)
    if not 1 <= jobs <= 2:
        raise UsageError(f"--jobs {jobs}: 1 or 2 (one process per model)")
    if not 1 <= data_workers <= 16:
        raise UsageError(f"--data-workers {data_workers}: 1 to 16")
    kinds = [k for k in MODELS if k == "full" or recipe.imu_only]
    real = (recipe.quick_version() if quick else recipe).real
    if real is not None and motion_dir is None:
        _real_sets(recipe, real, None, 1)  # refuses: before any output or data is made
    check_outputs(out_dir, kinds, force)
    out_dir.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    commit = git_commit()  # now: the worktree may change while the run goes on
    data = prepare(recipe, quick, log, data_workers, motion_dir)
    if jobs == 1 or len(kinds) == 1:
        runs = [
            train_model(recipe, k, out_dir, quick, seed_offset, threads, log, commit, data, motion_dir) for k in kinds
        ]
    else:  # one process per model, forked after the data is made (no torch thread pool has started yet)
        import multiprocessing as mp

        _SHARED.update(recipe=recipe, data=data)
        try:
            with mp.get_context("fork").Pool(len(kinds)) as pool:
                jobs_args = [(k, str(out_dir), quick, seed_offset, threads, commit, motion_dir) for k in kinds]
                runs = pool.map(_job, jobs_args)
                _close(pool)
        finally:
            _SHARED.clear()
    summary = {
        "recipe": str(recipe.path),
        "recipe_sha256": recipe.sha256,
        "git_commit": commit,
        "quick": quick,
        "seed_offset": seed_offset,
        "wall_seconds": round(time.perf_counter() - t0, 1),
        "models": [
            {
                "kind": m.kind,
                "path": str(m.path),
                "val_cm_at_1p7m": m.val_cm,
                "kept": m.kept,
                "stages": m.stages,
                "seconds": round(m.seconds, 1),
            }
            for m in runs
        ],
    }
    atomic_write(
        out_dir / RUN_SUMMARY,
        lambda tmp: tmp.write_text(json.dumps(summary, indent=2)),
        replaces=is_run_summary,
        what="recipe run summary",
    )
    return runs
