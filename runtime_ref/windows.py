"""The windows streaming sees over a whole recording, shared by every backend's ``predict_recording``."""

from __future__ import annotations

from typing import Any

import numpy as np

from .checks import check_feature_frames
from .config import ModelConfig
from .errors import InputError


def recording_windows(frames: Any, config: ModelConfig) -> np.ndarray:
    """Every window streaming sees over a recording, as strided views: (T - lag, W, 25); row k ends at frame
    k + lag, with the start padded by repeating frame 0 exactly as ``StreamingPoser`` does."""
    f = check_feature_frames(frames, "frames")
    W, lag = config.window, config.lag
    if f.shape[0] <= lag:
        raise InputError(f"frames: a recording needs more than {lag} frames, got {f.shape[0]}")
    padded = np.concatenate([np.repeat(f[:1], W - 1, axis=0), f])
    views = np.lib.stride_tricks.sliding_window_view(padded, W, axis=0).transpose(0, 2, 1)  # (T, W, 25)
    return views[lag:]
