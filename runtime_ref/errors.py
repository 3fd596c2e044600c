"""The project's error classes: every bad input ends in one of these, with a message naming what and where.

They subclass ``ValueError`` so callers that only know the standard library can still catch them.
"""

from __future__ import annotations


class SmartPoserError(ValueError):
    """Base class of every error this toolkit raises on purpose."""


class InputError(SmartPoserError):
    """A frame, window, sample or argument that is malformed (shape, dtype, NaN, not a rotation...)."""


class BundleError(SmartPoserError):
    """A weights bundle that is missing, truncated, altered or of another layout version."""


class CheckpointError(SmartPoserError):
    """A checkpoint that is missing, corrupt, unsafe to load or does not fit the model config."""


class RecordingError(SmartPoserError):
    """A recording file with missing arrays, wrong lengths, bad timestamps or bad values."""
