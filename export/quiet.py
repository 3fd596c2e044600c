"""Converter noise, off by default: coremltools and torch.onnx log warnings ("Failed to load _MLModelProxy",
"Torch version ... has not been tested", "Tuple detected", "Torch var window is added again") and draw tqdm
bars for their passes, which would bury the export's own summary. ``-v`` shows them again.

Must run before coremltools is imported (it logs while importing), so the CLI calls ``configure`` first.
"""

from __future__ import annotations

import logging
import os
import warnings

NOISY_LOGGERS = ("coremltools", "torch.onnx", "torch._dynamo", "onnxscript", "onnx")


def configure(verbose: bool = False) -> None:
    """Silence the converters' logs, warnings and progress bars unless ``verbose``."""
    if verbose:
        return
    os.environ.setdefault("TQDM_DISABLE", "1")  # tqdm >= 4.66 reads TQDM_* defaults from the environment
    for name in NOISY_LOGGERS:
        logging.getLogger(name).setLevel(logging.ERROR)
    warnings.filterwarnings("ignore", module=r"coremltools(\..*)?")
    warnings.filterwarnings("ignore", module=r"torch\.onnx(\..*)?")
    warnings.filterwarnings("ignore", category=UserWarning, module=r"torch(\..*)?")
