"""Make ``training/motion_library/manifest.csv`` from the shared data's manifest (a maintainer's script, not
installed): ``python3 tools/make_motion_manifest.py [../shared/mocap]``.

It fills what the shared manifest leaves open (the ASF skeletons' path and full commit, each file's size,
read from the archives once), names each file's rig, units, up axis and split group, and writes the licence
and use each source's licence allows (README of the shared data). Units are stated per source here and
checked on every load by bone length and body height (``readers.check``), never assumed silently.
"""

from __future__ import annotations

import csv
import re
import sys
import tarfile
from pathlib import Path

from smartposer.training.motion_library.catalog import COLUMNS  # an editable install of this checkout

OUT = Path(__file__).resolve().parents[1] / "training" / "motion_library" / "manifest.csv"
#: repository -> (rig, metres per unit, licence, use); Przestr's subject 16 is another rig (below)
REPOS = {
    "DragonForgedTheArtist/IClone-CMU-Mocap": ("iclone", 0.01, "CMU", "any"),
    # beemsoft's "_scaled" files are Przestr's cgspeed skeleton (every offset identical) divided by 128, not 100:
    # in metres they would be a 1.3 m person with a 0.22 m upper arm; 1.28 m per unit makes them Przestr's
    "beemsoft/webxr-handtracking-playground": ("cmu_cgspeed", 1.28, "CMU", "any"),
    "Przestr/motion-capture": ("cmu_cgspeed", 0.01, "CMU", "any"),
    "Enekoassets/ReActIdle": ("reactidle", 1.0, "MIT", "any"),
    "JakobThumm/human-robot-animations": ("tum_hrc", 0.001, "MIT", "arm"),
    "zhangchi8620/JointLearning-HDM05": ("hdm05_asf", 0.0, "CC-BY-SA-3.0", "evaluation"),
}
#: the CMU converters that put a T-pose in front of each take (README: Przestr, beemsoft, iClone): how many
#: leading frames to drop. Przestr's blend out of it over the next frames (measured: the left wrist at 25-30 m/s
#: over frames 1-3 of most takes, 5 m/s by frame 4, by frame 8 in 09_10, at 120 fps), so eight go there.
#: files that fail a check on load (``readers.check``; measured on every file), left out of every selection
EXCLUDED = {
    "CollaborativeHammering/7.bvh": "left wrist at 89 m/s (a marker glitch)",
    "PickPlaceCloseHuman/2.bvh": "left wrist at 42 m/s (a marker glitch)",
    "RobotHandball/0.bvh": "left is not left by the elbows' bend (-0.05 m)",
    "RobotHandball/1.bvh": "left is not left by the elbows' bend (-0.07 m)",
    "public/shared/bvh/60/60_15_scaled.bvh": "left wrist at 32 m/s at frame 731 (a one-frame glitch)",
}
T_POSE_FIRST = {
    "DragonForgedTheArtist/IClone-CMU-Mocap": 1,
    "beemsoft/webxr-handtracking-playground": 1,
    "Przestr/motion-capture": 8,
}


def main(shared: Path) -> int:
    rows = list(csv.DictReader((shared / "manifest.csv").open(encoding="utf-8")))
    sizes: dict[str, int] = {}
    for archive in sorted({r["archive"] for r in rows}):
        with tarfile.open(shared / archive, "r|xz") as tar:
            sizes.update({m.name: m.size for m in tar if m.isreg()})
    full = {r["source_repo"]: r["commit"] for r in rows if len(r["commit"]) == 40}
    out = []
    for r in rows:
        repo = r["source_repo"]
        rig, units, licence, use = REPOS[repo]
        path = r["original_path"] or r["file"].split("/", 1)[1]
        assert r["file"] == repo.replace("/", "__") + "/" + path, r["file"]
        commit = r["commit"] if len(r["commit"]) == 40 else full[repo]
        assert commit.startswith(r["commit"]), (r["file"], commit)
        subject16 = repo == "Przestr/motion-capture" and path.startswith("data/16/")
        if subject16:  # ASF-named BVH in the ASF's unit (inch / 0.45), 30 fps, no T-pose frame (looked at)
            rig, units = "cmu_przestr16", 0.0254 / 0.45
        skeleton = ""
        m = re.fullmatch(r"ASF/AMC \((.+\.asf)\)", r["format"])
        if m:
            skeleton = repo.replace("/", "__") + "/" + m.group(1)
        person = r["subject"] or ""
        if r["format"] == "ASF skeleton":
            person = "HDM05-" + Path(path).stem.split("_")[1]
        if person.startswith("TUM-HRC"):
            person = "TUM-HRC"
        group = "CMU-60+61" if person in ("CMU-60", "CMU-61") else person  # a salsa take's two partners
        out.append(
            {
                "file": r["file"],
                "archive": r["archive"],
                "sha256": r["sha256"],
                "bytes": sizes[r["file"]],
                "repository": repo,
                "commit": commit,
                "path": path,
                "rig": rig,
                "units_m": f"{units:.9g}",
                "up": "y",
                "fps": r["fps_true"],
                "skip": 0 if subject16 else T_POSE_FIRST.get(repo, 0),
                "skeleton": skeleton,
                "person": person,
                "group": group,
                "activity": r["activity"],
                "description": r["source_description"],
                "licence": licence,
                "use": use,
                "excluded": EXCLUDED.get(path, ""),
            }
        )
    with OUT.open("w", encoding="utf-8", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=COLUMNS, lineterminator="\n")
        w.writeheader()
        w.writerows(out)
    print(f"{OUT}: {len(out)} files")
    return 0


if __name__ == "__main__":
    sys.exit(main(Path(sys.argv[1]) if len(sys.argv) > 1 else Path(__file__).resolve().parents[2] / "shared" / "mocap"))
