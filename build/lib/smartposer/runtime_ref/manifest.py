"""The export manifest (``manifest.json``): what an export folder holds, with hashes, and its verification.

Lives in ``runtime_ref`` (json + hashlib only) so that an app embedding the runtime can verify a model
folder before loading it, without torch.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from . import layout
from .errors import ManifestError
from .files import tree_sha256, tree_size

MANIFEST_FILENAME = "manifest.json"
MANIFEST_FORMAT = "smartposer-export-manifest"
MANIFEST_VERSION = 1


@dataclass(frozen=True)
class VerifyProblem:
    file: str
    problem: str

    def __str__(self) -> str:
        return f"{self.file}: {self.problem}"


def read_manifest(folder: str | os.PathLike) -> dict[str, Any]:
    folder = Path(folder)
    path = folder / MANIFEST_FILENAME
    if not folder.is_dir():
        raise ManifestError(f"{folder}: not a folder (expected the output of `smartposer export`)")
    if not path.is_file():
        raise ManifestError(f"{folder}: no {MANIFEST_FILENAME}; not an export folder (run `smartposer export` first)")
    try:
        data = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ManifestError(f"{path}: not readable JSON: {exc}") from None
    if not isinstance(data, dict) or data.get("format") != MANIFEST_FORMAT:
        raise ManifestError(f"{path}: field 'format' is not {MANIFEST_FORMAT!r}")
    if data.get("format_version") != MANIFEST_VERSION:
        raise ManifestError(f"{path}: manifest version {data.get('format_version')!r}, this toolkit reads {MANIFEST_VERSION}")
    lv = (data.get("metadata") or {}).get(layout.METADATA_PREFIX + "layout_version")
    if lv != str(layout.LAYOUT_VERSION):
        raise ManifestError(f"{path}: feature layout version {lv!r}, this toolkit uses {layout.LAYOUT_VERSION}")
    if not isinstance(data.get("artifacts"), list):
        raise ManifestError(f"{path}: field 'artifacts' missing or not a list")
    return data


def verify(folder: str | os.PathLike) -> list[VerifyProblem]:
    """Every listed file present with its recorded size and sha256; nothing listed missing."""
    folder = Path(folder)
    data = read_manifest(folder)
    problems: list[VerifyProblem] = []
    entries = list(data["artifacts"]) + ([data["weights"]] if isinstance(data.get("weights"), dict) else [])
    for entry in entries:
        name = entry.get("file")
        if not isinstance(name, str) or "/" in name or name.startswith("."):
            problems.append(VerifyProblem(str(name), "invalid file name in manifest"))
            continue
        path = folder / name
        if not path.exists():
            problems.append(VerifyProblem(name, "missing"))
            continue
        size = tree_size(path)
        if size != entry.get("size_bytes"):
            problems.append(VerifyProblem(name, f"size {size} bytes, manifest says {entry.get('size_bytes')} (truncated or altered)"))
            continue
        digest = tree_sha256(path)
        if digest != entry.get("sha256"):
            problems.append(VerifyProblem(name, f"sha256 {digest[:12]}..., manifest says {str(entry.get('sha256'))[:12]}... (altered)"))
    return problems


def verified_path(folder: str | os.PathLike, file: str) -> Path:
    """The path of ``file`` in an export folder, after checking it against the manifest (else ManifestError)."""
    folder = Path(folder)
    data = read_manifest(folder)
    entries = list(data["artifacts"]) + ([data["weights"]] if isinstance(data.get("weights"), dict) else [])
    entry = next((e for e in entries if e.get("file") == file), None)
    if entry is None:
        raise ManifestError(f"{folder}: {file} is not listed in {MANIFEST_FILENAME}")
    path = folder / file
    if not path.exists():
        raise ManifestError(f"{path}: missing (listed in {MANIFEST_FILENAME})")
    if tree_size(path) != entry.get("size_bytes") or tree_sha256(path) != entry.get("sha256"):
        raise ManifestError(f"{path}: does not match {MANIFEST_FILENAME} (truncated or altered); run `smartposer verify {folder}`")
    return path
