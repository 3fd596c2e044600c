"""The hand-written streaming ONNX graph (export/onnx_streaming.py) computes what the traced torch step does,
for every model size the config allows, both from an empty window and from a full one."""

from __future__ import annotations

import numpy as np
import pytest

from smartposer.runtime_ref.synthetic import random_frames, random_windows


@pytest.mark.parametrize(
    "sizes",
    [
        {},
        {"corrector_hidden": 4, "corrector_layers": 1, "pose_hidden": 8},
        {"corrector_layers": 3, "pose_layers": 3, "pose_hidden": 16},
        {"project_bones": 0},
    ],
)
def test_streaming_graph_matches_torch(sizes, tmp_path):
    import onnx
    import onnxruntime as ort
    import torch

    from smartposer.export.config import ONNX_STREAMING
    from smartposer.export.model import SmartPoser
    from smartposer.export.onnx_export import check_onnx
    from smartposer.export.onnx_streaming import streaming_graph
    from smartposer.export.wrappers import StatelessStreaming
    from smartposer.runtime_ref.config import ModelConfig

    torch.manual_seed(3)
    model = SmartPoser(ModelConfig(**sizes)).eval()
    with torch.no_grad():
        for p in model.parameters():
            p.add_(torch.randn(p.shape) * 0.3)  # out of the gates' linear range
    proto = streaming_graph(model, ONNX_STREAMING)
    check_onnx(proto, "streaming graph")
    onnx.save(proto, tmp_path / "s.onnx")
    session = ort.InferenceSession(str(tmp_path / "s.onnx"), providers=["CPUExecutionProvider"])
    rng = np.random.default_rng(0)
    windows = np.concatenate([random_windows(rng, 3), np.zeros((2, 125, 25))]).astype(np.float32)
    frames = random_frames(rng, 5).astype(np.float32)
    got = session.run(["joints", "distance", "window_out"], {"frame": frames, "window_in": windows})
    with torch.no_grad():
        want = [t.numpy() for t in StatelessStreaming(model).eval()(torch.as_tensor(frames), torch.as_tensor(windows))]
    for name, g, w in zip(("joints", "distance", "window_out"), got, want):
        assert g.shape == w.shape, name
        assert np.abs(g - w).max() < 2e-6, (name, float(np.abs(g - w).max()))
