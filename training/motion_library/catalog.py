"""The motion library's own manifest: one row per file of the real motion capture the project reads.

Why a manifest of our own (``manifest.csv``, package data, made once by ``tools/make_motion_manifest.py``
from the shared data's manifest): the readers must not guess what a file is. Each row states where the
file comes from (repository, commit, path: what ``data fetch`` downloads), its sha256 and size (checked on
every load), which rig it is (``readers.RIGS``), its units (metres per file unit), up axis, true frame
rate (never a header's: CMU 60/61 headers say 120, the takes are 60), how many leading frames are a
converter's T-pose and its blend into the take, the person, the split group (the two partners of a salsa
take are one group), the activity, the licence, the use its licence allows, and why a file that fails a
check on load is left out.
"""

from __future__ import annotations

import csv
import io
from dataclasses import dataclass
from importlib import resources

from smartposer.runtime_ref.errors import InputError

#: ``use`` values: ``any`` (training, validation, test), ``evaluation`` (validation and test only: HDM05 is
#: CC BY-SA 3.0 and the shipped checkpoint is MIT), ``arm`` (no legs: only as an arm on another source's body)
USES = ("any", "evaluation", "arm")
PURPOSES = ("train", "validation", "test")
#: source name (the archive's stem) -> archive file
SOURCES = {"reactidle": "reactidle.tar.xz", "cmu": "cmu.tar.xz", "tum_hrc": "tum_hrc.tar.xz", "hdm05": "hdm05.tar.xz"}
COLUMNS = tuple(
    "file archive sha256 bytes repository commit path rig units_m up fps skip skeleton person group activity "
    "description licence use excluded".split()
)


@dataclass(frozen=True)
class Entry:
    """One file of the library (a row of ``manifest.csv``); the ``info`` that ``load`` returns with a motion."""

    file: str  # path inside the archive, and inside a folder of the files
    archive: str
    sha256: str
    bytes: int
    repository: str  # OWNER/REPO
    commit: str  # 40 hex digits
    path: str  # inside the repository
    rig: str
    units_m: float  # metres per file unit (0 for an ASF/AMC take: the skeleton states its unit)
    up: str  # 'y' or 'z'
    fps: float  # the true frame rate (0 for a skeleton)
    skip: int  # leading frames to drop: a converter's T-pose and its blend into the take
    skeleton: str  # an AMC take's ASF file ('' otherwise)
    person: str
    group: str  # the unit a split by person keeps on one side
    activity: str
    description: str
    licence: str
    use: str
    excluded: str  # why a file that fails a check on load is left out of every selection ('' if it is not)

    @property
    def source(self) -> str:
        return self.archive.removesuffix(".tar.xz")

    @property
    def is_take(self) -> bool:
        """A motion (not an ASF skeleton, which only serves its takes)."""
        return self.fps > 0

    @property
    def url_path(self) -> str:
        return f"{self.repository}/{self.commit}/{self.path}"


def parse_manifest(text: str, where: str = "manifest.csv") -> list[Entry]:
    """Rows -> entries, strictly (every column, known rigs, uses and sources, hex digests); ``InputError``."""
    rows = list(csv.DictReader(io.StringIO(text)))
    out = []
    for i, r in enumerate(rows, 2):
        at = f"{where}:{i}"
        if set(COLUMNS) - set(r):
            raise InputError(f"{at}: missing column(s) {', '.join(sorted(set(COLUMNS) - set(r)))}")
        try:
            e = Entry(
                **{k: r[k] for k in COLUMNS if k not in ("bytes", "units_m", "fps", "skip")},
                bytes=int(r["bytes"]),
                units_m=float(r["units_m"]),
                fps=float(r["fps"] or 0),
                skip=int(r["skip"]),
            )
        except (TypeError, ValueError) as exc:
            raise InputError(f"{at}: {exc}") from None
        if e.use not in USES or e.archive not in SOURCES.values() or len(e.sha256) != 64 or len(e.commit) != 40:
            raise InputError(f"{at}: bad use, archive, sha256 or commit in {e.file!r}")
        out.append(e)
    return out


_CACHE: list[Entry] = []


def entries() -> list[Entry]:
    """The shipped manifest's entries (read once)."""
    if not _CACHE:
        text = resources.files(__package__).joinpath("manifest.csv").read_text(encoding="utf-8")
        _CACHE.extend(parse_manifest(text))
    return list(_CACHE)


def select(
    sources: list[str] | None = None,
    purpose: str = "train",
    persons: list[str] | None = None,
    activities: list[str] | None = None,
    arms: bool = False,
) -> list[Entry]:
    """The takes (not skeletons) for ``purpose``, refusing what the licence or the data forbid.

    ``purpose="train"`` refuses an ``evaluation`` source or person (HDM05) by name, and leaves it out when
    none is named, so a training set cannot contain it by accident. ``arms=False`` gives full bodies and
    refuses an arm-only source (TUM-HRC); ``arms=True`` gives only the arm-only sources' takes (for
    ``transplant_arm`` onto a body from another source)."""
    if purpose not in PURPOSES:
        raise InputError(f"purpose must be one of {', '.join(PURPOSES)}, got {purpose!r}")
    takes = [e for e in entries() if e.is_take]
    for s in sources or []:
        if s not in SOURCES:
            raise InputError(f"unknown source {s!r} (known: {', '.join(SOURCES)})")
    known_persons = {e.person: e for e in takes}
    for p in persons or []:
        if p not in known_persons:
            raise InputError(f"unknown person {p!r} (e.g. {', '.join(sorted(known_persons)[:4])}, ...)")
    named = [e for e in takes if e.source in (sources or [])] + [known_persons[p] for p in persons or []]
    for e in named:
        if purpose == "train" and e.use == "evaluation":
            raise InputError(f"{e.source} ({e.person}): licensed {e.licence}; validation and test only, never training")
        if (e.use == "arm") != arms:
            what = "arm-only (no legs): load it with arms=True" if e.use == "arm" else "a full body: arms=False"
            raise InputError(f"{e.source} ({e.person}) is {what}")
    out = [
        e
        for e in takes
        if (sources is None or e.source in sources)
        and (persons is None or e.person in persons)
        and (activities is None or e.activity in activities)
        and (e.use == "arm") == arms
        and not e.excluded
        and not (purpose == "train" and e.use == "evaluation")
    ]
    if not out:
        raise InputError(f"no file of the library matches sources={sources} persons={persons} activities={activities}")
    return out
