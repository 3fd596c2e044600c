"""File helpers: hashes, and nothing half-written: outputs go to a temporary path beside the target and
are renamed into place only after the caller's check of the finished file passed."""

from __future__ import annotations

import contextlib
import errno
import hashlib
import json
import os
import shutil
import signal
import stat
import tempfile
import threading
from collections.abc import Callable, Iterator
from pathlib import Path

from .errors import InputError, UsageError

#: every path this process moved into place (``atomic_write``, ``atomic_dir``): what an interrupted command
#: had already written, so its last line can say so truthfully
WRITTEN: list[Path] = []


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
    _check_npy_headers(path, infos, error, what, limit)
    try:
        with np.load(path, allow_pickle=False) as npz:
            return {k: npz[k] for k in npz.files}
    except (zipfile.BadZipFile, OSError, EOFError, ValueError) as exc:
        raise error(f"{path}: not a readable {what} (.npz, truncated, corrupt or pickled?): {exc}") from None


def _check_npy_headers(path: Path, infos: list, error: type[Exception], what: str, limit: int) -> None:
    """Each member's ``.npy`` header, read before any array is: a dtype that is not an object (pickle), and
    the bytes its shape declares, summed over the members, within ``limit``: a small file whose header says
    ``(10**12,)`` is refused here instead of allocating (the zip directory only gives the stored sizes)."""
    import zipfile

    import numpy as np

    declared = 0
    try:
        with zipfile.ZipFile(path) as zf:
            for info in infos:
                with zf.open(info) as fh:
                    major, _minor = np.lib.format.read_magic(fh)
                    if major == 1:
                        shape, _fortran, dtype = np.lib.format.read_array_header_1_0(fh)
                    elif major in (2, 3):
                        shape, _fortran, dtype = np.lib.format.read_array_header_2_0(fh)
                    else:
                        raise ValueError(f"unknown .npy format version {major}")
                if dtype.hasobject:
                    raise error(
                        f"{path}: not a readable {what}: member {info.filename!r} holds Python objects "
                        "(a pickle); refused"
                    )
                count = 1
                for dim in shape:
                    count *= int(dim)
                declared += count * dtype.itemsize
                if declared > limit:
                    raise error(
                        f"{path}: member {info.filename!r} of the {what} declares shape {tuple(shape)} "
                        f"({declared} bytes in all, > {limit}); refused before loading"
                    )
    except (zipfile.BadZipFile, OSError, EOFError, ValueError, RuntimeError, NotImplementedError) as exc:
        if isinstance(exc, error):
            raise
        raise error(
            f"{path}: not a readable {what} (.npz with a bad .npy header, truncated or corrupt?): {exc}"
        ) from None


def read_regular_bytes(path: str | os.PathLike, error: type[Exception], what: str, max_bytes: int) -> bytes:
    """The bytes of a regular file of at most ``max_bytes``, for text formats (BVH, JSON): a symbolic link, a
    FIFO, a device or a folder is refused before it is opened (a FIFO would block, ``/dev/zero`` never ends),
    and no more than ``max_bytes`` + 1 bytes are ever read."""
    path = Path(path)
    try:
        st = os.lstat(path)
    except FileNotFoundError:
        raise error(f"{path}: {what} not found") from None
    except OSError as exc:
        raise error(f"{path}: cannot read the {what} ({exc.strerror})") from None
    if stat.S_ISLNK(st.st_mode):
        raise error(f"{path}: {what} is a symbolic link; give the file itself")
    if not stat.S_ISREG(st.st_mode):
        raise error(f"{path}: {what} is not a regular file (a folder, FIFO or device?)")
    if st.st_size > max_bytes:
        raise error(f"{path}: {what} is {st.st_size} bytes (at most {max_bytes}); refused before reading")
    try:
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NOFOLLOW", 0) | getattr(os, "O_NONBLOCK", 0))
        with os.fdopen(fd, "rb") as fh:
            if not stat.S_ISREG(os.fstat(fh.fileno()).st_mode):
                raise error(f"{path}: {what} is not a regular file")
            data = fh.read(max_bytes + 1)
    except OSError as exc:
        raise error(f"{path}: cannot read the {what} ({exc.strerror or exc})") from None
    if len(data) > max_bytes:
        raise error(f"{path}: {what} is larger than {max_bytes} bytes; refused")
    return data


# -- recognisers: "a command replaces only what it wrote before", by the content of the existing file ------
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def matplotlib_png(path: Path) -> None:
    """Accepts a PNG that matplotlib wrote (its ``Software`` text chunk), refuses anything else."""
    with open(path, "rb") as fh:
        head = fh.read(4096)
    if not head.startswith(PNG_SIGNATURE) or b"Matplotlib" not in head:
        raise ValueError("not a PNG plot written by this toolkit")


def json_with_keys(*keys: str, max_bytes: int = 256 << 20) -> Callable[[Path], None]:
    """A recogniser of a JSON object of at most ``max_bytes`` holding ``keys``: a report written earlier."""

    def loads(path: Path) -> None:
        text = read_regular_bytes(path, ValueError, "file", max_bytes).decode("utf-8")
        data = json.loads(text)
        if not isinstance(data, dict) or not all(k in data for k in keys):
            raise ValueError(f"not a JSON report with the fields {', '.join(keys)}")

    return loads


def text_starting_with(prefix: str, max_bytes: int = 64 << 20) -> Callable[[Path], None]:
    """A recogniser of a text file that starts with ``prefix`` (a report's fixed first line)."""

    def loads(path: Path) -> None:
        head = read_regular_bytes(path, ValueError, "file", max_bytes)[: len(prefix.encode())]
        if head != prefix.encode():
            raise ValueError(f"does not start with {prefix!r}")

    return loads


def _umask_mode(base: int) -> int:
    mask = os.umask(0)
    os.umask(mask)
    return base & ~mask


class _Terminated(BaseException):
    """SIGTERM while an output is being written: unwinds like KeyboardInterrupt so the temporary is removed."""


@contextlib.contextmanager
def _sigterm_unwinds() -> Iterator[None]:
    """Within the block, SIGTERM raises (so ``finally`` and ``except`` clauses clean up) instead of killing
    the process with a temporary file left behind; it ends as ``KeyboardInterrupt("terminated (SIGTERM)")``.
    Only the main thread can take signals: elsewhere a no-op."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def on_term(signum: int, frame: object) -> None:
        raise _Terminated()

    previous = signal.signal(signal.SIGTERM, on_term)
    try:
        yield
    except _Terminated:
        raise KeyboardInterrupt("terminated (SIGTERM)") from None
    finally:
        signal.signal(signal.SIGTERM, previous)


def cannot_write(path: str | os.PathLike, exc: OSError) -> UsageError:
    """The one line for an output that could not be written: the path and the system's reason (read-only
    file system, no space left, permission denied...)."""
    return UsageError(f"{path}: cannot write it ({exc.strerror or exc}); nothing was replaced")


def _rename_noreplace(src: Path, dst: Path) -> None:
    """Rename ``src`` to ``dst`` only if ``dst`` does not exist at that instant (``FileExistsError`` if it
    does): Linux's ``renameat2(RENAME_NOREPLACE)``; elsewhere a last check then the rename."""
    import ctypes

    try:
        libc = ctypes.CDLL(None, use_errno=True)
        fn = getattr(libc, "renameat2", None)
    except OSError:
        fn = None
    if fn is not None:
        at_fdcwd, rename_noreplace = -100, 1
        if fn(at_fdcwd, os.fsencode(src), at_fdcwd, os.fsencode(dst), rename_noreplace) == 0:
            return
        err = ctypes.get_errno()
        if err not in (errno.EINVAL, errno.ENOSYS, errno.EPERM):  # EINVAL/ENOSYS: no such flag on this file system
            raise OSError(err, os.strerror(err), str(dst))
    if os.path.lexists(dst):
        raise FileExistsError(errno.EEXIST, os.strerror(errno.EEXIST), str(dst))
    os.rename(src, dst)


def _check_existing(path: Path, replaces: Callable[[Path], object] | None, what: str) -> None:
    """At the rename: an existing ``path`` must be a regular file (never a link, which would be written
    through or replaced, nor a folder) that ``replaces`` recognises as a ``what`` we wrote."""
    if path.is_symlink():
        raise UsageError(f"{path}: is a symbolic link; refusing to write through or replace it")
    if not path.is_file():
        raise UsageError(f"{path}: exists and is not a regular file; refusing to replace it")
    if replaces is not None:
        try:
            replaces(path)
        except Exception as exc:  # noqa: BLE001 - whatever the recogniser refuses is not ours to replace
            raise UsageError(f"{path}: not a {what} written by this toolkit, refusing to replace it ({exc})") from None


def atomic_write(
    path: str | os.PathLike,
    write: Callable[[Path], object],
    check: Callable[[Path], object] | None = None,
    replaces: Callable[[Path], object] | None = None,
    what: str = "file",
    new_only: bool = False,
) -> Path:
    """``write(tmp)`` then ``check(tmp)`` then rename to ``path``; on any failure (SIGTERM included) the
    temporary is removed and an existing ``path`` is untouched.

    ``path`` is checked again at the rename: if it exists it must be a regular file, not a symbolic link,
    that ``replaces`` (when given) accepts as a ``what`` written earlier, and with ``new_only`` it must not
    exist at all; a file that appeared while writing is never replaced unchecked. An ``OSError`` on the way
    (read-only file system, full disk) is a ``UsageError`` naming ``path`` and the cause."""
    path = Path(path)
    with _sigterm_unwinds():
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            fd, name = tempfile.mkstemp(prefix=".tmp-", suffix=path.suffix, dir=path.parent)
            os.close(fd)
        except OSError as exc:
            raise cannot_write(path, exc) from None
        tmp = Path(name)
        try:
            write(tmp)
            if check is not None:
                check(tmp)
            os.chmod(tmp, _umask_mode(0o666))
            _place(tmp, path, replaces, what, new_only)
        except BaseException as exc:
            tmp.unlink(missing_ok=True)
            if isinstance(exc, OSError):
                raise cannot_write(path, exc) from None
            raise
    WRITTEN.append(path)
    return path


def _place(tmp: Path, path: Path, replaces: Callable[[Path], object] | None, what: str, new_only: bool) -> None:
    for _ in range(3):
        if os.path.lexists(path):
            if new_only:
                raise UsageError(f"{path}: appeared while it was being written; left as it is, nothing written")
            _check_existing(path, replaces, what)
            os.replace(tmp, path)
            return
        try:
            _rename_noreplace(tmp, path)
            return
        except FileExistsError:
            continue  # something appeared at the last moment: check it as any existing file
    raise UsageError(f"{path}: keeps changing while it is being written; nothing written")


def check_replaceable(
    path: str | os.PathLike[str],
    force: bool,
    loads: Callable[[Path], object],
    what: str,
    error: type[Exception],
    folder: bool = False,
) -> None:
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


def atomic_dir(
    path: str | os.PathLike,
    build: Callable[[Path], None],
    force: bool = False,
    replaces: Callable[[Path], object] | None = None,
) -> Path:
    """Build a whole folder in a temporary sibling and move it into place when ``build`` returned.

    An existing ``path`` is kept unless ``force``; with ``force`` it is replaced only after the new one is
    complete, and only if ``replaces`` (checked again at that moment) still accepts it, so a failure at any
    stage leaves the previous output intact and no partial folder. Without ``force`` a folder that appeared
    while building is never replaced (the rename refuses to). SIGINT and SIGTERM remove the temporary
    folder; one left by a killed run (SIGKILL) carries its pid in ``OWNER_FILE`` and is removed by the next
    build of the same ``path``. An ``OSError`` writing it is a ``UsageError`` naming ``path`` and the cause.
    """
    path = Path(path)
    if path.is_symlink():
        raise UsageError(f"{path}: is a symbolic link; refusing to replace it")
    if path.exists() and not path.is_dir():
        raise FileExistsError(f"{path}: exists and is not a folder")
    if path.exists() and not force:
        raise FileExistsError(f"{path}: already exists (pass --force to replace it)")
    with _sigterm_unwinds():
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            for stale in _stale_builds(path):
                shutil.rmtree(stale, ignore_errors=True)
            tmp = Path(tempfile.mkdtemp(prefix=f".tmp-{path.name}-", dir=path.parent))
        except OSError as exc:
            raise cannot_write(path, exc) from None
        try:
            (tmp / OWNER_FILE).write_text(str(os.getpid()))
            build(tmp)
            (tmp / OWNER_FILE).unlink()
            os.chmod(tmp, _umask_mode(0o777))
            _place_dir(tmp, path, force, replaces)
        except BaseException as exc:
            shutil.rmtree(tmp, ignore_errors=True)
            _forget_inside(tmp)  # what the build wrote in the temporary folder is gone with it: not "kept"
            if isinstance(exc, OSError) and not isinstance(exc, FileExistsError):
                raise cannot_write(path, exc) from None
            raise
    _forget_inside(tmp)  # moved into place as part of ``path``
    WRITTEN.append(path)
    return path


def _forget_inside(folder: Path) -> None:
    """Drop from ``WRITTEN`` the paths inside ``folder`` (a temporary build folder)."""
    WRITTEN[:] = [p for p in WRITTEN if folder not in p.parents]


def _place_dir(tmp: Path, path: Path, force: bool, replaces: Callable[[Path], object] | None) -> None:
    if not os.path.lexists(path):
        try:
            _rename_noreplace(tmp, path)
            return
        except FileExistsError:
            pass  # it appeared while building
    if not force:  # absent when the build began (checked above): someone made it meanwhile
        raise UsageError(f"{path}: appeared while the output was being built; left as it is, nothing written")
    if path.is_symlink() or not path.is_dir():
        raise UsageError(f"{path}: changed while building (now a link or not a folder); refusing to replace it")
    if replaces is not None and any(path.iterdir()):
        try:
            replaces(path)
        except Exception as exc:  # noqa: BLE001 - what the recogniser refuses is not ours to replace
            raise UsageError(
                f"{path}: changed while building and is no longer an output of ours ({exc}); "
                "left as it is, nothing written"
            ) from None
    old = Path(tempfile.mkdtemp(prefix=f".old-{path.name}-", dir=path.parent))
    os.rmdir(old)
    os.replace(path, old)
    try:
        os.replace(tmp, path)
    except BaseException:
        os.replace(old, path)
        raise
    shutil.rmtree(old, ignore_errors=True)


def check_fixed_output(path: str | os.PathLike, loads: Callable[[Path], object], what: str) -> Path:
    """Before any work, for an output of a fixed name (``bench.json``, ``coverage.png``...): absent, or a
    regular file (not a link) that ``loads`` recognises as a ``what`` written before; its folder, if it
    exists, a folder. ``atomic_write(..., replaces=loads)`` checks the same again at the rename."""
    path = Path(path)
    if path.parent.exists() and not path.parent.is_dir():
        raise UsageError(f"{path.parent}: exists and is not a folder")
    check_replaceable(path, True, loads, what, UsageError)
    return path


def write_plot(fig: object, path: str | os.PathLike, dpi: int = 100) -> Path:
    """A matplotlib figure as a PNG through a temporary file and a rename; it replaces only a plot of ours,
    never writes through a link."""
    return atomic_write(
        path,
        lambda tmp: fig.savefig(tmp, dpi=dpi, format="png"),  # type: ignore[attr-defined]
        replaces=matplotlib_png,
        what="plot",
    )


def write_json(
    path: str | os.PathLike,
    data: object,
    loads: Callable[[Path], object],
    what: str,
    indent: int | None = 2,
    separators: tuple[str, str] | None = None,
) -> Path:
    """Strict JSON (no NaN or Infinity: a ``UsageError`` names the path) through a temporary file; it
    replaces only what ``loads`` recognises."""
    try:
        text = json.dumps(data, indent=indent, separators=separators, allow_nan=False)
    except ValueError as exc:
        raise InputError(
            f"{path}: the {what} would hold a value JSON cannot carry (NaN or infinity, from the "
            f"input data?: {exc}); nothing written"
        ) from None
    return atomic_write(path, lambda tmp: tmp.write_text(text, encoding="utf-8"), replaces=loads, what=what)
