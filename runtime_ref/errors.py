"""The project's one errors module: every error raised on purpose is one of these, and knows its exit code.

They subclass ``ValueError`` so callers that only know the standard library can still catch them. The CLI
turns any of them into one line and ``exit_code`` (a single lookup). ``EXIT_CODES`` is the table the README
prints (a test holds the two equal).
"""

from __future__ import annotations

import errno

EXIT_OK = 0
EXIT_PARITY = 1
EXIT_USAGE = 2
EXIT_INPUT = 3
EXIT_CONVERSION = 4
EXIT_DEPENDENCY = 5
EXIT_INTERNAL = 70  # BSD sysexits' EX_SOFTWARE: an error no class here describes, i.e. a bug
EXIT_INTERRUPTED = 130  # 128 + SIGINT, as shells report it; also used for SIGTERM

#: name -> code, every exit the command line can end with
EXIT_CODES: dict[str, int] = {
    "EXIT_OK": EXIT_OK,
    "EXIT_PARITY": EXIT_PARITY,
    "EXIT_USAGE": EXIT_USAGE,
    "EXIT_INPUT": EXIT_INPUT,
    "EXIT_CONVERSION": EXIT_CONVERSION,
    "EXIT_DEPENDENCY": EXIT_DEPENDENCY,
    "EXIT_INTERNAL": EXIT_INTERNAL,
    "EXIT_INTERRUPTED": EXIT_INTERRUPTED,
}


class SmartPoserError(ValueError):
    """Base class of every error this toolkit raises on purpose (bad input unless a subclass says otherwise)."""

    exit_code: int = EXIT_INPUT


class InputError(SmartPoserError):
    """A frame, window, sample or argument that is malformed (shape, dtype, NaN, not a rotation...)."""


class BundleError(SmartPoserError):
    """A weights bundle that is missing, truncated, altered or of another layout version."""


class CheckpointError(SmartPoserError):
    """A checkpoint that is missing, corrupt, unsafe to load or does not fit the model config."""


class CalibrationError(InputError):
    """A calibration phase whose samples cannot calibrate (too few, or too many moved); ``phase`` names it
    (``"still"`` or ``"tpose"``) so a live session can ask for that phase again."""

    def __init__(self, phase: str, detail: str) -> None:
        super().__init__(detail)
        self.phase = phase


class RecordingError(SmartPoserError):
    """A recording file with missing arrays, wrong lengths, bad timestamps or bad values."""


class ManifestError(SmartPoserError):
    """An export folder whose manifest is missing, malformed, or does not match the files."""


class UsageError(SmartPoserError):
    """A command used wrongly: unknown target or precision, an output that exists or cannot be written."""

    exit_code = EXIT_USAGE


class ParityError(SmartPoserError):
    """An artifact disagrees with runtime_ref beyond its tolerance (nothing was written)."""

    exit_code = EXIT_PARITY


class ConversionError(SmartPoserError):
    """A converter (torch.onnx, coremltools, onnxruntime's .ort tool) failed or produced something unexpected."""

    exit_code = EXIT_CONVERSION


class DependencyError(SmartPoserError):
    """An optional dependency is missing; the message names the extra to install."""

    exit_code = EXIT_DEPENDENCY


class DatasetTooSmall(SmartPoserError):
    """Training data that yields too few training or validation windows to train on."""


class TrainingDiverged(SmartPoserError):
    """No epoch had a finite validation error: the weights blew up (a step size too large for the data)."""


class WireError(SmartPoserError):
    """A live-receiver line that is not a well-formed message; ``reason`` is its drop counter's name. The
    receiver counts and drops it; it never reaches the command line."""

    def __init__(self, reason: str, detail: str) -> None:
        super().__init__(detail)
        self.reason = reason


class SessionLogError(SmartPoserError):
    """A session log (``runtime_ref.session_log``) that cannot be read: not one, a bad header, too large,
    truncated (no end line), or too many bad lines; the message names the file, the line and the field."""


class AlignmentError(SmartPoserError):
    """A motion-capture take that cannot be aligned with a session (no clear acceleration match, or one the
    T-pose contradicts); nothing was written."""


#: which ``pip install "smartposer-deploy[...]"`` brings a missing module
EXTRA_OF_MODULE = {
    "torch": "export",
    "coremltools": "export",
    "onnx": "export",
    "onnxruntime": "export",
    "scipy": "train",
    "matplotlib": "train",
    "tqdm": "train",
    "pybullet": "train",
    "seglearn": "realdata",
    "skinematics": "realdata",
}


#: OSError numbers that describe where an output goes, not the program: read-only file system, no space
#: left, quota exceeded, file too large
_OUTPUT_ERRNOS = frozenset({errno.EROFS, errno.ENOSPC, errno.EDQUOT, errno.EFBIG})
#: OSError numbers that describe a path the user gave, not the program: a name component over 255 bytes
#: (or a path over PATH_MAX), a symbolic-link loop
_PATH_ERRNOS = frozenset({errno.ENAMETOOLONG, errno.ELOOP})


def exit_code_of(exc: BaseException) -> int | None:
    """The documented exit code of an exception, or None for one that is a bug."""
    if isinstance(exc, SmartPoserError):
        return exc.exit_code
    if isinstance(exc, ModuleNotFoundError):
        return EXIT_DEPENDENCY
    if isinstance(exc, (FileExistsError, PermissionError)):
        return EXIT_USAGE
    if isinstance(exc, (FileNotFoundError, IsADirectoryError, NotADirectoryError)):
        return EXIT_INPUT
    if isinstance(exc, OSError) and exc.errno in _OUTPUT_ERRNOS:  # a disk, not a bug: name it as a usage error
        return EXIT_USAGE
    if isinstance(exc, OSError) and exc.errno in _PATH_ERRNOS:  # a path no file system takes: a usage error
        return EXIT_USAGE
    return None


def install_hint(exc: ModuleNotFoundError) -> str:
    """The pip line that brings a missing module, by the extra that holds it."""
    top = (exc.name or "").split(".")[0]
    extra = EXTRA_OF_MODULE.get(top, "all")
    return (
        f'pip install "smartposer-deploy[{extra}]" '
        f'(from a checkout: python3 -m pip install -c constraints.txt -e ".[{extra}]")'
    )
