"""Session logs (``runtime_ref.session_log``): the writer never overwrites and stops at its size limit with
the end line kept; the reader is bounded, refuses a bad header naming line 1 and the field, and counts and
drops bad sample lines by reason."""

from __future__ import annotations

import json
import os

import pytest

from smartposer.runtime_ref import session_log as sl
from smartposer.runtime_ref.errors import SessionLogError

Q = [0.0, 0.0, 0.0, 1.0]


def _write(folder, n=10, max_bytes=sl.MAX_LOG_BYTES):
    w = sl.SessionLogWriter(folder, sl.session_header(1.7, recorder="test", wearer="p01"), max_bytes)
    for k in range(n):
        w.write(sl.sample_line("phone", 0.04 * k, Q, [0.0, 0.0, 0.01], phase="still", rx=0.04 * k + 0.01))
        w.write(sl.sample_line("watch", 0.04 * k + 0.01, Q, [0.0, 0.01, 0.0], phase="live", rx=0.04 * k + 0.07))
        w.write(sl.sample_line("uwb", 0.04 * k, d=None if k % 2 else 0.5, phase="tpose", rx=0.04 * k + 0.02))
    return w.close(), w


def test_round_trip_and_never_overwrite(tmp_path):
    first, _ = _write(tmp_path)
    second, _ = _write(tmp_path)  # the same second: a new name, the first untouched
    assert first != second and first.parent == second.parent == tmp_path
    log = sl.read_session_log(first)
    assert log.complete and not log.dropped and log.header["wearer"] == "p01" and log.arm_span == 1.7
    assert (len(log.phone), len(log.watch), len(log.uwb)) == (10, 10, 10) and log.lines == 32
    assert (
        log.phone.phase.tolist() == [sl.PHASES.index("still")] * 10 and log.uwb.distance_m[1] != log.uwb.distance_m[1]
    )
    assert log.watch.rx[3] == pytest.approx(0.19)


def test_size_limit_keeps_the_end_line(tmp_path):
    path, w = _write(tmp_path, n=200, max_bytes=8000)
    assert path.stat().st_size <= 8000 and w.over_limit > 0
    log = sl.read_session_log(path)
    assert log.complete and log.samples == w.samples


def test_bad_lines_are_counted_and_dropped(tmp_path):
    path, _ = _write(tmp_path, n=3)
    lines = path.read_bytes().splitlines(keepends=True)
    bad = [
        b"not json\n",
        json.dumps({"type": "phone", "t": 1.0, "q": [0, 0, 0, 2], "a": [0, 0, 0], "rx": 1}).encode() + b"\n",
        json.dumps({"type": "gyro", "t": 1.0, "rx": 1}).encode() + b"\n",
        b"[" * 10 + b"]" * 10 + b"\n",
        b'{"type": "uwb", "t": NaN, "rx": 1}\n',
        b"x" * (sl.MAX_LINE_BYTES + 10) + b"\n",
        b"\xff\xfe\n",
    ]
    path.write_bytes(lines[0] + b"".join(bad) + b"".join(lines[1:]) + lines[1])  # one sample after the end line
    log = sl.read_session_log(path)
    assert sum(log.dropped.values()) == len(bad) + 1 and log.samples == 9
    assert log.first_bad == "line 2: not JSON" and log.dropped["after the end line"] == 1
    assert log.dropped["field 'q' is not a unit quaternion"] == 1


@pytest.mark.parametrize(
    "header, field",
    [
        ({"format": "other"}, "'format'"),
        ({"format": sl.SESSION_FORMAT, "version": 2}, "'version'"),
        ({"format": sl.SESSION_FORMAT, "version": 1, "arm_span": 7, "start_time": "x"}, "arm_span"),
        ({"format": sl.SESSION_FORMAT, "version": 1, "arm_span": 1.7}, "'start_time'"),
    ],
)
def test_a_bad_header_names_line_1_and_the_field(tmp_path, header, field):
    path = tmp_path / "s.jsonl"
    path.write_text(json.dumps(header) + "\n")
    with pytest.raises(SessionLogError, match=f"line 1: .*{field}"):
        sl.read_session_log(path)


def test_reader_bounds(tmp_path, monkeypatch):
    path, _ = _write(tmp_path, n=3)
    link = tmp_path / "link.jsonl"
    os.symlink(path, link)
    with pytest.raises(SessionLogError, match="symbolic link"):
        sl.read_session_log(link)
    with pytest.raises(SessionLogError, match="not a regular file"):
        sl.read_session_log(tmp_path)
    (tmp_path / "empty.jsonl").write_bytes(b"")
    with pytest.raises(SessionLogError, match="empty file"):
        sl.read_session_log(tmp_path / "empty.jsonl")
    monkeypatch.setattr(sl, "MAX_LOG_BYTES", 100)
    with pytest.raises(SessionLogError, match="refused before reading"):
        sl.read_session_log(path)


def test_a_log_cut_short_is_incomplete(tmp_path):
    path, _ = _write(tmp_path, n=5)
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    log = sl.read_session_log(path)
    assert not log.complete and log.dropped.get("cut short", 0) <= 1 and log.samples > 0
