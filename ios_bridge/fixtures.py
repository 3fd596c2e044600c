"""Golden fixtures for the Swift package, written by the Python side (``smartposer fixtures OUT``).

Each file holds inputs and the outputs runtime_ref computed from them; ``swift test`` replays them with
the same tolerances (``TOLERANCES`` below, also written into every file):

* ``weights.json``: the weights bundle as JSON (the arrays of weights.npz, torch's names, float32 values).
* ``calibration.json``: a simulated session's raw side-by-side and T-pose samples and the calibration.
* ``features.json``: calibrated inputs and their 25-feature frames.
* ``assembler.json``: raw phone / watch / UWB samples in arrival order (with a watch gap, UWB dropouts
  and out-of-order watch samples) and every assembled frame's decisions (nearest watch sample, UWB hold
  and age, staleness).
* ``stream.json``: feature frames and runtime_ref's streaming outputs (None during the first 5 pushes), and
  the Core ML streaming models' tolerance (``export.config.tolerance``, mixed precision) per package.
* ``session.json``: raw samples of a whole simulated session and the poses runtime_ref gives end to end.
* ``layout.json``: ``runtime_ref.layout.layout_metadata()`` and every layout constant behind it (and the
  bone-length range of ``runtime_ref.bones``), which the Swift ``Layout`` is tested equal to.
* ``conformance.json``: one event stream for both live sessions (runtime_ref's ``SmartPoserSession`` and
  the Swift one): calibration (a failed attempt first, then the recovery; an outlier of each rule, left
  out), good samples and every kind of bad one, each drop reason the session counts at least once, and the
  poses, counters and calibration outliers runtime_ref gives
  (``conformance_fixture``; the rules are in docs/frame_layout.md, "Live sessions").
* ``session_log.jsonl`` and ``session_log.json``: a short simulated session as a session log, written by
  runtime_ref (``session_log.log_recording``), and what Swift's ``SessionLogReader`` must read from it.
* ``io_spec.json``: every export artifact's I/O (names, shapes, row-major strides, dtypes) from
  ``smartposer.export.config``, which the Swift Core ML adapter's tests compare with what it sends and reads.
* ``SmartPoserStreaming(Stateless).mlpackage``: the streaming Core ML models of the same checkpoint, which
  the Apple-only Swift test runs on ``stream.json``; written on Apple platforms (``--coreml`` anywhere).
"""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Callable
from pathlib import Path

import numpy as np

from smartposer.runtime_ref import SmartPoserRuntime, StreamingPoser, layout, live_session
from smartposer.runtime_ref.assembler import FrameAssembler, assemble_streams
from smartposer.runtime_ref.bones import BONE_RANGE_M
from smartposer.runtime_ref.bundle import WeightsBundle, weights_digest
from smartposer.runtime_ref.enums import SampleKind
from smartposer.runtime_ref.files import (
    atomic_dir,
    atomic_write,
    check_fixed_output,
    json_with_keys,
    read_regular_bytes,
    text_starting_with,
    write_json,
)
from smartposer.runtime_ref.live_session import KINDS
from smartposer.runtime_ref.recording_pipeline import (
    SampleEvent,
    calibration_of,
    live_frames,
    process_recording,
    recording_events,
)
from smartposer.runtime_ref.session_log import PHASES

TOLERANCES = {"features": 1e-6, "joints_span": 1e-5, "calibration": 1e-9}


def weights_json(bundle: WeightsBundle) -> dict:
    arrays = {k: np.asarray(v, np.float32) for k, v in bundle.arrays.items()}
    return {
        "format": "smartposer-weights-json",
        "format_version": 1,
        "config": bundle.config.to_dict(),
        "source_sha256": bundle.source_sha256,
        "weights_digest": weights_digest(arrays),
        "arrays": {
            k: {"shape": list(v.shape), "data": v.astype(np.float64).ravel().tolist()}
            for k, v in sorted(arrays.items())
        },
    }


def io_spec_json() -> dict:
    """The export's I/O description (the ArtifactSpecs of ``smartposer.export.config``) as JSON: per artifact its
    file, format, kind, target and every input, output and state with name, shape, row-major strides (elements;
    None when an axis is dynamic), dtype and description."""
    from smartposer.export.config import ARTIFACTS

    def tensor(t) -> dict:
        shape = list(t.shape)
        strides = None
        if all(isinstance(d, int) for d in shape):
            strides = [int(np.prod(shape[k + 1 :], dtype=np.int64)) for k in range(len(shape))]
        return {"name": t.name, "shape": shape, "strides": strides, "dtype": t.dtype, "description": t.description}

    return {
        "format": "smartposer-io-spec",
        "format_version": 1,
        "artifacts": {
            a.key: {
                "filename": a.filename,
                "format": a.format,
                "kind": a.kind,
                "target": a.target,
                "inputs": [tensor(t) for t in a.inputs],
                "outputs": [tensor(t) for t in a.outputs],
                "states": [tensor(t) for t in a.states],
            }
            for a in ARTIFACTS
        },
    }


def layout_json() -> dict:
    """``layout_metadata()`` and the constants behind it, as the Swift ``Layout`` names them."""
    slices = {
        "distance": layout.DISTANCE,
        "phone_rot": layout.PHONE_ROT,
        "watch_rel_rot": layout.WATCH_REL_ROT,
        "phone_acc": layout.PHONE_ACC,
        "watch_rel_acc": layout.WATCH_REL_ACC,
    }
    return {
        "format": "smartposer-layout",
        "format_version": 1,
        "metadata": layout.layout_metadata(),
        "metadata_prefix": layout.METADATA_PREFIX,
        "constants": {
            "layout_version": layout.LAYOUT_VERSION,
            "window": layout.WINDOW,
            "rate_hz": layout.RATE_HZ,
            "output_lag": layout.OUTPUT_LAG,
            "output_index": layout.OUTPUT_INDEX,
            "acc_scale": layout.ACC_SCALE,
            "arm_span_range_m": list(layout.ARM_SPAN_RANGE_M),
            "rotation_tolerance": layout.ROTATION_TOLERANCE,
            "quaternion_norm_tolerance": layout.QUATERNION_NORM_TOLERANCE,
            "max_feature_abs": layout.MAX_FEATURE_ABS,
            "gravity_m_s2": layout.GRAVITY_M_S2,
            "n_features": layout.N_FEATURES,
            "n_joints": layout.N_JOINTS,
            "n_outputs": layout.N_OUTPUTS,
            "upper_arm_per_span": layout.UPPER_ARM_PER_SPAN,
            "forearm_per_span": layout.FOREARM_PER_SPAN,
            "bone_eps": layout.BONE_EPS,
            "joints": list(layout.JOINTS),
            "feature_names": list(layout.FEATURE_NAMES),
            "bone_range_m": list(BONE_RANGE_M),
            "slices": {k: [v.start, v.stop] for k, v in slices.items()},
        },
    }


#: Every reason runtime_ref's live session drops a sample for (``SessionStats.dropped``); the conformance
#: fixture has each at least once (tests/ios_bridge/test_conformance.py checks this list against the session).
DROP_REASONS = (
    "unknown_kind",
    "unknown_phase",
    "bad_timestamp",
    "bad_distance",
    "bad_quaternion",
    "bad_acceleration",
    "future_timestamp",
    "waiting_overflow",
    "calibration_failed",
    "refused",
)


def json_number(v) -> float | str | None:
    """A float for JSON: non-finite values as the strings "nan", "inf", "-inf" (JSON has none); the Swift
    test decodes them with ``JSONDecoder``'s ``convertFromString`` strategy, ``from_json_number`` here."""
    if v is None:
        return None
    v = float(v)
    if math.isnan(v):
        return "nan"
    if math.isinf(v):
        return "inf" if v > 0 else "-inf"
    return v


def from_json_number(v) -> float | None:
    return float(v) if isinstance(v, str) else v


def push_event(session, e: dict) -> list:
    """One conformance event (the wire format's keys) into a runtime_ref ``SmartPoserSession``."""
    vec = lambda k: None if e.get(k) is None else [from_json_number(x) for x in e[k]]
    return session.push(
        e["type"], from_json_number(e["t"]), vec("q"), vec("a"), from_json_number(e.get("d")), e.get("phase", "live")
    )


def _turned(q, degrees: float) -> list[float]:
    """Quaternion ``q`` (x, y, z, w) turned by ``degrees`` about the device's x axis (``q * r``)."""
    x, y, z, w = (float(v) for v in q)
    h = math.radians(degrees) / 2
    rx, rw = math.sin(h), math.cos(h)
    return [w * rx + x * rw, y * rw + z * rx, z * rw - y * rx, w * rw - x * rx]


def _imu(e: SampleEvent) -> tuple[np.ndarray, np.ndarray]:
    """A phone or watch event's (quat, acc_g): ``recording_events`` fills both for those kinds."""
    assert e.quat is not None and e.acc_g is not None, e.kind
    return e.quat, e.acc_g


def conformance_events(seed: int = 9090, duration_s: float = 14.0) -> tuple[list[dict], float]:
    """The conformance event stream (wire keys ``type, t, q, a, d, phase``; ``expect``: the reason an
    injected sample is dropped for, at once) and the wearer's arm span.

    A simulated session in arrival order: the side-by-side phase (a phone sample turned 8 deg and a watch
    sample 0.5 g off: outliers, left out); a few live samples before any T-pose sample (calibration fails:
    ``calibration_failed``, live samples dropped until the T-pose arrives); the T-pose (a watch sample
    turned 30 deg, left out), after which calibration succeeds; 500+ live UWB readings before the first
    live phone and watch samples (``waiting_overflow``, one repeated: ``refused`` on replay); ~7 s live with
    bad samples injected (each value check, a lone clock jump, repeated and backwards timestamps, unknown
    kind and phase, an idle sample, a quaternion 0.5 % off unit that is kept), a watch gap and a UWB silence
    (stale frames); then a real pause: the last 1.5 s again 30 s later (its first sample is refused as
    ``future_timestamp`` until a second stream confirms the new time)."""
    from smartposer.training.simulator.procedural import simulate_session

    rec = simulate_session(seed, duration_s)

    def wire(e, phase=None, **changes) -> dict:
        if e.kind == "uwb":
            d = {"type": "uwb", "t": e.t, "d": e.distance_m, "phase": phase or e.phase}
        else:
            d = {
                "type": e.kind,
                "t": e.t,
                "q": [float(x) for x in e.quat],
                "a": [float(x) for x in e.acc_g],
                "phase": phase or e.phase,
            }
        d.update(changes)
        return d

    base = recording_events(rec)
    live = [e for e in base if e.phase == "live"]
    early = [e for e in base if e.phase == "idle" and 2.5 <= e.t < 2.7]  # between the phases
    # one outlier of each rule, left out (calibration succeeds; the old rule failed on the first): a still
    # phone sample turned 8 deg (more than the still spread), a still watch sample 0.5 g off, a T-pose
    # watch sample turned 30 deg
    still_p, still_w, tpose_w = (
        [e for e in base if (e.phase, e.kind) == pk]
        for pk in (("still", "phone"), ("still", "watch"), ("tpose", "watch"))
    )
    outlier = {
        id(still_p[20]): {"q": _turned(still_p[20].quat, 8.0)},
        id(still_w[25]): {"a": [float(x) for x in _imu(still_w[25])[1] + [0.5, 0.0, 0.0]]},
        id(tpose_w[30]): {"q": _turned(tpose_w[30].quat, 30.0)},
    }
    events: list[dict] = []
    for e in base:
        if e.phase in ("still", "idle") and e not in early:
            events.append(wire(e, **outlier.get(id(e), {})))
    events += [wire(e, phase="live") for e in early]  # no T-pose yet: calibration fails (the T-pose must be repeated)
    events += [wire(e, **outlier.get(id(e), {})) for e in base if e.phase == "tpose"]
    d0 = next(e.distance_m for e in live if e.kind == "uwb" and e.distance_m is not None)
    t_live = live[0].t
    flood = [{"type": "uwb", "t": t_live - 1.0 + k * 0.0019, "d": d0, "phase": "live"} for k in range(505)]
    flood.insert(300, dict(flood[299]))  # a repeated timestamp: refused when the queue is replayed
    events += flood

    gap_w = (10.0, 10.4)  # watch silent: watch-stale frames
    gap_u = (11.6, 13.0)  # UWB silent: UWB-stale frames after 1 s
    kept = [
        e
        for e in live
        if not (e.kind == "watch" and gap_w[0] <= e.t < gap_w[1])
        and not (e.kind == "uwb" and gap_u[0] <= e.t < gap_u[1])
    ]
    phones = [e for e in kept if e.kind == "phone"]
    watches = [e for e in kept if e.kind == "watch"]
    uwbs = [e for e in kept if e.kind == "uwb" and e.distance_m is not None]
    nan = float("nan")
    inject: dict[int, list[dict]] = {}

    def at(k: int, *items: dict) -> None:
        inject.setdefault(k, []).extend(items)

    p, w, u = phones[40], watches[45], uwbs[8]
    at(
        60,
        wire(p, t=p.t + 1e-4, q=[nan, 0.0, 0.0, 1.0], expect="bad_quaternion"),
        wire(w, t=w.t + 1e-4, q=[0.0, 0.0, 0.0, 0.0], expect="bad_quaternion"),
        wire(p, t=p.t + 2e-4, q=[x * 0.95 for x in _imu(p)[0]], expect="bad_quaternion"),
        wire(w, t=w.t + 2e-4, q=[x * 1.05 for x in _imu(w)[0]], expect="bad_quaternion"),  # 0.9-1.1 was kept before
        wire(p, t=p.t + 3e-4, q=[0.0, 0.0, 1.0], expect="bad_quaternion"),
        wire(w, t=w.t + 3e-4, q=None, expect="bad_quaternion"),
    )
    at(
        70,
        wire(p, t=p.t + 4e-4, a=[nan, 0.0, 0.0], expect="bad_acceleration"),
        wire(w, t=w.t + 4e-4, a=[20.0, 0.0, 0.0], expect="bad_acceleration"),
        wire(p, t=p.t + 5e-4, a=[0.0, -math.inf, 0.0], expect="bad_acceleration"),
        wire(w, t=w.t + 5e-4, a=[0.0, 0.0], expect="bad_acceleration"),
    )
    at(
        80,
        wire(u, t=u.t + 1e-4, d=-0.1, expect="bad_distance"),
        wire(u, t=u.t + 2e-4, d=25.0, expect="bad_distance"),
        wire(u, t=u.t + 3e-4, d=math.inf, expect="bad_distance"),
        wire(u, t=u.t + 4e-4, d=nan, expect="bad_distance"),
        {"type": "uwb", "t": u.t + 5e-4, "d": None, "phase": "live"},
    )  # no reading: accepted, the hold stays
    at(
        90,
        wire(p, t=nan, expect="bad_timestamp"),
        wire(w, t=math.inf, expect="bad_timestamp"),
        wire(u, t=1e13, expect="bad_timestamp"),
        wire(p, t=-1e13, expect="bad_timestamp"),
        {**wire(p, t=p.t + 6e-4), "type": "gyro", "expect": "unknown_kind"},
        wire(p, t=p.t + 7e-4, phase="walking", expect="unknown_phase"),
        wire(p, t=p.t + 8e-4, phase="idle"),
    )  # accepted and ignored
    at(100, wire(phones[55], t=phones[55].t + 100.0, expect="future_timestamp"))  # a lone clock jump
    before = kept[:121]
    last = {
        kind: [e for e in before if e.kind == kind and (kind != "uwb" or e.distance_m is not None)] for kind in KINDS
    }
    at(
        120,
        wire(last[SampleKind.PHONE][-1], expect="refused"),  # the phone sample just pushed, again
        wire(last[SampleKind.PHONE][-3], expect="refused"),  # backwards
        wire(last[SampleKind.WATCH][-2], expect="refused"),  # a watch timestamp already held
        wire(last[SampleKind.UWB][-1], expect="refused"),
    )
    scaled = phones[30]
    live_events: list[dict] = []
    for k, e in enumerate(kept):
        if e is scaled:
            live_events.append(wire(e, q=[x * 1.005 for x in _imu(e)[0]]))  # within the tolerance: kept, normalised
        else:
            live_events.append(wire(e))
        live_events += inject.get(k, [])
    events += live_events
    tail = [e for e in kept if e.t >= kept[-1].t - 1.5]
    events += [wire(e, t=e.t + 30.0) for e in tail]  # a real pause of the whole session
    return [
        {
            k: json_number(v)
            if k in ("t", "d")
            else ([json_number(x) for x in v] if k in ("q", "a") and v is not None else v)
            for k, v in e.items()
        }
        for e in events
    ], rec.arm_span_m


def conformance_fixture(runtime: SmartPoserRuntime, seed: int = 9090, duration_s: float = 14.0) -> dict:
    """``conformance.json``: the events, runtime_ref's session limits, and what runtime_ref's
    ``SmartPoserSession`` gives for them: every pose (of each ``push``, then ``finish``) and the counters,
    also after every 100th event (``checkpoints``) to find where a twin first differs."""
    events, arm_span = conformance_events(seed, duration_s)
    session = live_session.SmartPoserSession(runtime, arm_span)
    poses, checkpoints = [], []
    for k, e in enumerate(events):
        poses += push_event(session, e)
        if (k + 1) % 100 == 0:
            checkpoints.append({"after_event": k, **session.stats.to_dict()})
    poses += session.finish()
    return {
        "format": "smartposer-conformance",
        "format_version": 1,
        "arm_span": arm_span,
        "limits": {
            "quaternion_norm_tolerance": layout.QUATERNION_NORM_TOLERANCE,
            "max_acc_g": live_session.MAX_ACC_G,
            "max_distance_m": live_session.MAX_DISTANCE_M,
            "max_abs_timestamp_s": 1e12,
            "max_phase_samples": live_session.MAX_PHASE_SAMPLES,
            "max_waiting": live_session.MAX_WAITING,
            "max_lead_s": live_session.MAX_LEAD_S,
            "max_gap_s": StreamingPoser.MAX_GAP_S,
        },
        "drop_reasons": list(DROP_REASONS),
        "events": events,
        "expected": session.stats.to_dict(),
        # the samples calibration left out, by phase and device (``to_full_dict``'s)
        "calibration_outliers": dict(session.stats.calibration_outliers),
        "checkpoints": checkpoints,
        "poses": [
            {
                "frame_index": o.frame_index,
                "timestamp": o.timestamp,
                "ready": o.ready,
                "joints_m": o.joints_m.ravel().tolist(),
                "distance_m": o.distance_m,
            }
            for o in poses
        ],
        "tolerance_joints_m": TOLERANCES["joints_span"] * arm_span,
    }


def _m(R) -> list:
    return np.asarray(R, np.float64).reshape(-1).tolist()


def _samples(t, q, a) -> list[dict]:
    return [
        {
            "timestamp": float(ti),
            "attitude": dict(zip("xyzw", map(float, qi))),
            "userAccelerationG": dict(zip("xyz", map(float, ai))),
        }
        for ti, qi, ai in zip(t, q, a)
    ]


def _events(rec, start: float, end: float) -> list[dict]:
    """Samples with timestamps in [start, end), in arrival order, as the Swift fixtures spell them."""
    out = []
    for e in recording_events(rec, start, end):
        if e.kind == "uwb":
            out.append({"kind": "uwb", "timestamp": e.t, "distance": e.distance_m})
        else:
            out.append({"kind": e.kind, **_samples([e.t], [e.quat], [e.acc_g])[0]})
    return out


def session_log_fixture(out: Path, seed: int = 4343, duration_s: float = 12.0) -> list[Path]:
    """``session_log.jsonl`` (a simulated session logged as a receiver would) and ``session_log.json`` (its
    counts and first phone sample), for the Swift reader."""
    import shutil
    import tempfile

    from smartposer.runtime_ref.session_log import log_recording, read_session_log
    from smartposer.training.simulator.procedural import simulate_session

    rec = simulate_session(seed, duration_s)
    with tempfile.TemporaryDirectory(dir=out) as tmp:
        made = log_recording(rec, Path(tmp), rx_offset=0.25, start_unix=1738318923.0)
        log = read_session_log(made)
        assert log.phone.quat is not None and log.phone.acc_g is not None and log.uwb.distance_m is not None
        target = out / "session_log.jsonl"
        atomic_write(
            target,
            lambda t: shutil.copyfile(made, t),
            replaces=text_starting_with(SESSION_LOG_PREFIX),
            what="session log fixture",
        )
    first = {
        "t": float(log.phone.t[0]),
        "q": log.phone.quat[0].tolist(),
        "a": log.phone.acc_g[0].tolist(),
        "phase": str(PHASES[int(log.phone.phase[0])]),
        "rx": float(log.phone.rx[0]),
    }
    spec = {
        "file": target.name,
        "arm_span": log.arm_span,
        "phone": len(log.phone),
        "watch": len(log.watch),
        "uwb": len(log.uwb),
        "uwb_missing": int(np.isnan(log.uwb.distance_m).sum()),
        "first_phone": first,
    }
    return [
        target,
        write_json(
            out / "session_log.json",
            spec,
            fixture_recognisers()["session_log.json"],
            "fixture session_log.json",
            indent=None,
        ),
    ]


def coreml_runs_here() -> bool:
    """Whether this machine's Swift tests load Core ML packages (Apple platforms only)."""
    return sys.platform == "darwin"


def write_fixtures(out: Path, checkpoint: Path | None = None, with_coreml: bool | None = None) -> list[Path]:
    """Every fixture into ``out``. ``with_coreml``: also the two streaming Core ML packages, which only the
    Apple-only Swift tests load; None (the default) writes them where those tests run (``coreml_runs_here``).
    Why not everywhere: converting them is two thirds of this command's time, for files nothing reads on Linux."""
    from smartposer.export.checkpoint import DEFAULT_CHECKPOINT, load_checkpoint, to_bundle
    from smartposer.training.simulator.procedural import simulate_session

    coreml = coreml_runs_here() if with_coreml is None else with_coreml
    check_fixture_outputs(out, coreml)  # every name this run writes, before any work
    ck = load_checkpoint(checkpoint or DEFAULT_CHECKPOINT)
    bundle = to_bundle(ck)
    runtime = SmartPoserRuntime(bundle)
    # 24 s: calibration ends at 7 s, leaving ~17 s (about 425 frames) of live session: the warm-up, `ready`
    # from push 124 and 300 poses after it (40 s cost the debug-built Swift test 35 s for nothing more)
    rec = simulate_session(4242, 24.0)
    cal = calibration_of(rec)
    files: dict[str, dict] = {"weights.json": weights_json(bundle), "io_spec.json": io_spec_json()}

    def within(t, span):
        return (t >= span[0]) & (t <= span[1])

    ps, ws = within(rec.phone_t, rec.calib_still), within(rec.watch_t, rec.calib_still)
    pt, wt = within(rec.phone_t, rec.calib_tpose), within(rec.watch_t, rec.calib_tpose)
    files["calibration.json"] = {
        "still_phone": _samples(rec.phone_t[ps], rec.phone_quat[ps], rec.phone_acc_g[ps]),
        "still_watch": _samples(rec.watch_t[ws], rec.watch_quat[ws], rec.watch_acc_g[ws]),
        "tpose_phone": _samples(rec.phone_t[pt], rec.phone_quat[pt], rec.phone_acc_g[pt]),
        "tpose_watch": _samples(rec.watch_t[wt], rec.watch_quat[wt], rec.watch_acc_g[wt]),
        "expected": {
            "watchAlignment": _m(cal.watch_alignment),
            "globalFromPhoneRef": _m(cal.global_from_phone_ref),
            "phoneOffset": _m(cal.phone_offset),
            "watchOffset": _m(cal.watch_offset),
            "phoneAccBias": cal.phone_acc_bias.tolist(),
            "watchAccBias": cal.watch_acc_bias.tolist(),
        },
        "tolerance": TOLERANCES["calibration"],
    }
    proc = process_recording(rec)
    R_p = proc.features[:, layout.PHONE_ROT].reshape(-1, 3, 3)
    R_w = R_p @ proc.features[:, layout.WATCH_REL_ROT].reshape(-1, 3, 3)
    k = np.arange(0, len(proc.features), 37)[:20]
    a_p = proc.features[:, layout.PHONE_ACC] / layout.ACC_SCALE
    a_w = a_p + np.einsum("tij,tj->ti", R_p, proc.features[:, layout.WATCH_REL_ACC] / layout.ACC_SCALE)
    files["features.json"] = {
        "arm_span": rec.arm_span_m,
        "cases": [
            {
                "phone_rot": _m(R_p[i]),
                "watch_rot": _m(R_w[i]),
                "phone_acc": a_p[i].tolist(),
                "watch_acc": a_w[i].tolist(),
                "distance": float(proc.raw_distance_m[i]),
                "features": proc.features[i].tolist(),
            }
            for i in k
        ],
        "tolerance": TOLERANCES["features"],
    }
    # assembler: 12 s with a 0.5 s watch gap, the UWB silent for 1.6 s, and two watch samples swapped
    arec = simulate_session(777, 24.0)
    keep_w = ~((arec.watch_t > 15.0) & (arec.watch_t < 15.5))
    keep_u = ~((arec.uwb_t > 18.0) & (arec.uwb_t < 19.6))
    assert arec.watch_arrival_t is not None and arec.uwb_arrival_t is not None  # simulate_session sets them
    arrival = arec.watch_arrival_t.copy()
    i = int(np.searchsorted(arec.watch_t, 13.0))
    arrival[i], arrival[i + 1] = arrival[i + 1], arrival[i]
    arec.watch_t, arec.watch_quat, arec.watch_acc_g = (
        arec.watch_t[keep_w],
        arec.watch_quat[keep_w],
        arec.watch_acc_g[keep_w],
    )
    arec.watch_arrival_t = arrival[keep_w]
    arec.uwb_t, arec.uwb_distance_m, arec.uwb_arrival_t = (
        arec.uwb_t[keep_u],
        arec.uwb_distance_m[keep_u],
        arec.uwb_arrival_t[keep_u],
    )
    window = (10.0, 22.0)
    events = _events(arec, *window)
    sel_p = (arec.phone_t >= window[0]) & (arec.phone_t < window[1])
    sel_w = (arec.watch_t >= window[0]) & (arec.watch_t < window[1])
    sel_u = (arec.uwb_t >= window[0]) & (arec.uwb_t < window[1])
    frames = assemble_streams(
        (arec.phone_t[sel_p], arec.phone_quat[sel_p], arec.phone_acc_g[sel_p]),
        (arec.watch_t[sel_w], arec.watch_quat[sel_w], arec.watch_acc_g[sel_w]),
        (arec.uwb_t[sel_u], arec.uwb_distance_m[sel_u]),
        arec.watch_arrival_t[sel_w],
        arec.uwb_arrival_t[sel_u],
    )
    files["assembler.json"] = {
        "limits": {
            "watch_stale_s": FrameAssembler.WATCH_STALE_S,
            "uwb_stale_s": FrameAssembler.UWB_STALE_S,
            "watch_wait_s": FrameAssembler.WATCH_WAIT_S,
        },
        "events": events,
        "frames": [
            {
                "t": f.t,
                "watch_dt": None if np.isnan(f.watch_dt) else f.watch_dt,
                "distance": None if np.isnan(f.distance_m) else f.distance_m,
                "uwb_age": None if not np.isfinite(f.uwb_age_s) else f.uwb_age_s,
                "watch_stale": f.watch_stale,
                "uwb_stale": f.uwb_stale,
            }
            for f in frames
        ],
    }
    # stream: 200 frames of the processed session through runtime_ref's streaming
    feats = proc.features[:200]
    # push_many: push's poses to float rounding (tests/test_runtime_parity.py), the windows run as one batch
    outs = []
    for o in StreamingPoser(runtime, rec.arm_span_m).push_many(feats):
        outs.append(
            None
            if o is None
            else {
                "frame_index": o.frame_index,
                "joints_span": o.joints_span.ravel().tolist(),
                "distance_span": o.distance_m / rec.arm_span_m,
                "ready": o.ready,
            }
        )
    from smartposer.export.config import COREML_STATEFUL, COREML_STATELESS, tolerance

    files["stream.json"] = {
        "frames": feats.tolist(),
        "outputs": outs,
        "tolerance_joints": TOLERANCES["joints_span"],
        # what CoreMLModelTests allows the mixed-precision streaming packages (arm-span units)
        "tolerance_coreml_joints": {
            spec.filename: tolerance(spec, "mixed", "joints") for spec in (COREML_STATEFUL, COREML_STATELESS)
        },
    }
    files["layout.json"] = layout_json()
    files["conformance.json"] = conformance_fixture(runtime)
    # session: the samples after the T-pose, end to end, as the Swift session sees them: assembled from
    # those samples only, frames before the first UWB reading and stale frames skipped
    start = float(rec.calib_tpose[1]) + 1e-9
    used, feats2 = live_frames(rec, cal, start)
    poses = []
    for o in StreamingPoser(runtime, rec.arm_span_m).push_many(feats2, [fr.t for fr in used]):
        if o is not None:
            poses.append(
                {
                    "frame_timestamp": o.timestamp,
                    "joints_m": o.joints_m.ravel().tolist(),
                    "distance_m": o.distance_m,
                    "ready": o.ready,
                }
            )
    files["session.json"] = {
        "arm_span": rec.arm_span_m,
        "calibration_file": "calibration.json",
        "events": _events(rec, start, float(rec.phone_t[-1]) + 1.0),
        "poses": poses,
        "tolerance_joints_m": TOLERANCES["joints_span"] * rec.arm_span_m,
    }
    # an existing file of a fixture's name is replaced only if it is that fixture (checked before any work by
    # ``check_fixture_outputs``, and again at each rename)
    recognisers = fixture_recognisers()
    written = []
    for name, data in files.items():
        written.append(write_json(out / name, data, recognisers[name], f"fixture {name}", indent=None))
    written += session_log_fixture(out)
    if coreml:  # CoreMLPoseModel on the same stream; converts anywhere
        written += write_streaming_coreml(ck, out)
    return written


#: each JSON fixture by its first two fields (every version of the fixtures has written them: an older
#: fixture is ours too); ``session_log.json`` by all of its fields
FIXTURE_KEYS: dict[str, tuple[str, ...]] = {
    "weights.json": ("format", "format_version"),
    "io_spec.json": ("format", "format_version"),
    "calibration.json": ("still_phone", "still_watch"),
    "features.json": ("arm_span", "cases"),
    "assembler.json": ("limits", "events"),
    "stream.json": ("frames", "outputs"),
    "layout.json": ("format", "format_version"),
    "conformance.json": ("format", "format_version"),
    "session.json": ("arm_span", "calibration_file"),
    "session_log.json": ("file", "arm_span", "phone", "watch", "uwb", "uwb_missing", "first_phone"),
}
SESSION_LOG_FIXTURE = "session_log.jsonl"
SESSION_LOG_PREFIX = '{"format":"smartposer-session"'


def fixture_recognisers() -> dict[str, Callable[[Path], None]]:
    """name -> the recogniser of an earlier fixture of that name (what may be replaced)."""
    out: dict[str, Callable[[Path], None]] = {n: json_with_keys(*keys) for n, keys in FIXTURE_KEYS.items()}
    out[SESSION_LOG_FIXTURE] = text_starting_with(SESSION_LOG_PREFIX)
    return out


def check_fixture_outputs(out: Path, coreml: bool) -> None:
    """Before any work: ``out`` a folder (or absent), and every file of a fixture's name in it (and, with
    ``coreml``, each streaming ``.mlpackage``) absent or a fixture written earlier: a run never stops
    half-way with some fixtures replaced and a user's file refused."""
    from smartposer.export.config import COREML_STATEFUL, COREML_STATELESS
    from smartposer.runtime_ref.errors import UsageError

    if out.is_symlink() or (out.exists() and not out.is_dir()):
        raise UsageError(f"{out}: exists and is not a folder")
    for name, recognise in fixture_recognisers().items():
        check_fixed_output(out / name, recognise, f"fixture {name}")
    if coreml:
        for spec in (COREML_STATEFUL, COREML_STATELESS):
            target = out / spec.filename
            if target.is_symlink() or target.exists():
                check_our_mlpackage(target)


#: the files a Core ML package of ours holds (what coremltools writes for an ML program): any other file
#: in one is someone else's, and the package is not replaced
MLPACKAGE_FILES = frozenset(
    {
        "Manifest.json",
        "Data/com.apple.CoreML/model.mlmodel",
        "Data/com.apple.CoreML/weights/weight.bin",
    }
)


def check_our_mlpackage(target: Path) -> None:
    """``target`` is a streaming ``.mlpackage`` this command wrote: a folder, not a link, holding only
    ``MLPACKAGE_FILES`` (and their folders) with a ``Manifest.json`` that is a package manifest; else a
    ``UsageError`` naming what is not ours."""
    import json

    from smartposer.runtime_ref.errors import UsageError

    if target.is_symlink() or not target.is_dir():
        raise UsageError(f"{target}: exists and is not a Core ML package (a link or not a folder); refusing to replace")
    for sub in sorted(target.rglob("*")):
        rel = sub.relative_to(target).as_posix()
        if sub.is_symlink() or not (sub.is_dir() or sub.is_file()):
            raise UsageError(f"{target}: {rel} is a link or not a regular file; refusing to replace the package")
        if sub.is_file() and rel not in MLPACKAGE_FILES:
            raise UsageError(
                f"{target}: holds {rel}, not a file of a Core ML package this command wrote; refusing to replace it"
            )
    try:
        manifest = json.loads(read_regular_bytes(target / "Manifest.json", ValueError, "file", 1 << 20))
        if not isinstance(manifest, dict) or "itemInfoEntries" not in manifest:
            raise ValueError("no itemInfoEntries")
    except (ValueError, UnicodeDecodeError) as exc:
        raise UsageError(
            f"{target}: not a Core ML package written by this command (Manifest.json: {exc}); refusing to replace it"
        ) from None


def write_streaming_coreml(ck, folder: Path) -> list[Path]:
    """Both streaming Core ML models (stateful and stateless, mixed precision) of a loaded checkpoint into
    ``folder``, replacing earlier ones: for the fixtures and for the package's bundled default model."""
    import shutil

    from smartposer.export.config import COREML_STATEFUL, COREML_STATELESS
    from smartposer.export.coreml_export import convert_coreml, save_coreml

    written = []
    for spec in (COREML_STATEFUL, COREML_STATELESS):
        target = Path(folder) / spec.filename
        if target.is_symlink() or target.exists():
            check_our_mlpackage(target)
        model = convert_coreml(ck.model, spec, "mixed", ck.sha256)

        def build(tmp: Path, model=model, name=spec.filename) -> None:
            # saved inside the temporary folder, then its content moved up: coremltools writes the package
            save_coreml(model, tmp / name)
            for item in (tmp / name).iterdir():
                shutil.move(str(item), tmp / item.name)
            (tmp / name).rmdir()

        # converted first, built beside the target, swapped in only when complete and only over a package of
        # ours (checked again at that moment): a SIGTERM during conversion leaves the old package as it was
        written.append(atomic_dir(target, build, force=True, replaces=check_our_mlpackage))
    return written


def add_coreml_flags(p: argparse.ArgumentParser) -> None:
    """``--coreml`` / ``--no-coreml`` (default: only where the Swift tests load them, ``coreml_runs_here``)."""
    g = p.add_mutually_exclusive_group()
    g.add_argument(
        "--coreml",
        dest="coreml",
        action="store_true",
        default=None,
        help="also write the streaming Core ML packages (default: on Apple platforms only, where the Swift tests load "
        "them)",
    )
    g.add_argument("--no-coreml", dest="coreml", action="store_false", help="never write the Core ML packages")
