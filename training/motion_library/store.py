"""Where the library's files are read from: a folder holding the archives (``cmu.tar.xz``, ..., as the shared
data has them) or a folder of the files themselves (the manifest's ``file`` paths, as ``data fetch`` lays
them out), each source from whichever the folder has.

Input is hostile until checked. An archive is streamed once (``tarfile`` ``r|xz``, no seeking), and a member
that is a link, a device, or named outside the archive (absolute, ``..``) is refused with the archive's
name, as is one whose header declares more than ``MAX_MEMBER_BYTES`` or an archive whose members add up to
more than ``MAX_ARCHIVE_BYTES`` (an xz bomb is refused by its headers, not decompressed); a manifest file's
size is checked before it is read and its sha256 after, on every load. In a folder only regular files
inside it are read (no symbolic link anywhere on the path). Every refusal is a ``RecordingError`` (exit 3).
"""

from __future__ import annotations

import hashlib
import logging
import lzma
import os
import stat
import tarfile
from collections.abc import Iterable, Iterator
from pathlib import Path, PurePosixPath

from smartposer.runtime_ref.errors import RecordingError

from .catalog import Entry

log = logging.getLogger(__name__)

MAX_MEMBER_BYTES = 64 << 20  # the largest library file is 4.2 MB
MAX_ARCHIVE_BYTES = 1 << 30  # the largest archive holds 0.2 GB
MAX_MEMBERS = 10_000


def safe_name(name: str) -> bool:
    """A relative path of plain components: no absolute path, ``..``, backslash, NUL or empty part."""
    p = PurePosixPath(name)
    return (
        bool(name)
        and not p.is_absolute()
        and "\\" not in name
        and "\0" not in name
        and all(part not in ("", ".", "..") for part in name.split("/"))
    )


def sha256(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def verify(entry: Entry, data: bytes, where: str) -> bytes:
    if len(data) != entry.bytes or sha256(data) != entry.sha256:
        raise RecordingError(
            f"{where}: sha256 differs from the manifest's ({len(data):,} bytes, {entry.sha256[:12]}...)"
        )
    return data


def _archive_members(path: Path, wanted: dict[str, Entry]) -> Iterator[tuple[Entry, bytes]]:
    where = str(path)
    total = count = 0
    seen: set[str] = set()
    try:
        st = os.lstat(path)
        if not stat.S_ISREG(st.st_mode):
            raise RecordingError(f"{where}: not a regular file (a link, folder or device?)")
        with path.open("rb") as fh, tarfile.open(fileobj=fh, mode="r|xz") as tar:
            for m in tar:
                count += 1
                total += max(m.size, 0)
                at = f"{where}: member {m.name!r}"
                if count > MAX_MEMBERS or total > MAX_ARCHIVE_BYTES:
                    raise RecordingError(f"{where}: more than {MAX_MEMBERS} members or {MAX_ARCHIVE_BYTES:,} bytes")
                if not safe_name(m.name):
                    raise RecordingError(f"{at}: not a safe relative name (absolute or '..'); refused")
                if m.isdir():
                    continue
                if not m.isreg():
                    raise RecordingError(f"{at}: a link or device, not a regular file; refused")
                if m.size > MAX_MEMBER_BYTES:
                    raise RecordingError(f"{at}: {m.size:,} bytes, more than {MAX_MEMBER_BYTES:,}; refused")
                e = wanted.get(m.name)
                if e is None:
                    continue
                if m.size != e.bytes:
                    raise RecordingError(f"{at}: {m.size:,} bytes, the manifest says {e.bytes:,}")
                fobj = tar.extractfile(m)
                data = fobj.read(e.bytes + 1) if fobj is not None else b""
                seen.add(m.name)
                yield e, verify(e, data, f"{where}: {m.name}")
                if len(seen) == len(wanted):
                    return  # the rest of the archive is not decompressed
    except (tarfile.TarError, lzma.LZMAError, EOFError, OSError) as exc:
        raise RecordingError(f"{where}: not a readable .tar.xz ({type(exc).__name__}: {exc})") from None
    lost = sorted(set(wanted) - seen)
    if lost:
        raise RecordingError(f"{where}: {lost[0]}: missing from the archive ({len(lost)} file(s) missing)")


def _read_in_folder(root: Path, e: Entry) -> bytes:
    """A regular file under ``root`` at the manifest's path, no link on the way, size checked first."""
    where = str(root / e.file)
    p = root
    for part in e.file.split("/"):
        p = p / part
        try:
            st = os.lstat(p)
        except FileNotFoundError:
            raise RecordingError(f"{where}: missing") from None
        if stat.S_ISLNK(st.st_mode):
            raise RecordingError(f"{p}: a symbolic link; refused")
    if not stat.S_ISREG(st.st_mode):
        raise RecordingError(f"{where}: not a regular file")
    if st.st_size != e.bytes:
        raise RecordingError(f"{where}: {st.st_size:,} bytes, the manifest says {e.bytes:,}")
    fd = os.open(p, os.O_RDONLY | getattr(os, "O_NOFOLLOW", 0) | getattr(os, "O_NONBLOCK", 0))
    with os.fdopen(fd, "rb") as fh:
        return verify(e, fh.read(e.bytes + 1), where)


def layout(root: Path, archive: str) -> str:
    """'archive' if ``root`` holds the source's archive, else 'files'."""
    return "archive" if (root / archive).exists() or (root / archive).is_symlink() else "files"


def read_files(root: str | os.PathLike, wanted: Iterable[Entry]) -> Iterator[tuple[Entry, bytes]]:
    """(entry, verified bytes) for each wanted file, each archive streamed once, in the archive's order."""
    root = Path(root)
    if not root.is_dir():
        raise RecordingError(f"{root}: not a folder (want the folder of the archives or of the files)")
    by_archive: dict[str, dict[str, Entry]] = {}
    for e in wanted:
        by_archive.setdefault(e.archive, {})[e.file] = e
    for archive, files in by_archive.items():
        if layout(root, archive) == "archive":
            log.debug("reading %d file(s) from %s", len(files), root / archive)
            yield from _archive_members(root / archive, files)
        else:
            for e in files.values():
                yield e, _read_in_folder(root, e)
