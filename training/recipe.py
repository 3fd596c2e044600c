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
import subprocess
import time
import tomllib
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from smartposer.runtime_ref.errors import DatasetTooSmall, UsageError

from .config import MAX_GEOMETRY_WEIGHT

logger = logging.getLogger(__name__)

RECIPE_VERSION = 3
#: recipe versions this smartposer reads (2 has no [full] table: its full model starts from scratch)
READ_VERSIONS = (2, 3)
MAX_RECIPE_BYTES = 64 * 1024
PROGRAMS = ("plain", "extended", "wide")
MAX_SEED = 2**31 - 1
MAX_SESSIONS = 5000
MAX_STAGES = 16
MAX_BLOCKS = 8
MODELS = ("full", "imu_only")
FILES = {"full": "smartposer_default.pt", "imu_only": "smartposer_imu_only.pt"}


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
    full_init: str = "scratch"
    """``imu_only``: the UWB+IMU model starts from the IMU-only model's kept weights (``uwb_start``) and runs
    ``full_stages``; ``scratch``: it runs ``stages`` from a fresh initialisation, as the ablation does."""
    full_stages: tuple[Stage, ...] = ()
    full_average: tuple[str, ...] = ()
    distance_dropout: float = 0.0
    """The share of the UWB+IMU model's training windows whose distance the pose network does not get
    (``TrainConfig.distance_dropout``); the IMU-only model never gets it."""
    distance_mark: bool = False
    """Mark the dropped windows for the pose network (``TrainConfig.distance_mark``); needs ``distance_dropout``."""
    geometry_loss: float = 0.0
    """The geometry loss's weight (``TrainConfig.geometry_loss``), for both models."""

    def starts_from_imu_only(self, kind: str) -> bool:
        """Whether ``kind`` (``full`` or ``imu_only``) trains from the IMU-only model's kept weights."""
        return kind == "full" and self.full_init == "imu_only"

    def stages_for(self, kind: str) -> tuple[tuple[Stage, ...], tuple[str, ...]]:
        """The stages and averaged stage names that train ``kind`` (``full`` or ``imu_only``)."""
        if self.starts_from_imu_only(kind):
            return self.full_stages, self.full_average
        return self.stages, self.average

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
            stages=tuple(_quick_stage(s, q) for s in self.stages),
            full_stages=tuple(_quick_stage(s, q) for s in self.full_stages),
        )


def _quick_stage(s: Stage, q: dict[str, Any]) -> Stage:
    return replace(s, epochs=q.get("epochs", 1), patience=1, average_from=None if s.average_from is None else 0)


# ------------------------------------------------------------------------------------------- parsing


def _fail(where: str, msg: str):
    raise UsageError(f"{where}: {msg}")


def _keys(table: Any, allowed: set[str], required: set[str], where: str) -> dict:
    if not isinstance(table, dict):
        _fail(where, f"must be a table, got {type(table).__name__}")
    unknown = sorted(set(table) - allowed)
    if unknown:
        _fail(where, f"unknown key {unknown[0]!r} (known: {', '.join(sorted(allowed))})")
    missing = sorted(required - set(table))
    if missing:
        _fail(where, f"missing key {missing[0]!r}")
    return table


def _int(v: Any, where: str, lo: int, hi: int) -> int:
    if isinstance(v, bool) or not isinstance(v, int) or not lo <= v <= hi:
        _fail(where, f"needs a whole number from {lo:,} to {hi:,}, got {v!r}")
    return v


def _num(v: Any, where: str, lo: float, hi: float, open_lo: bool = False) -> float:
    if (
        isinstance(v, bool)
        or not isinstance(v, (int, float))
        or not np.isfinite(v)
        or v > hi
        or v < lo
        or (open_lo and v == lo)
    ):
        _fail(
            where,
            f"needs a number {'above' if open_lo else 'from'} {lo:g} {'and at most' if open_lo else 'to'} {hi:g}, "
            f"got {v!r}",
        )
    return float(v)


def _str(v: Any, where: str, choices: tuple[str, ...] | None = None) -> str:
    if not isinstance(v, str) or not v or len(v) > 100 or (choices and v not in choices):
        _fail(where, f"needs {'one of ' + ', '.join(choices) if choices else 'a name (1-100 characters)'}, got {v!r}")
    return v


def _seeds(v: Any, where: str, allow_empty: bool = False) -> range:
    if not isinstance(v, list) or len(v) != 2:
        _fail(where, f"needs [first, stop): two whole numbers, got {v!r}")
    a, b = (_int(x, where, 0, MAX_SEED) for x in v)
    if b < a or (b == a and not allow_empty) or b - a > MAX_SESSIONS:
        _fail(
            where,
            f"needs first <= stop{'' if allow_empty else ' (at least one seed)'} and at most {MAX_SESSIONS:,} seeds, "
            f"got {v!r}",
        )
    return range(a, b)


def _bool(v: Any, where: str) -> bool:
    if not isinstance(v, bool):
        _fail(where, f"needs true or false, got {v!r}")
    return v


def _stages(raw: Any, average: Any, w: str, aw: str) -> tuple[tuple[Stage, ...], tuple[str, ...]]:
    """A list of stage tables (at ``w``) and the names of those averaged (at ``aw``), checked."""
    if not isinstance(raw, list) or not 1 <= len(raw) <= MAX_STAGES:
        _fail(w, f"needs 1 to {MAX_STAGES} stage tables")
    stages = []
    for k, s in enumerate(raw):
        sw = f"{w}[{k}]"
        _keys(s, {"name", "epochs", "patience", "lr", "average_from"}, {"name", "epochs", "lr"}, sw)
        epochs = _int(s["epochs"], f"{sw}.epochs", 1, 10_000)
        avg = s.get("average_from")
        stages.append(
            Stage(
                name=_str(s["name"], f"{sw}.name"),
                epochs=epochs,
                patience=_int(s.get("patience", epochs), f"{sw}.patience", 0, 10_000),
                lr=_num(s["lr"], f"{sw}.lr", 0.0, 0.1, open_lo=True),
                average_from=None if avg is None else _int(avg, f"{sw}.average_from", 0, epochs - 1),
            )
        )
    names = [s.name for s in stages]
    if len(set(names)) != len(names):
        _fail(w, f"stage names must differ, got {names}")
    if not isinstance(average, list) or any(n not in names for n in average) or len(set(average)) != len(average):
        _fail(aw, f"needs distinct stage names among {names}, got {average!r}")
    if len(average) == 1:
        _fail(aw, "needs two or more stages, or none")
    return tuple(stages), tuple(average)


def parse_recipe(path: str | Path) -> Recipe:
    """Read and check a recipe file: every failure is one ``UsageError`` line naming the file and the key."""
    from smartposer.training.simulator.sensors import UWB_FAMILIES

    path = Path(path)
    if not path.is_file():
        raise UsageError(f"--recipe {path}: not a regular file")
    raw = path.read_bytes()[: MAX_RECIPE_BYTES + 1]
    if len(raw) > MAX_RECIPE_BYTES:
        raise UsageError(f"--recipe {path}: larger than {MAX_RECIPE_BYTES // 1024} KiB, not a recipe")
    try:
        doc = tomllib.loads(raw.decode("utf-8"))
    except (UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
        raise UsageError(f"--recipe {path}: not valid TOML: {exc}") from None
    w = str(path)
    _keys(
        doc,
        {"version", "name", "data", "validation", "train", "stages", "average", "ablation", "quick", "full"},
        {"version", "name", "data", "validation", "train", "stages"},
        w,
    )
    if doc["version"] not in READ_VERSIONS or isinstance(doc["version"], bool):
        _fail(
            f"{w}: version",
            f"this smartposer reads recipe versions {', '.join(map(str, READ_VERSIONS))}, got {doc['version']!r}",
        )
    if "full" in doc and doc["version"] < 3:
        _fail(f"{w}: [full]", "needs recipe version 3")
    d = _keys(
        doc["data"],
        {
            "procedural",
            "mocap_train_seeds",
            "mocap_seconds",
            "transplant",
            "sensor_randomisation",
            "sensor_seed",
            "held_out_uwb_family",
        },
        {"procedural"},
        f"{w}: [data]",
    )
    randomisation = _num(d.get("sensor_randomisation", 0.0), f"{w}: [data].sensor_randomisation", 0.0, 1.0)
    blocks_raw = d["procedural"]
    if not isinstance(blocks_raw, list) or not 1 <= len(blocks_raw) <= MAX_BLOCKS:
        _fail(f"{w}: [data].procedural", f"needs 1 to {MAX_BLOCKS} [[data.procedural]] tables")
    blocks: list[ProceduralBlock] = []
    for k, b in enumerate(blocks_raw):
        bw = f"{w}: [data].procedural[{k}]"
        _keys(b, {"program", "seeds", "seconds", "sensor_randomisation"}, {"program", "seeds", "seconds"}, bw)
        block = ProceduralBlock(
            program=_str(b["program"], f"{bw}.program", PROGRAMS),
            seeds=_seeds(b["seeds"], f"{bw}.seeds"),
            seconds=_num(b["seconds"], f"{bw}.seconds", 20.0, 3600.0),
            sensor_randomisation=_num(
                b.get("sensor_randomisation", randomisation), f"{bw}.sensor_randomisation", 0.0, 1.0
            ),
        )
        for other in blocks:
            if set(block.seeds) & set(other.seeds):
                _fail(f"{bw}.seeds", f"overlaps the seeds of an earlier block ({_span(other.seeds)})")
        blocks.append(block)
    v = _keys(
        doc["validation"],
        {"procedural_seeds", "procedural_seconds", "mocap_seeds", "mocap_seconds"},
        {"procedural_seeds"},
        f"{w}: [validation]",
    )
    train_keys = {"seed", "batch_size", "distance_dropout", "distance_mark", "geometry_loss"}
    t = _keys(doc["train"], train_keys, set(), f"{w}: [train]")
    avg_t = _keys(doc.get("average", {"stages": []}), {"stages"}, {"stages"}, f"{w}: [average]")
    stages, average = _stages(doc["stages"], avg_t["stages"], f"{w}: stages", f"{w}: [average].stages")
    full_init, full_stages, full_average = "scratch", (), ()
    if "full" in doc:
        fw = f"{w}: [full]"
        f = _keys(doc["full"], {"init", "stages", "average"}, {"init"}, fw)
        full_init = _str(f["init"], f"{fw}.init", ("scratch", "imu_only"))
        if full_init == "imu_only":
            if "stages" not in f:
                _fail(f"{fw}.stages", 'init = "imu_only" needs the [[full.stages]] that teach it the distance')
            full_stages, full_average = _stages(f["stages"], f.get("average", []), f"{fw}.stages", f"{fw}.average")
        elif "stages" in f or "average" in f:
            _fail(fw, 'stages and average belong to init = "imu_only"; a model from scratch runs [[stages]]')
    abl = _keys(doc.get("ablation", {}), {"imu_only"}, set(), f"{w}: [ablation]")
    q_raw = _keys(
        doc.get("quick", {}),
        {"procedural_train_seeds", "procedural_seconds", "validation_procedural_seeds", "mocap", "epochs"},
        set(),
        f"{w}: [quick]",
    )
    quick: dict[str, Any] = {}
    if "procedural_train_seeds" in q_raw:
        quick["procedural_train_seeds"] = _seeds(
            q_raw["procedural_train_seeds"], f"{w}: [quick].procedural_train_seeds"
        )
    if "validation_procedural_seeds" in q_raw:
        quick["validation_procedural_seeds"] = _seeds(
            q_raw["validation_procedural_seeds"], f"{w}: [quick].validation_procedural_seeds"
        )
    if "procedural_seconds" in q_raw:
        quick["procedural_seconds"] = _num(q_raw["procedural_seconds"], f"{w}: [quick].procedural_seconds", 20.0, 600.0)
    if "mocap" in q_raw:
        quick["mocap"] = _bool(q_raw["mocap"], f"{w}: [quick].mocap")
    if "epochs" in q_raw:
        quick["epochs"] = _int(q_raw["epochs"], f"{w}: [quick].epochs", 1, 100)
    held = d.get("held_out_uwb_family")
    recipe = Recipe(
        path=path,
        sha256=hashlib.sha256(raw).hexdigest(),
        name=_str(doc["name"], f"{w}: name"),
        procedural=tuple(blocks),
        mocap_train_seeds=_seeds(
            d.get("mocap_train_seeds", [0, 0]), f"{w}: [data].mocap_train_seeds", allow_empty=True
        ),
        mocap_seconds=_num(d.get("mocap_seconds", 60.0), f"{w}: [data].mocap_seconds", 10.0, 3600.0),
        transplant=_num(d.get("transplant", 0.0), f"{w}: [data].transplant", 0.0, 1.0),
        sensor_randomisation=randomisation,
        sensor_seed=_int(d.get("sensor_seed", 0), f"{w}: [data].sensor_seed", 0, MAX_SEED),
        held_out_uwb_family=None if held is None else _str(held, f"{w}: [data].held_out_uwb_family", UWB_FAMILIES),
        val_procedural_seeds=_seeds(v["procedural_seeds"], f"{w}: [validation].procedural_seeds"),
        val_procedural_seconds=_num(
            v.get("procedural_seconds", 150.0), f"{w}: [validation].procedural_seconds", 20.0, 3600.0
        ),
        val_mocap_seeds=_seeds(v.get("mocap_seeds", [0, 0]), f"{w}: [validation].mocap_seeds", allow_empty=True),
        val_mocap_seconds=_num(v.get("mocap_seconds", 40.0), f"{w}: [validation].mocap_seconds", 10.0, 3600.0),
        seed=_int(t.get("seed", 0), f"{w}: [train].seed", 0, MAX_SEED),
        batch_size=_int(t.get("batch_size", 32), f"{w}: [train].batch_size", 1, 65_536),
        stages=stages,
        average=average,
        imu_only=_bool(abl.get("imu_only", True), f"{w}: [ablation].imu_only"),
        quick=quick,
        full_init=full_init,
        full_stages=full_stages,
        full_average=full_average,
        distance_dropout=_num(t.get("distance_dropout", 0.0), f"{w}: [train].distance_dropout", 0.0, 1.0),
        distance_mark=_bool(t.get("distance_mark", False), f"{w}: [train].distance_mark"),
        geometry_loss=_num(t.get("geometry_loss", 0.0), f"{w}: [train].geometry_loss", 0.0, MAX_GEOMETRY_WEIGHT),
    )
    if recipe.distance_mark and not recipe.distance_dropout:
        _fail(f"{w}: [train].distance_mark", "marks the windows distance_dropout drops: give it a share above 0")
    if full_init == "imu_only" and not recipe.imu_only:
        _fail(f"{w}: [full].init", "starts from the IMU-only model, which [ablation].imu_only = false does not train")
    train_seeds = set(recipe.procedural_train_seeds)
    if train_seeds & set(recipe.val_procedural_seeds):
        _fail(
            f"{w}: [validation].procedural_seeds",
            "overlaps the seeds of a [[data.procedural]] block: validation wearers must be new",
        )
    if set(recipe.mocap_train_seeds) & set(recipe.val_mocap_seeds):
        _fail(f"{w}: [validation].mocap_seeds", "overlaps [data].mocap_train_seeds")
    from smartposer.training.data import TEST_SEEDS

    if (train_seeds | set(recipe.val_procedural_seeds)) & set(TEST_SEEDS):
        _fail(
            f"{w}: [data]",
            f"procedural seeds {TEST_SEEDS.start}-{TEST_SEEDS.stop - 1} are the test wearers: "
            "never train or validate on them",
        )
    return recipe


# ---------------------------------------------------------------------------------------------- data


def sensor_profile_for(recipe: Recipe, seed: int, share: float | None = None):
    """The ``SensorProfile`` of training session ``seed`` (None: the fixed models), from its own stream;
    ``share``: the chance of a random profile (a procedural block's; default the recipe's)."""
    from smartposer.training.simulator.sensors import SensorProfile

    rng = np.random.default_rng([recipe.sensor_seed, int(seed)])
    if rng.random() >= (recipe.sensor_randomisation if share is None else share):
        return None
    exclude = (recipe.held_out_uwb_family,) if recipe.held_out_uwb_family else ()
    return SensorProfile.random(rng, exclude=exclude)


#: work for ``_parallel``'s forked processes (set just before the fork, cleared after)
_TASKS: list[Callable[[], Any]] = []


def _run_task(k: int) -> Any:
    return _TASKS[k]()


def _parallel(tasks: list[Callable[[], Any]], workers: int) -> list:
    """``[t() for t in tasks]``, in order, by ``workers`` forked processes when more than one."""
    if workers <= 1 or len(tasks) <= 1:
        return [t() for t in tasks]
    import multiprocessing as mp

    _TASKS[:] = tasks
    try:
        with mp.get_context("fork").Pool(min(workers, len(tasks))) as pool:
            return pool.map(_run_task, range(len(tasks)), chunksize=1)
    finally:
        _TASKS.clear()


def build_sets(recipe: Recipe, log: Callable[[str], None] = logger.info, workers: int = 1) -> tuple[list, list, str]:
    """(training recordings, validation recordings, a provenance note) as the recipe declares them; ``workers``
    processes simulate the sessions (each session is made from its own seed: the same recordings either way)."""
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
        + f" (train, UWB family {recipe.held_out_uwb_family or 'none'} held out), wearers "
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
    return train, val, note


def validation_parts(recipe: Recipe) -> dict[str, list]:
    """The recipe's validation recordings, processed, by part (in ``build_sets``' order), without simulating
    its training set: the first block's program with randomised sensors, the plain program with the fixed
    ones, and the development clips when the recipe has them."""
    from .data import processed

    bare = replace(
        recipe, procedural=tuple(replace(b, seeds=range(0)) for b in recipe.procedural), mocap_train_seeds=range(0)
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
    recipe: Recipe, quick: bool = False, log: Callable[[str], None] = logger.info, workers: int = 1
) -> tuple[list, list, str]:
    """The recipe's (or its ``[quick]`` run's) training and validation sets, processed, and their note."""
    from .data import processed

    t0 = time.perf_counter()
    tr_recs, va_recs, note = build_sets(recipe.quick_version() if quick else recipe, log, workers)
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
    start: Any = None,
) -> ModelRun:
    """One of the recipe's models (``full`` or ``imu_only``): data (``data``: ``prepare``'s, made once for both
    models), stages in order, the average, saved as ``out_dir / FILES[kind]`` with the recipe's provenance
    (``commit``: the code's, read when the run began). ``start``: the IMU-only model a ``[full] init =
    "imu_only"`` recipe's full model starts from (``uwb_start`` of it; each of its stages keeps its start
    unless an epoch validates better)."""
    commit = commit or git_commit()
    import torch

    from smartposer.export.checkpoint import save_checkpoint
    from smartposer.export.model import SmartPoser
    from smartposer.runtime_ref import layout

    from .config import TrainConfig
    from .train import train, validation_mpjpe

    torch.set_num_threads(threads)
    t0 = time.perf_counter()
    r = recipe.quick_version() if quick else recipe
    imu_only = kind == "imu_only"
    tr, va, note = data if data is not None else prepare(recipe, quick, log)
    cm = layout.REPORT_ARM_SPAN_M * 100
    stages, average = r.stages_for(kind)
    from_imu = r.starts_from_imu_only(kind)
    if from_imu and start is None:
        raise ValueError("this recipe's full model starts from the IMU-only model: pass it as start")
    model = uwb_start(start) if from_imu else None
    kept, history, stage_models = "", [], {}
    for k, st in enumerate(stages):
        cfg = TrainConfig(
            epochs=st.epochs,
            patience=st.patience,
            seed=r.seed + seed_offset + 101 * k,
            imu_only=imu_only,
            batch_size=r.batch_size,
            lr=st.lr,
            average_from=st.average_from,
            threads=threads,
            distance_dropout=0.0 if imu_only else r.distance_dropout,
            distance_mark=r.distance_mark and not imu_only,
            geometry_loss=r.geometry_loss,
        )
        res = train(
            tr,
            va,
            cfg,
            progress=False,
            log=lambda m, kind=kind, name=st.name: log(f"[{kind}/{name}] {m}"),
            init=model,
            keep_init=from_imu,
        )
        model = res.model
        stage_models[st.name] = {k2: v.detach().clone() for k2, v in model.state_dict().items()}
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
        kept = st.name
        log(f"[{kind}/{st.name}] {res.epochs} epochs, validation {res.best_val_mpjpe_span * cm:.2f} cm (1.7 m span)")
    assert model is not None
    best_val = validation_mpjpe(model, va, imu_only)
    if average:
        mean = SmartPoser(model.config)
        states = [stage_models[n] for n in average]
        mean.load_state_dict(
            {k2: torch.stack([s[k2].double() for s in states]).mean(0).to(states[0][k2].dtype) for k2 in states[0]}
        )
        mean_val = validation_mpjpe(mean.eval(), va, imu_only)
        log(
            f"[{kind}] the mean of stages {', '.join(average)}: validation {mean_val * cm:.2f} cm against the last "
            f"stage's {best_val * cm:.2f}"
        )
        history.append({"stage": "average of " + "+".join(average), "val_cm_at_1p7m": round(mean_val * cm, 3)})
        if mean_val < best_val:
            model, best_val, kept = mean.eval(), mean_val, "the mean of stages " + ", ".join(average)
    seconds = time.perf_counter() - t0
    out = out_dir / FILES[kind]
    meta = {
        "trained": "yes",
        "command": f"smartposer train --recipe {recipe.path}"
        + (" --quick" if quick else "")
        + (f" --seed-offset {seed_offset}" if seed_offset else ""),
        "recipe": str(recipe.path),
        "recipe_sha256": recipe.sha256,
        "git_commit": commit,
        "quick": quick,
        "seed": r.seed + seed_offset,
        "imu_only": imu_only,
        "init": "the IMU-only model's kept weights" if from_imu else "scratch",
        "data": note,
        "kept": kept,
        "best_val_mpjpe_cm_at_1p7m": round(best_val * cm, 2),
        "stages": json.dumps(history),
        "train_seconds": round(seconds, 1),
    }
    save_checkpoint(model, out, meta=meta)
    log(f"[{kind}] wrote {out}: {kept}, validation {best_val * cm:.2f} cm, {seconds / 60:.1f} min")
    return ModelRun(kind, out, round(best_val * cm, 3), kept, history, seconds)


def uwb_start(imu_model: Any) -> Any:
    """A copy of the IMU-only model that computes exactly what it does, ready to learn the distance: the
    corrector's input weights on the raw distance (zero in every IMU-only window, so never trained) are set to
    zero. From here the full objective (the corrector loss, the distance fed) moves it only where validation
    says the distance helps."""
    import copy

    import torch

    from smartposer.runtime_ref import layout

    model = copy.deepcopy(imu_model)
    with torch.no_grad():
        for name in ("weight_ih_l0", "weight_ih_l0_reverse"):
            getattr(model.corrector.lstm, name)[:, layout.DISTANCE].zero_()
    return model


#: the prepared sets a forked job trains on (``run_recipe`` with ``jobs`` 2: made once, shared copy-on-write)
_SHARED: dict[str, Any] = {}


def _job(args: tuple) -> ModelRun:
    kind, out_dir, quick, seed_offset, threads, commit = args
    return train_model(
        _SHARED["recipe"],
        kind,
        Path(out_dir),
        quick,
        seed_offset,
        threads,
        log=lambda m: print(time.strftime("%H:%M:%S"), m, flush=True),
        commit=commit,
        data=_SHARED["data"],
    )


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
) -> list[ModelRun]:
    """``smartposer train --recipe``: every model of the recipe into ``out_dir``; the data made once (by
    ``data_workers`` processes), then ``jobs`` 2 trains the two models in parallel processes. Writes
    ``recipe_run.json``."""
    from smartposer.runtime_ref.files import atomic_write

    recipe = parse_recipe(recipe_path)
    if not 1 <= jobs <= 2:
        raise UsageError(f"--jobs {jobs}: 1 or 2 (one process per model)")
    if not 1 <= data_workers <= 16:
        raise UsageError(f"--data-workers {data_workers}: 1 to 16")
    if out_dir.exists() and not out_dir.is_dir():
        raise UsageError(f"--out-dir {out_dir}: exists and is not a folder")
    kinds = [k for k in MODELS if k == "full" or recipe.imu_only]
    clash = [out_dir / FILES[k] for k in kinds if (out_dir / FILES[k]).exists()]
    if clash and not force:
        raise UsageError(f"--out-dir {out_dir}: {clash[0].name} already exists; pass --force to replace it")
    out_dir.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    commit = git_commit()  # now: the worktree may change while the run goes on
    data = prepare(recipe, quick, log, data_workers)
    if recipe.starts_from_imu_only("full"):  # the full model starts where the IMU-only one ends: in turn
        if jobs == 2:
            log("this recipe's full model starts from the IMU-only model: the two train in turn, not side by side")
        from smartposer.export.checkpoint import load_checkpoint

        imu = train_model(recipe, "imu_only", out_dir, quick, seed_offset, threads, log, commit, data)
        start = load_checkpoint(imu.path).model
        runs = [train_model(recipe, "full", out_dir, quick, seed_offset, threads, log, commit, data, start), imu]
    elif jobs == 1 or len(kinds) == 1:
        runs = [train_model(recipe, k, out_dir, quick, seed_offset, threads, log, commit, data) for k in kinds]
    else:  # one process per model, forked after the data is made (no torch thread pool has started yet)
        import multiprocessing as mp

        _SHARED.update(recipe=recipe, data=data)
        try:
            with mp.get_context("fork").Pool(len(kinds)) as pool:
                runs = pool.map(_job, [(k, str(out_dir), quick, seed_offset, threads, commit) for k in kinds])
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
    atomic_write(out_dir / "recipe_run.json", lambda tmp: tmp.write_text(json.dumps(summary, indent=2)))
    return runs
