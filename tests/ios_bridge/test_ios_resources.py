"""The Swift package's bundled default model and the fixtures' I/O spec stay in step with the Python side."""

from __future__ import annotations

import json

from smartposer.export.config import COREML_STATEFUL, COREML_STATELESS
from smartposer.ios_bridge import fixtures, resources


def test_bundled_weights_are_the_shipped_checkpoints(tmp_path):
    """Fails when the checkpoint (or the weights JSON) changed without `python tools/ios_resources.py`."""
    committed = resources.DEFAULT_FOLDER / "weights.json"
    assert committed.exists(), "run python tools/ios_resources.py"
    written = resources.write_package_resources(tmp_path)
    assert written[0].read_bytes() == committed.read_bytes(), "stale: rerun python tools/ios_resources.py and commit"
    # the bundled Core ML models: the same weights, and numerically the same outputs on a stream
    import numpy as np

    from smartposer.export.backends import CoreMLInterpreterStep, run_stream
    from smartposer.runtime_ref.synthetic import random_frames

    frames = random_frames(np.random.default_rng(4), 12)
    for spec in (COREML_STATEFUL, COREML_STATELESS):
        fresh, shipped = tmp_path / spec.filename, resources.DEFAULT_FOLDER / spec.filename
        weights = "Data/com.apple.CoreML/weights/weight.bin"
        assert (fresh / weights).read_bytes() == (shipped / weights).read_bytes(), f"{spec.filename}: stale weights"
        a, b = run_stream(CoreMLInterpreterStep(fresh), frames), run_stream(CoreMLInterpreterStep(shipped), frames)
        for k in a:
            assert np.array_equal(np.nan_to_num(a[k]), np.nan_to_num(b[k])), (
                f"{spec.filename}: {k} differs; rerun resources"
            )


def test_io_spec_describes_the_streaming_models():
    spec = fixtures.io_spec_json()
    json.dumps(spec)  # serialisable
    arts = spec["artifacts"]
    stateless = arts[COREML_STATELESS.key]
    assert [t["name"] for t in stateless["inputs"]] == ["frame", "window_in"]
    assert [t["name"] for t in stateless["outputs"]] == ["joints", "distance", "window_out"]
    assert stateless["inputs"][1]["strides"] == [3125, 25, 1]
    stateful = arts[COREML_STATEFUL.key]
    assert [t["name"] for t in stateful["states"]] == ["window", "window_low"]
    assert all(t["dtype"] == "float16" for t in stateful["states"])
    assert arts["onnx_streaming"]["inputs"][0]["strides"] is None  # dynamic batch axis
