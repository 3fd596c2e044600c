"""The export manifest (``manifest.json``): what an export folder holds, with hashes, and its verification.

Lives in ``runtime_ref`` (json + hashlib only) so that an app embedding the runtime can verify a model
folder before loading it, without torch.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from . import layout
from .checks import json_depth
from .errors import ManifestError
from .files import tree_sha256, tree_size

MANIFEST_FILENAME = "manifest.json"
MANIFEST_FORMAT = "smartposer-export-manifest"
MANIFEST_VERSION = 1


#: manifest.json is a few KiB; anything near this is not ours (checked before parsing)
MAX_MANIFEST_BYTES = 1 << 20
MAX_JSON_DEPTH = 32
#: files ``smartposer validate`` writes beside the artifacts; not listed in the manifest, not reported
REPORT_FILES = ("parity.json", "parity.md")


@dataclass(frozen=True)
class VerifyProblem:
    file: str
    problem: str

    def __str__(self) -> str:
        return f"{self.file}: {self.problem}"


#: the longest file name a file system takes (a longer one is ENAMETOOLONG at the first look)
MAX_NAME_BYTES = 255


def _name_bytes(name: str) -> int:
    try:
        return len(os.fsencode(name))
    except UnicodeError:  # a lone surrogate no file system can name
        return MAX_NAME_BYTES + 1


def _plain(name: object) -> bool:
    return (
        isinstance(name, str)
        and bool(name)
        and "/" not in name
        and "\\" not in name
        and "\0" not in name
        and not name.startswith(".")
        and not os.path.isabs(name)
        and _name_bytes(name) <= MAX_NAME_BYTES
    )


def check_member(folder: Path, name: object, where: str) -> Path:
    """The one check every reader of an export folder applies to a file the manifest names: a plain name
    (no path separators, no ``..``, not absolute, not hidden) of a regular file, or of a folder (an
    ``.mlpackage``) holding only regular files and folders, inside ``folder``; never a symbolic link."""
    if not isinstance(name, str) or not _plain(name):
        raise ManifestError(f"{where}: file name {name!r} is not a plain file name inside the export folder")
    path = folder / name
    if path.is_symlink():
        raise ManifestError(f"{where}: {name} is a symbolic link; an export holds only its own files")
    if not path.exists():
        raise ManifestError(f"{where}: {name} is missing")
    if path.is_dir():
        for sub in path.rglob("*"):
            if sub.is_symlink() or not (sub.is_file() or sub.is_dir()):
                raise ManifestError(f"{where}: {sub.relative_to(folder)} is a symbolic link or not a regular file")
    elif not path.is_file():
        raise ManifestError(f"{where}: {name} is not a regular file")
    return path


@dataclass(frozen=True)
class ManifestEntry:
    """One file of an export: its name, size and sha256 (and, for artifacts, what it is)."""

    file: str
    sha256: str
    size_bytes: int
    format: str = ""
    kind: str = ""
    fields: dict[str, Any] = field(default_factory=dict, compare=False)  # everything else the pipeline records

    @classmethod
    def from_dict(cls, data: object, where: str) -> ManifestEntry:
        if not isinstance(data, dict):
            raise ManifestError(f"{where}: expected an object, got {type(data).__name__}")
        name, digest, size = data.get("file"), data.get("sha256"), data.get("size_bytes")
        if (
            not isinstance(name, str)
            or not isinstance(digest, str)
            or not isinstance(size, int)
            or isinstance(size, bool)
            or size < 0
        ):
            raise ManifestError(f"{where}: needs 'file' (text), 'sha256' (text) and 'size_bytes' (a whole number)")
        fmt, kind = data.get("format", ""), data.get("kind", "")
        if not isinstance(fmt, str) or not isinstance(kind, str):
            raise ManifestError(f"{where}: 'format' and 'kind' must be text")
        rest = {k: v for k, v in data.items() if k not in ("file", "sha256", "size_bytes", "format", "kind")}
        return cls(name, digest, size, fmt, kind, rest)

    def to_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {"file": self.file}
        if self.format:
            out["format"] = self.format
        if self.kind:
            out["kind"] = self.kind
        out.update({"sha256": self.sha256, "size_bytes": self.size_bytes})
        out.update(self.fields)
        return out


@dataclass(frozen=True)
class Manifest:
    """``manifest.json`` as data: the model artifacts, the weights bundle, companion files, and the rest of
    its fields.

    Used by the pipeline (writes it), ``verify``, ``validate`` and ``bench`` (read it). A manifest that
    names no model (no artifact, or no weights) is invalid. Companions are files that serve an artifact
    without being a model (an ``.ort`` file's ``required_operators.config``); each names its artifact in
    ``of`` and is hashed and verified like the rest.
    """

    artifacts: tuple[ManifestEntry, ...]
    weights: ManifestEntry
    fields: dict[str, Any] = field(default_factory=dict, compare=False)
    companions: tuple[ManifestEntry, ...] = ()

    @property
    def entries(self) -> tuple[ManifestEntry, ...]:
        return (*self.artifacts, self.weights, *self.companions)

    def entry(self, file: str) -> ManifestEntry | None:
        return next((e for e in self.entries if e.file == file), None)

    def __getitem__(self, key: str) -> Any:  # the recorded fields, e.g. manifest["source_checkpoint"]
        return self.fields[key]

    @classmethod
    def from_dict(cls, data: object, where: str) -> Manifest:
        if not isinstance(data, dict) or data.get("format") != MANIFEST_FORMAT:
            raise ManifestError(f"{where}: field 'format' is not {MANIFEST_FORMAT!r}")
        if data.get("format_version") != MANIFEST_VERSION:
            raise ManifestError(
                f"{where}: manifest version {data.get('format_version')!r}, this toolkit reads {MANIFEST_VERSION}"
            )
        meta = data.get("metadata")
        lv = meta.get(layout.METADATA_PREFIX + "layout_version") if isinstance(meta, dict) else None
        if lv != str(layout.LAYOUT_VERSION):
            given = f"the {type(lv).__name__} {lv!r}" if lv is not None and not isinstance(lv, str) else repr(lv)
            raise ManifestError(
                f"{where}: field 'metadata.{layout.METADATA_PREFIX}layout_version' is {given}; "
                f"this toolkit writes and reads the text {str(layout.LAYOUT_VERSION)!r}"
            )
        arts = data.get("artifacts")
        if not isinstance(arts, list) or not arts:
            raise ManifestError(f"{where}: field 'artifacts' must list at least one model file")
        artifacts = tuple(ManifestEntry.from_dict(a, f"{where}: artifacts[{k}]") for k, a in enumerate(arts))
        if data.get("weights") is None:
            raise ManifestError(f"{where}: field 'weights' is missing; an export always carries its weights bundle")
        weights = ManifestEntry.from_dict(data["weights"], f"{where}: weights")
        comps = data.get("companions", [])
        if not isinstance(comps, list):
            raise ManifestError(f"{where}: field 'companions' must be a list")
        companions = tuple(ManifestEntry.from_dict(c, f"{where}: companions[{k}]") for k, c in enumerate(comps))
        for k, c in enumerate(companions):
            if c.fields.get("of") not in {a.file for a in artifacts}:
                raise ManifestError(f"{where}: companions[{k}] ({c.file}): 'of' must name one of the artifacts")
        for key in ("source_checkpoint", "model_config", "identity"):
            if key in data and not isinstance(data[key], dict):
                raise ManifestError(f"{where}: field {key!r} must be an object, got {type(data[key]).__name__}")
        source = data.get("source_checkpoint", {})
        if "sha256" in source and not isinstance(source["sha256"], str):
            raise ManifestError(f"{where}: field 'source_checkpoint.sha256' must be text")
        names = [e.file for e in (*artifacts, weights, *companions)]
        if len(set(names)) != len(names):
            raise ManifestError(f"{where}: a file is listed twice")
        rest = {k: v for k, v in data.items() if k not in ("artifacts", "weights", "companions")}
        return cls(artifacts, weights, rest, companions)

    def companion(self, of: str, kind: str) -> ManifestEntry | None:
        """The companion file of kind ``kind`` serving artifact ``of``, if the export has one."""
        return next((c for c in self.companions if c.fields.get("of") == of and c.kind == kind), None)

    def to_dict(self) -> dict[str, Any]:
        out = {**self.fields, "weights": self.weights.to_dict(), "artifacts": [a.to_dict() for a in self.artifacts]}
        if self.companions:
            out["companions"] = [c.to_dict() for c in self.companions]
        return out

    @classmethod
    def read(cls, folder: str | os.PathLike) -> Manifest:
        """The manifest of an export folder, checked for form (size, depth, fields) before use."""
        folder = Path(folder)
        path = folder / MANIFEST_FILENAME
        if not folder.is_dir():
            raise ManifestError(f"{folder}: not a folder (expected the output of `smartposer export`)")
        if path.is_symlink() or (path.exists() and not path.is_file()):
            raise ManifestError(f"{path}: not a regular file")
        if not path.is_file():
            raise ManifestError(
                f"{folder}: no {MANIFEST_FILENAME}; not an export folder (run `smartposer export` first)"
            )
        if path.stat().st_size > MAX_MANIFEST_BYTES:
            raise ManifestError(
                f"{path}: {path.stat().st_size} bytes, larger than any manifest we write ({MAX_MANIFEST_BYTES})"
            )
        try:
            text = path.read_text(encoding="utf-8")
            if json_depth(text) > MAX_JSON_DEPTH:
                raise ManifestError(f"{path}: nested deeper than {MAX_JSON_DEPTH} levels; not a manifest we wrote")
            data = json.loads(text)
        except (OSError, UnicodeDecodeError, ValueError, RecursionError) as exc:  # ValueError: also a 5000-digit number
            raise ManifestError(f"{path}: not readable JSON: {str(exc)[:200]}") from None
        return cls.from_dict(data, str(path))

    def write(self, folder: str | os.PathLike) -> Path:
        path = Path(folder) / MANIFEST_FILENAME
        try:
            text = json.dumps(self.to_dict(), indent=2, sort_keys=False, allow_nan=False)
        except ValueError as exc:
            raise ManifestError(f"{path}: a field holds NaN or infinity, which JSON cannot carry ({exc})") from None
        path.write_text(text + "\n", encoding="utf-8")
        return path


def verify(folder: str | os.PathLike, manifest: Manifest | None = None) -> list[VerifyProblem]:
    """Every listed file a regular file inside the folder with its recorded size and sha256; files in the
    folder that the manifest does not list are reported too (``validate``'s reports excepted)."""
    folder = Path(folder)
    manifest = manifest or Manifest.read(folder)
    where = str(folder / MANIFEST_FILENAME)
    problems: list[VerifyProblem] = []
    for entry in manifest.entries:
        if _plain(entry.file) and not (folder / entry.file).exists() and not (folder / entry.file).is_symlink():
            problems.append(VerifyProblem(entry.file, "missing"))
            continue
        try:
            path = check_member(folder, entry.file, where)
        except ManifestError as exc:
            problems.append(VerifyProblem(entry.file, str(exc).removeprefix(where + ": ")))
            continue
        size = tree_size(path)
        if size != entry.size_bytes:
            problems.append(
                VerifyProblem(entry.file, f"size {size} bytes, manifest says {entry.size_bytes} (truncated or altered)")
            )
            continue
        digest = tree_sha256(path)
        if digest != entry.sha256:
            problems.append(
                VerifyProblem(entry.file, f"sha256 {digest[:12]}..., manifest says {entry.sha256[:12]}... (altered)")
            )
    for name in REPORT_FILES:  # validate writes these: a link or a folder there would take its report elsewhere
        report = folder / name
        if report.is_symlink() or (report.exists() and not report.is_file()):
            problems.append(VerifyProblem(name, "a report name, but a symbolic link or not a regular file; remove it"))
    listed = {e.file for e in manifest.entries} | {MANIFEST_FILENAME, *REPORT_FILES}
    for extra in sorted(p.name for p in folder.iterdir() if p.name not in listed):
        problems.append(VerifyProblem(extra, "in the folder but not listed in the manifest"))
    return problems


def check_replaceable_folder(folder: str | os.PathLike) -> Manifest:
    """An export folder that ``export --force`` may replace whole: its manifest is ours and every file in it
    is one the manifest lists (or ``validate``'s reports), present ones unaltered. A genuine manifest copied
    into a folder of other files, or an export the user added files to or edited, is refused (``ManifestError``
    naming the first file that is not the export's own): replacing the folder would delete it."""
    folder = Path(folder)
    manifest = Manifest.read(folder)
    foreign = [p for p in verify(folder, manifest) if p.problem != "missing"]
    if foreign:
        raise ManifestError(
            f"{folder}: holds files that are not this export's own ({foreign[0]}"
            f"{f'; and {len(foreign) - 1} more' if len(foreign) > 1 else ''}); move them out or choose another --out"
        )
    return manifest


def rebuild_advice(folder: str | os.PathLike, problems: list[VerifyProblem]) -> str:
    """What ``verify`` tells the user to do about ``problems``: ``export --force`` only when it would replace
    the folder (nothing in it but the export's files, some missing), else a new folder: never advice that
    deletes a user's file or is refused."""
    if all(p.problem == "missing" for p in problems):
        return "re-run `smartposer export --force` to rebuild it"
    return (
        "export into a new --out (`export --force` replaces only a folder holding nothing but the export's own, "
        "unaltered files)"
    )


def verified_path(folder: str | os.PathLike, file: str, manifest: Manifest | None = None) -> Path:
    """The path of ``file`` in an export folder, after the shared member check and its size and sha256
    against the manifest (else ``ManifestError``): what validate, bench and the runtime's loaders open."""
    folder = Path(folder)
    manifest = manifest or Manifest.read(folder)
    where = str(folder / MANIFEST_FILENAME)
    entry = manifest.entry(file)
    if entry is None:
        raise ManifestError(f"{folder}: {file} is not listed in {MANIFEST_FILENAME}")
    path = check_member(folder, entry.file, where)
    if tree_size(path) != entry.size_bytes or tree_sha256(path) != entry.sha256:
        raise ManifestError(
            f"{path}: does not match {MANIFEST_FILENAME} (truncated or altered); run `smartposer verify {folder}`"
        )
    return path
