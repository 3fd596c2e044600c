"""The Swift package's bundled default model (``SmartPoserKit.defaultModel()``), written from the shipped checkpoint.

``python tools/ios_resources.py`` (re)writes ``ios_bridge/Sources/SmartPoserKit/Resources/DefaultModel/``:

* ``weights.json``: the reference model's weights, the same JSON as the fixtures' ``weights.json``
  (``fixtures.weights_json``), which ``ReferencePoseModel`` reads on every platform;
* ``SmartPoserStreaming.mlpackage`` (stateful, iOS 18+) and ``SmartPoserStreamingStateless.mlpackage`` (iOS 16+),
  mixed precision, which Apple platforms run through ``CoreMLPoseModel`` (compiled once into the app's caches
  directory); ``--no-coreml`` skips them.

Rerun it whenever the shipped checkpoint or the model's output changes, then commit the folder.
"""

from __future__ import annotations

from pathlib import Path

DEFAULT_FOLDER = Path(__file__).resolve().parent / "Sources" / "SmartPoserKit" / "Resources" / "DefaultModel"


def write_package_resources(
    folder: Path | None = None, checkpoint: Path | None = None, with_coreml: bool = True
) -> list[Path]:
    """Write the bundled default model into ``folder`` (the package's resource folder by default)."""
    from smartposer.export.checkpoint import DEFAULT_CHECKPOINT, load_checkpoint, to_bundle
    from smartposer.ios_bridge.fixtures import weights_json
    from smartposer.runtime_ref.files import json_with_keys, write_json

    folder = Path(folder) if folder is not None else DEFAULT_FOLDER
    folder.mkdir(parents=True, exist_ok=True)
    ck = load_checkpoint(checkpoint or DEFAULT_CHECKPOINT)
    weights = weights_json(to_bundle(ck))
    written = [
        write_json(
            folder / "weights.json",
            weights,
            json_with_keys(*weights),
            "weights.json",
            indent=None,
            separators=(",", ":"),
        )
    ]
    if with_coreml:
        from smartposer.ios_bridge.fixtures import write_streaming_coreml

        written += write_streaming_coreml(ck, folder)
    return written
