"""``smartposer import`` as a lab uses it, through the command line: a simulated session whose devices' clock
is a known offset from its motion-capture take (motion capture with simulated sensors), written as a session
log; the recovered offset is within one take frame, and ``evaluate --data`` gives the same figures on the
imported recording as on the original. A take of another session is refused, and bad or truncated session
logs get one line each with exit 3."""

from __future__ import annotations

import dataclasses
import json
import re

import numpy as np
import pytest

from smartposer.runtime_ref.errors import EXIT_INPUT
from smartposer.runtime_ref.session_log import log_recording

DEVICE_CLOCK_S = 3600.125  # the devices' clock at the simulation's time 0 (Core Motion's uptime)
TAKE_START_S = 1.0  # motion capture started this long after the devices
TRUE_OFFSET_S = DEVICE_CLOCK_S + TAKE_START_S  # device time - take time


def _session(folder, seed: int, seconds: float = 60.0):
    """(original recording path, session log path, take path) of one simulated session."""
    from smartposer.training.simulator.kinematics import Motion
    from smartposer.training.simulator.procedural import procedural_motion, session_motion, simulate_motion
    from smartposer.training.simulator.wearer import Wearer

    folder.mkdir(parents=True)
    rng = np.random.default_rng(seed)
    wearer = Wearer.random(rng)
    motion, _ = procedural_motion(rng, seconds, wearer)
    motion = Motion(
        joints=motion.joints, rate_hz=motion.rate_hz, name=f"take-{seed}", source="procedural"
    )  # positions, as a take
    rec = simulate_motion(motion, seed, wearer, wearer_id=f"take-{seed}")
    played, _ = session_motion(motion, wearer)
    k0 = round(TAKE_START_S * played.rate_hz)
    take = folder / "take.npz"
    np.savez(take, rate_hz=np.array(played.rate_hz), **{k: v[k0:] for k, v in played.joints.items()})
    times = ("phone_t", "watch_t", "uwb_t", "calib_still", "calib_tpose", "watch_arrival_t", "uwb_arrival_t")
    rec = dataclasses.replace(rec, **{n: getattr(rec, n) + DEVICE_CLOCK_S for n in times})
    (folder / "original").mkdir()
    original = rec.save(folder / "original" / "original.npz")
    return original, log_recording(rec, folder), take


def _leaves(d, prefix: str = "") -> dict:
    out: dict = {}
    items = d.items() if isinstance(d, dict) else enumerate(d)
    for k, v in items:
        if isinstance(v, (dict, list)):
            out.update(_leaves(v, f"{prefix}{k}/"))
        elif not isinstance(v, str):
            out[f"{prefix}{k}"] = v
    return out


@pytest.fixture(scope="module")
def session(tmp_path_factory):
    return _session(tmp_path_factory.mktemp("s") / "a", seed=7)


@pytest.mark.slow
def test_offset_within_one_frame_and_evaluate_gives_the_same_figures(cli, session, tmp_path):
    original, log, take = session
    r = cli("import", str(log), "--mocap", str(take), "--out", str(tmp_path / "imp"), "--family", "gross")
    assert r.returncode == 0, r.stderr
    offset = float(re.search(r"offset (\S+) s", r.stdout).group(1))
    frame = 1 / 200.0
    assert abs(offset - TRUE_OFFSET_S) <= frame, (offset, r.stdout)
    assert "confidence: correlation" in r.stdout and "T-pose agrees" in r.stdout
    imported = tmp_path / "imp" / (log.stem + ".npz")
    reports = []
    for data, out in ((original.parent, tmp_path / "e1"), (imported.parent, tmp_path / "e2")):
        e = cli("evaluate", "--data", str(data), "--source", "mocap", "--out", str(out), timeout=600)
        assert e.returncode == 0, e.stderr
        reports.append((e.stdout.replace(str(out), "OUT"), json.loads((out / "evaluation.json").read_text())))
    assert reports[0][0] == reports[1][0]  # every printed figure
    # and evaluation.json's to 1e-9 (the joints are the same frames; the distance's truth is re-derived from
    # the take's positions, ~1e-12 m apart)
    for key in ("full", "imu_only"):
        a, b = _leaves(reports[0][1][key]), _leaves(reports[1][1][key])
        assert a.keys() == b.keys() and all(
            a[k] == pytest.approx(b[k], rel=1e-9, abs=1e-9) for k in a if k != "recording"
        )


@pytest.mark.slow
def test_a_take_of_another_session_is_refused(cli, session, tmp_path):
    _, log, _ = session
    _, _, other = _session(tmp_path / "b", seed=8, seconds=40.0)
    r = cli("import", str(log), "--mocap", str(other), "--out", str(tmp_path / "imp"))
    assert r.returncode == EXIT_INPUT and "Traceback" not in r.stderr, r.stderr
    assert len(r.stderr.strip().splitlines()) == 1 and str(log) in r.stderr, r.stderr
    assert not (tmp_path / "imp").exists() or not any((tmp_path / "imp").iterdir())


def test_bad_and_truncated_session_logs_get_one_line_each(cli, session, tmp_path):
    _, log, _ = session
    data = log.read_bytes()
    lines = data.splitlines(keepends=True)
    cases = {
        "empty.jsonl": (b"", "empty file"),
        "binary.jsonl": (b"\x00\xff" * 100, "line 1"),
        "recording.jsonl": (b'{"format": "smartposer-recording"}\n', "field 'format'"),
        "cut.jsonl": (data[: len(data) // 2], "truncated"),
        "noend.jsonl": (b"".join(lines[:-1]), "--partial"),
        "garbage.jsonl": (lines[0] + b"{nope\n" * 100 + b"".join(lines[1:]), "bad"),
        "notpose.jsonl": (b"".join(ln for ln in lines if b'"tpose"' not in ln), "'tpose'"),
    }
    for name, (content, expect) in cases.items():
        path = tmp_path / name
        path.write_bytes(content)
        r = cli("import", str(path), "--out", str(tmp_path / "out"))
        assert r.returncode == EXIT_INPUT, (name, r.stderr)
        assert len(r.stderr.strip().splitlines()) == 1 and str(path) in r.stderr and expect in r.stderr, (
            name,
            r.stderr,
        )
    r = cli("import", str(tmp_path / "noend.jsonl"), "--partial", "--out", str(tmp_path / "out"))
    assert r.returncode == 0 and "no ground truth" in r.stdout, r.stderr
    again = cli("import", str(tmp_path / "noend.jsonl"), "--partial", "--out", str(tmp_path / "out"))
    assert again.returncode == 2 and "--force" in again.stderr  # never over an earlier recording without --force


def test_import_of_hostile_numbers_and_types_is_no_traceback(session, tmp_path, capsys):
    """Issue 43: an integer over 308 digits in `t`, `rx`, `d`, `q`, `a` or the header's `arm_span`, and a
    `type` or `phase` that is a list or an object, ended `import` in a traceback (exit 70)."""
    import json

    from smartposer.cli import main

    _, log, _ = session
    lines = log.read_bytes().splitlines(keepends=True)
    head = json.loads(lines[0])
    bad_head = dict(head, arm_span=10**400)
    path = tmp_path / "span.jsonl"
    path.write_bytes(json.dumps(bad_head).encode() + b"\n" + b"".join(lines[1:]))
    assert main(["import", str(path), "--out", str(tmp_path / "o1")]) == EXIT_INPUT
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "arm_span" in err, err
    body = []
    for k, raw in enumerate(lines[1:-1]):  # every 200th sample line spoilt in one field (within the 1 % allowed)
        obj = json.loads(raw)
        if k % 200 == 0:
            field = ["t", "rx", "q", "a", "type", "phase"][(k // 200) % 6]
            if field in ("q", "a") and field in obj:
                obj[field] = [10**309] + obj[field][1:]
            elif field in ("type", "phase"):
                obj[field] = [obj.get(field)] if k % 400 else {"x": obj.get(field)}
            else:
                obj[field] = -(10**400)
        body.append(json.dumps(obj).encode() + b"\n")
    path = tmp_path / "fields.jsonl"
    path.write_bytes(lines[0] + b"".join(body) + lines[-1])
    assert main(["import", str(path), "--out", str(tmp_path / "o2")]) == 0
    out = capsys.readouterr().out
    assert "bad lines dropped" in out and (tmp_path / "o2").is_dir()


def test_import_refuses_a_log_the_recorder_cut_at_its_size_limit(session, tmp_path, capsys):
    """Issue 43: `import` ignored the end line's over_limit (samples the recorder dropped at its size limit)."""
    import json

    from smartposer.cli import main

    _, log, _ = session
    lines = log.read_bytes().splitlines(keepends=True)
    end = json.loads(lines[-1])
    assert end["type"] == "end"
    path = tmp_path / "cut.jsonl"
    path.write_bytes(b"".join(lines[:-1]) + json.dumps(dict(end, over_limit=500)).encode() + b"\n")
    assert main(["import", str(path), "--out", str(tmp_path / "o")]) == EXIT_INPUT
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "500 samples" in err and "--partial" in err, err
    assert not (tmp_path / "o").exists()
    assert main(["import", str(path), "--out", str(tmp_path / "o"), "--partial"]) == 0
    assert "500 samples dropped at the recorder's size limit" in capsys.readouterr().out
