"""The Swift package's ``SessionRecorder`` writes the session-log format Python reads: ``swift_session_log.jsonl``
is the file it writes for fixed samples (``SessionRecorderTests`` checks it byte for byte); Python reads it
here. The other way, ``swift test`` reads the log that ``ios_bridge.fixtures`` writes with runtime_ref."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from smartposer.runtime_ref.session_log import PHASES, read_session_log

SWIFT_LOG = Path(__file__).with_name("swift_session_log.jsonl")


def test_python_reads_the_swift_recorders_file():
    log = read_session_log(SWIFT_LOG)
    assert log.complete and not log.dropped and log.arm_span == 1.75 and log.header["wearer"] == "swift-fixture"
    assert (len(log.phone), len(log.watch), len(log.uwb)) == (1, 1, 2) and log.header["recorder"] == "SmartPoserKit"
    assert log.phone.t[0] == 100.0 and log.phone.rx[0] == 100.5 and PHASES[log.phone.phase[0]] == "still"
    assert np.allclose(log.watch.quat[0], [0, 0, 2**-0.5, 2**-0.5]) and PHASES[log.watch.phase[0]] == "tpose"
    assert np.isnan(log.uwb.distance_m[0]) and log.uwb.distance_m[1] == 0.62


def test_the_fixtures_include_a_python_session_log(tmp_path):
    import json

    from smartposer.ios_bridge.fixtures import session_log_fixture

    paths = session_log_fixture(tmp_path)
    spec = json.loads((tmp_path / "session_log.json").read_text())
    log = read_session_log(tmp_path / spec["file"])
    assert [p.name for p in paths] == ["session_log.jsonl", "session_log.json"]
    assert (len(log.phone), len(log.watch), len(log.uwb)) == (
        spec["phone"],
        spec["watch"],
        spec["uwb"],
    ) and log.complete
