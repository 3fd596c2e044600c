"""``smartposer data fetch``: every library file from ``BASE/OWNER/REPO/COMMIT/PATH`` into a folder of files.

Why from the repositories and not from us: the data is not ours to redistribute; a user gets the same bytes
from the same commits. Resumable (a file already there with the manifest's sha256 is skipped), safe against
a hostile or broken server: a response is read to at most the manifest's size + 1 byte (a longer one is
refused), written to a temporary name beside the target and renamed into place only once its sha256 matches;
a wrong hash is one ``RecordingError`` (exit 3) naming the file, and nothing of it is left behind.
"""

from __future__ import annotations

import hashlib
import logging
import os
import urllib.error
import urllib.request
from pathlib import Path

from smartposer.runtime_ref.errors import RecordingError, UsageError

from .catalog import SOURCES, Entry, entries
from .store import safe_name

log = logging.getLogger(__name__)

DEFAULT_BASE_URL = "https://raw.githubusercontent.com"
TIMEOUT_S = 60.0
CHUNK = 1 << 16


def _have(path: Path, e: Entry) -> bool:
    """A regular file (no link) with the manifest's size and sha256 already there."""
    if path.is_symlink() or not path.is_file() or path.stat().st_size != e.bytes:
        return False
    h = hashlib.sha256()
    with path.open("rb") as fh:
        for block in iter(lambda: fh.read(CHUNK), b""):
            h.update(block)
    return h.hexdigest() == e.sha256


def _download(url: str, e: Entry, tmp: Path, progress) -> None:
    h = hashlib.sha256()
    n = 0
    try:
        with urllib.request.urlopen(url, timeout=TIMEOUT_S) as resp, tmp.open("xb") as out:  # noqa: S310 - http(s)
            while True:
                block = resp.read(min(CHUNK, e.bytes + 1 - n))
                if not block:
                    break
                n += len(block)
                if n > e.bytes:
                    raise RecordingError(f"{e.file}: {url} sends more than the manifest's {e.bytes:,} bytes; refused")
                h.update(block)
                out.write(block)
                progress(len(block))
    except (urllib.error.URLError, OSError, ValueError) as exc:
        raise RecordingError(f"{e.file}: cannot download {url} ({exc})") from None
    if n != e.bytes or h.hexdigest() != e.sha256:
        raise RecordingError(f"{e.file}: {url} gave {n:,} bytes whose sha256 differs from the manifest's; refused")


def fetch(
    to: str | os.PathLike, base_url: str = DEFAULT_BASE_URL, only: list[str] | None = None, bar: bool = True
) -> dict[str, int]:
    """Download the library's files of ``only`` (default all sources) into ``to``; {"fetched", "kept"} counts."""
    if not base_url.startswith(("http://", "https://")):
        raise UsageError(f"--base-url must be an http(s) URL, got {base_url!r}")
    for s in only or []:
        if s not in SOURCES:
            raise UsageError(f"unknown source {s!r} (known: {', '.join(SOURCES)})")
    root = Path(to)
    if root.exists() and not root.is_dir():
        raise UsageError(f"{root}: exists and is not a folder")
    todo = [e for e in entries() if only is None or e.source in only]
    base = base_url.rstrip("/")
    counts = {"fetched": 0, "kept": 0}
    from tqdm import tqdm

    with tqdm(total=sum(e.bytes for e in todo), unit="B", unit_scale=True, disable=not bar, desc="fetch") as pbar:
        for e in todo:
            if not safe_name(e.file):  # the shipped manifest's; checked all the same
                raise RecordingError(f"{e.file}: not a safe relative name")
            path = root / e.file
            if _have(path, e):
                counts["kept"] += 1
                pbar.update(e.bytes)
                continue
            if path.exists() or path.is_symlink():  # not ours (we never leave a partial file at its name)
                raise UsageError(f"{path}: exists and is not the manifest's file; not overwritten (remove it)")
            path.parent.mkdir(parents=True, exist_ok=True)
            for stale in path.parent.glob(f".{path.name}.part-*"):  # ours, from a run that was killed
                stale.unlink()
            tmp = path.with_name(f".{path.name}.part-{os.getpid()}")
            try:
                _download(f"{base}/{e.url_path}", e, tmp, pbar.update)
                os.replace(tmp, path)
            finally:
                tmp.unlink(missing_ok=True)
            counts["fetched"] += 1
            log.info("fetched %s", e.file)
    return counts
