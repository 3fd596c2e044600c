"""The Swift package's bundled default model and the fixtures' I/O spec stay in step with the Python side."""

from __future__ import annotations

import json

from smartposer.export.config import COREML_STATEFUL, COREML_STATELESS
from smartposer.ios_bridge import fixtures, resources


def test_bundled_weights_are_the_shipped_checkpoints(tmp_path):
    """Fails when the checkpoint (or the weights JSON) changed without `python -m smartposer.ios_bridge.resources`."""
    committed = resources.DEFAULT_FOLDER / "weights.json"
    assert committed.exists(), "run python -m smartposer.ios_bridge.resources"
    (written,) = resources.write_package_resources(tmp_path)
    assert written.read_bytes() == committed.read_bytes(), "stale: rerun python -m smartposer.ios_bridge.resources and commit"


def test_io_spec_describes_the_streaming_models():
    spec = fixtures.io_spec_json()
    json.dumps(spec)  # serialisable
    arts = spec["artifacts"]
    stateless = arts[COREML_STATELESS.key]
    assert [t["name"] for t in stateless["inputs"]] == ["frame", "window_in"]
    assert [t["name"] for t in stateless["outputs"]] == ["joints", "distance", "window_out"]
    assert stateless["inputs"][1]["strides"] == [3125, 25, 1]
    stateful = arts[COREML_STATEFUL.key]
    assert [t["name"] for t in stateful["states"]] == ["window"] and stateful["states"][0]["dtype"] == "float16"
    assert arts["onnx_streaming"]["inputs"][0]["strides"] is None  # dynamic batch axis
