"""File helpers: hashes, and nothing half-written: outputs go to a temporary path beside the target and
are renamed into place only after the caller's check of the finished file passed."""

from __future__ import annotations

import hashlib
import os
import shutil
import tempfile
from collections.abc import Callable
from pathlib import Path


def sha256_file(path: str | os.PathLike) -> str:
    """Hex sha256 of a file's bytes."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def tree_sha256(path: str | os.PathLike) -> str:
    """sha256 of a file, or of a folder (e.g. an ``.mlpackage``) over its files' relative paths and bytes."""
    path = Path(path)
    if path.is_file():
        return sha256_file(path)
    h = hashlib.sha256()
    for f in sorted(p for p in path.rglob("*") if p.is_file()):
        h.update(f.relative_to(path).as_posix().encode() + b"\0")
        h.update(sha256_file(f).encode())
    return h.hexdigest()


def tree_size(path: str | os.PathLike) -> int:
    """Bytes of a file, or of all files below a folder."""
    path = Path(path)
    return path.stat().st_size if path.is_file() else sum(p.stat().st_size for p in path.rglob("*") if p.is_file())


#: the most an ``.npz`` we read may declare uncompressed, unless a reader says otherwise (a day-long
#: recording at 25 Hz is ~0.45 GiB); checked from the zip directory before anything is allocated
MAX_NPZ_BYTES = 1 << 30
MAX_NPZ_MEMBERS = 256


def read_npz(path: Path, error: type[Exception], what: str, max_bytes: int | None = None) -> dict:
    """All arrays of an ``.npz`` (no pickles), or ``error`` naming the file and what is wrong.

    Refused before loading: a missing file, a symlink or anything but a regular file, a file that is not
    a zip, more than ``MAX_NPZ_MEMBERS`` members, a member that is not ``.npy``, and a directory that
    declares more than ``max_bytes`` (default ``MAX_NPZ_BYTES``) uncompressed, so a small file holding
    a huge zero array costs nothing. Then no pickles, and truncation or corruption is reported.
    """
    import zipfile

    import numpy as np

    path = Path(path)
    limit = MAX_NPZ_BYTES if max_bytes is None else max_bytes
    if path.is_symlink():
        raise error(f"{path}: {what} is a symbolic link; give the file itself")
    if not path.exists():
        raise error(f"{path}: {what} not found")
    if not path.is_file():
        raise error(f"{path}: {what} is not a regular file")
    try:
        with zipfile.ZipFile(path) as zf:
            infos = zf.infolist()
    except (zipfile.BadZipFile, OSError, ValueError):
        raise error(f"{path}: not a readable {what}: not an .npz archive (wrong kind of file?)") from None
    if len(infos) > MAX_NPZ_MEMBERS:
        raise error(f"{path}: {what} has {len(infos)} members (at most {MAX_NPZ_MEMBERS}); refused")
    bad = [i.filename for i in infos if not i.filename.endswith(".npy")]
    if bad:
        raise error(f"{path}: member {bad[0]!r} of the {what} is not an .npy array")
    total = sum(i.file_size for i in infos)
    if total > limit:
        raise error(f"{path}: {what} declares {total} bytes uncompressed (> {limit}); refused before loading")
    try:
        with np.load(path, allow_pickle=False) as npz:
            return {k: npz[k] for k in npz.files}
    except (zipfile.BadZipFile, OSError, EOFError, ValueError) as exc:
        raise error(f"{path}: not a readable {what} (.npz, truncated, corrupt or pickled?): {exc}") from None


def _umask_mode(base: int) -> int:
    mask = os.umask(0)
    os.umask(mask)
    return base & ~mask


def atomic_write(path: str | os.PathLike, write: Callable[[Path], None], check: Callable[[Path], object] | None = None) -> Path:
    """``write(tmp)`` then ``check(tmp)`` then rename to ``path``; on any failure the temporary is removed
    and an existing ``path`` is untouched."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, name = tempfile.mkstemp(prefix=".tmp-", suffix=path.suffix, dir=path.parent)
    os.close(fd)
    tmp = Path(name)
    try:
        write(tmp)
        if check is not None:
            check(tmp)
        os.chmod(tmp, _umask_mode(0o666))
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return path


def check_replaceable(path: str | os.PathLike[str], force: bool, loads: Callable[[Path], object], what: str,
                      error: type[Exception], folder: bool = False) -> None:
    """Before any work is spent: an existing ``path`` is refused (``error``, naming ``--force``); with ``force``
    it is replaced only if ``loads`` accepts it, i.e. it is a ``what`` written earlier, never something we did
    not create. ``loads`` raises on anything else. A file must be a regular file; with ``folder``, a folder
    (not a link to one) that is empty or that ``loads`` accepts (an export, by its manifest's content)."""
    path = Path(path)
    if not (path.is_symlink() or path.exists()):
        return
    if not force:
        raise error(f"{path}: already exists; pass --force to replace an earlier {what}")
    if path.is_symlink():
        raise error(f"{path}: is a symbolic link; refusing to replace it")
    if folder:
        if not path.is_dir():
            raise error(f"{path}: exists and is not a folder; refusing to replace it")
        if not any(path.iterdir()):
            return
    elif not path.is_file():
        raise error(f"{path}: not a regular file; refusing to replace it")
    try:
        loads(path)
    except Exception as exc:  # noqa: BLE001 - whatever the loader refuses, we refuse to overwrite
        raise error(f"{path}: not a {what}, refusing to replace it ({exc})") from None


OWNER_FILE = ".smartposer-build"  # in a temporary build folder: the pid that is building it


def _stale_builds(path: Path) -> list[Path]:
    """Temporary build folders of ``path`` left by a run that was killed (its pid is gone)."""
    stale = []
    for tmp in path.parent.glob(f".tmp-{path.name}-*"):
        owner = tmp / OWNER_FILE
        if tmp.is_symlink() or not tmp.is_dir() or not owner.is_file():
            continue  # not one of ours: never touched
        try:
            pid = int(owner.read_text().strip())
        except (OSError, ValueError):
            continue
        try:
            os.kill(pid, 0)
        except ProcessLookupError:
            stale.append(tmp)
        except PermissionError:
            pass  # alive, someone else's
    return stale


class _Terminated(BaseException):
    """SIGTERM during a build: unwinds like KeyboardInterrupt so the temporary folder is removed."""


def atomic_dir(path: str | os.PathLike, build: Callable[[Path], None], force: bool = False) -> Path:
    """Build a whole folder in a temporary sibling and move it into place when ``build`` returned.

    An existing ``path`` is kept unless ``force``; with ``force`` it is replaced only after the new one is
    complete, so a failure at any stage leaves the previous output intact and no partial folder. SIGINT
    and SIGTERM remove the temporary folder; one left by a killed run (SIGKILL) carries its pid in
    ``OWNER_FILE`` and is removed by the next build of the same ``path``.
    """
    import signal
    import threading

    path = Path(path)
    if path.exists() and not path.is_dir():
        raise FileExistsError(f"{path}: exists and is not a folder")
    if path.exists() and not force:
        raise FileExistsError(f"{path}: already exists (pass --force to replace it)")
    path.parent.mkdir(parents=True, exist_ok=True)
    for stale in _stale_builds(path):
        shutil.rmtree(stale, ignore_errors=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".tmp-{path.name}-", dir=path.parent))
    (tmp / OWNER_FILE).write_text(str(os.getpid()))
    previous = None
    if threading.current_thread() is threading.main_thread():
        def on_term(signum, frame):
            raise _Terminated()

        previous = signal.signal(signal.SIGTERM, on_term)
    try:
        build(tmp)
        (tmp / OWNER_FILE).unlink()
        os.chmod(tmp, _umask_mode(0o777))
        if path.exists():
            old = Path(tempfile.mkdtemp(prefix=f".old-{path.name}-", dir=path.parent))
            os.rmdir(old)
            os.replace(path, old)
            try:
                os.replace(tmp, path)
            except BaseException:
                os.replace(old, path)
                raise
            shutil.rmtree(old, ignore_errors=True)
        else:
            os.replace(tmp, path)
    except _Terminated:
        shutil.rmtree(tmp, ignore_errors=True)
        raise KeyboardInterrupt("terminated (SIGTERM)") from None
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)
    return path
