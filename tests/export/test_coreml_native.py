"""Real Core ML (MLModel.predict, make_state) against runtime_ref: macOS only.

Linux counterpart, which runs everywhere: the Core ML program interpreter executes the same saved programs
(tests/test_coreml_interpreter.py, and every Core ML artifact's parity in tests/test_export.py).
"""

from __future__ import annotations

import sys

import pytest

pytestmark = [
    pytest.mark.macos,
    pytest.mark.skipif(
        sys.platform != "darwin", reason="MLModel.predict needs macOS; the interpreter tests are the Linux counterpart"
    ),
]


def test_native_coreml_matches_runtime_ref(tmp_path):
    from smartposer.export.pipeline import run_export
    from smartposer.runtime_ref.manifest import Manifest

    run_export(tmp_path / "out", targets=["coreml"], log=lambda s: None)
    rows = [c for a in Manifest.read(tmp_path / "out").to_dict()["artifacts"] for c in a["parity"]]
    native = [c for c in rows if c["backend"] == "coreml (native)"]
    assert {c["artifact"] for c in native} == {
        "SmartPoser.mlpackage",
        "SmartPoserStreaming.mlpackage",
        "SmartPoserStreamingStateless.mlpackage",
    }
    assert all(c["passed"] for c in native)
