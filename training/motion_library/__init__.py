"""The motion library: real people's motion capture (ReActIdle, CMU, TUM-HRC, HDM05), read where it is.

Nothing of it is in this repository. ``load(root, ...)`` reads a folder holding the source archives (as
``../shared/mocap`` has them) or the files themselves (as ``smartposer data fetch`` downloads them), checks
every file against the shipped manifest (``catalog``), reads it with its rig's reader (``readers``) and
checks the body; ``check_folder`` verifies a folder without reading motion; ``fetch`` downloads the files.
"""

from __future__ import annotations

import logging
import os
from collections import Counter

from smartposer.runtime_ref.errors import RecordingError

from ..simulator.kinematics import Motion
from .catalog import SOURCES, Entry, entries, select
from .readers import read_entry
from .store import read_files

log = logging.getLogger(__name__)

__all__ = ["SOURCES", "Entry", "check_folder", "entries", "load", "select"]


def load(
    root: str | os.PathLike,
    sources: list[str] | None = None,
    purpose: str = "train",
    persons: list[str] | None = None,
    activities: list[str] | None = None,
    arms: bool = False,
) -> list[tuple[Motion, Entry]]:
    """The library's takes for ``purpose`` as (``Motion``, ``Entry``) pairs, in the manifest's order.

    ``Entry`` carries the person, split group, activity, licence and use. Selection (``catalog.select``):
    training never gets HDM05 (refused if named); ``arms=True`` gives only TUM-HRC (an arm for
    ``transplant_arm``, never a body). Each archive is streamed once; a file that fails its sha256 or a check
    is a ``RecordingError`` naming it."""
    chosen = select(sources, purpose, persons, activities, arms)
    skeletons = {e.skeleton for e in chosen if e.skeleton}
    wanted = chosen + [e for e in entries() if e.file in skeletons]
    order = {e.file: i for i, e in enumerate(chosen)}
    asf: dict[str, bytes] = {}
    pending: list[tuple[Entry, bytes]] = []
    out: list[tuple[Motion, Entry]] = []
    for e, data in read_files(root, wanted):
        if e.file in skeletons:
            asf[e.file] = data
            if e.file in order:
                out.append((read_entry(e, data), e))
            continue
        if e.skeleton and e.skeleton not in asf:
            pending.append((e, data))  # its skeleton comes later in the archive
            continue
        out.append((read_entry(e, data, asf.get(e.skeleton)), e))
    out += [(read_entry(e, data, asf[e.skeleton]), e) for e, data in pending]
    out.sort(key=lambda me: order[me[1].file])
    log.info("motion library: %d takes, %s", len(out), dict(Counter(e.source for _, e in out)))
    return out


def check_folder(root: str | os.PathLike, sources: list[str] | None = None) -> dict[str, dict[str, int]]:
    """Every manifest file of ``sources`` (default all) present under ``root`` with its sha256: per source,
    files and persons. The first file that is missing or differs is a ``RecordingError`` naming it."""
    for s in sources or []:
        if s not in SOURCES:
            raise RecordingError(f"unknown source {s!r} (known: {', '.join(SOURCES)})")
    wanted = [e for e in entries() if sources is None or e.source in sources]
    counts: dict[str, dict[str, int]] = {}
    persons: dict[str, set[str]] = {}
    for e, _ in read_files(root, wanted):
        c = counts.setdefault(e.source, {"files": 0, "bytes": 0, "persons": 0})
        c["files"] += 1
        c["bytes"] += e.bytes
        persons.setdefault(e.source, set()).add(e.person)
    for s, c in counts.items():
        c["persons"] = len(persons[s])
    return counts
