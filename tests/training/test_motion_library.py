"""The motion library (issue 42): manifest, per-rig readers and checks, data check/fetch, hostile input.

Synthetic files made here always run; the tests on the real archives run when ``../shared/mocap`` is beside
the checkout (as in CI) and read only a few small members at the head of an archive."""

from __future__ import annotations

import csv
import dataclasses
import hashlib
import http.server
import io
import os
import tarfile
import threading
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("bvh")
pytest.importorskip("tqdm")

from smartposer.cli import main  # noqa: E402
from smartposer.runtime_ref.errors import InputError, RecordingError, UsageError  # noqa: E402
from smartposer.training import motion_library as lib  # noqa: E402
from smartposer.training.motion_library import catalog, readers, store  # noqa: E402
from smartposer.training.motion_library.fetch import fetch  # noqa: E402
from smartposer.training.simulator.kinematics import transplant_arm  # noqa: E402

#: the shared data beside the checkout (CI: ../shared), or where SMARTPOSER_MOCAP says (a worktree elsewhere)
SHARED = Path(os.environ.get("SMARTPOSER_MOCAP") or Path(__file__).resolve().parents[2].parent / "shared" / "mocap")
REPO = "someone/cgspeed"
COMMIT = "a" * 40


def _chain(name, offset, children, channels="Zrotation Xrotation Yrotation", root=False, end=(0, -5, 0)):
    return {"name": name, "offset": offset, "children": children, "channels": channels, "root": root, "end": end}


def _rig(mirror: bool = False) -> dict:
    """A cgspeed-named skeleton in cm, y up, facing +z, its left at +x (at -x if ``mirror``)."""
    s = -1.0 if mirror else 1.0

    def arm(p):
        x = s if p == "l" else -s
        hand = _chain(
            f"{p}Hand", (x * 22, 0, 0), [_chain(f"{p}Thumb1", (x * 2, 0, 3), []), _chain(f"{p}Mid1", (x * 8, 0, 0), [])]
        )
        return _chain(
            f"{p}Collar",
            (x * 3, 20, 0),
            [_chain(f"{p}Shldr", (x * 15, 0, 0), [_chain(f"{p}ForeArm", (x * 28, 0, 0), [hand])])],
        )

    def leg(p):
        x = s if p == "l" else -s
        return _chain(
            f"{p}Thigh",
            (x * 9, 0, 0),
            [_chain(f"{p}Shin", (0, -45, 0), [_chain(f"{p}Foot", (0, -45, 0), [], end=(0, -5, 12))])],
        )

    chest = _chain(
        "chest", (0, 20, 0), [_chain("neck", (0, 20, 0), [_chain("head", (0, 10, 0), [])]), arm("l"), arm("r")]
    )
    return _chain(
        "hip",
        (0, 0, 0),
        [_chain("abdomen", (0, 20, 0), [chest]), leg("l"), leg("r")],
        "Xposition Yposition Zposition Zrotation Xrotation Yrotation",
        root=True,
    )


def _bvh(n: int = 40, mirror: bool = False, glitch: bool = False) -> bytes:
    """A BVH take: frame 0 a T-pose, then knees bent 30 deg and elbows 40 deg forward, swinging slowly."""
    rig = _rig(mirror)
    names: list[str] = []
    lines = ["HIERARCHY"]

    def emit(j, depth):
        pad = "  " * depth
        lines.append(f"{pad}{'ROOT' if j['root'] else 'JOINT'} {j['name']}")
        lines.append(pad + "{")
        lines.append(f"{pad}  OFFSET {' '.join(f'{v:g}' for v in j['offset'])}")
        ch = j["channels"].split()
        lines.append(f"{pad}  CHANNELS {len(ch)} {' '.join(ch)}")
        names.append(j["name"])
        for c in j["children"]:
            emit(c, depth + 1)
        if not j["children"]:
            lines.append(f"{pad}  End Site")
            lines.append(pad + "  {")
            lines.append(f"{pad}    OFFSET {' '.join(f'{v:g}' for v in j['end'])}")
            lines.append(pad + "  }")
        lines.append(pad + "}")

    emit(rig, 0)
    lines += ["MOTION", f"Frames: {n}", "Frame Time: 0.0083333"]
    for k in range(n):
        row = []
        a = 0.0 if k == 0 else 1.0
        for name in names:
            z = x = y = 0.0
            if name.endswith("Shin"):
                x = 30 * a + 5 * np.sin(k / 5)
            if name.endswith("ForeArm"):
                y = (-40 if name.startswith("l") else 40) * a * (-1 if mirror else 1)
            if name.endswith("Shldr"):
                z = (-70 if name.startswith("l") else 70) * a * (-1 if mirror else 1)
            if name == "hip":
                row += [0.0, 90.0, 0.01 * k + (50.0 if glitch and k == n // 2 else 0.0)]
            row += [z, x, y]
        lines.append(" ".join(f"{v:.4f}" for v in row))
    return ("\n".join(lines) + "\n").encode()


def _entry(file: str, data: bytes, **kw) -> catalog.Entry:
    base = dict(
        file=file,
        archive="cmu.tar.xz",
        sha256=hashlib.sha256(data).hexdigest(),
        bytes=len(data),
        repository=REPO,
        commit=COMMIT,
        path=file.split("/", 1)[1],
        rig="cmu_cgspeed",
        units_m=0.01,
        up="y",
        fps=120.0,
        skip=1,
        skeleton="",
        person="CMU-99",
        group="CMU-99",
        activity="walk",
        description="",
        licence="CMU",
        use="any",
        excluded="",
    )
    return catalog.Entry(**(base | kw))


@pytest.fixture
def library(monkeypatch, tmp_path):
    """A manifest of two synthetic takes, and their files in ``tmp_path/files``."""
    files = {"someone__cgspeed/a/01.bvh": _bvh(), "someone__cgspeed/b/02.bvh": _bvh(50)}
    es = [_entry(f, d, person=f"CMU-9{i}") for i, (f, d) in enumerate(files.items())]
    monkeypatch.setattr(catalog, "_CACHE", es)
    root = tmp_path / "files"
    for f, d in files.items():
        (root / f).parent.mkdir(parents=True, exist_ok=True)
        (root / f).write_bytes(d)
    return root, files, es


def _tar(path: Path, members: list[tuple[str, bytes]], extra=None) -> Path:
    with tarfile.open(path, "w:xz") as tar:
        if extra:
            extra(tar)
        for name, data in members:
            ti = tarfile.TarInfo(name)
            ti.size = len(data)
            tar.addfile(ti, io.BytesIO(data))
    return path


def _cli(args, capsys) -> tuple[int, str]:
    rc = main(args)
    return rc, capsys.readouterr().err.strip()


# ---------------------------------------------------------------------------------------------- readers


def test_a_synthetic_cgspeed_take_reads_in_metres_z_up_with_the_left_arm_on_the_left(library):
    root, files, es = library
    m = readers.read_entry(es[0], files[es[0].file])
    assert m.n_frames == 39 and m.rate_hz == 120.0  # frame 0 (the T-pose) dropped
    j = m.joints
    assert np.median(np.linalg.norm(j["left_elbow"] - j["left_shoulder"], axis=1)) == pytest.approx(0.28, abs=1e-6)
    assert (j["head"][:, 2] > j["pelvis"][:, 2] + 0.5).all()
    assert readers.left_side(m) > 0.1
    F = m.orientations["left_forearm"]
    assert np.allclose(np.einsum("tji,tjk->tik", F, F), np.eye(3), atol=1e-9)
    assert np.allclose(F[:, :, 0], (j["left_wrist"] - j["left_elbow"]) / 0.22, atol=1e-6)
    # the T-pose's palm-down hand turned down 70 deg about the forward axis: its back faces out, 20 deg up from level
    assert np.allclose(F[:, :, 2], [0.0, np.sin(np.radians(70)), np.cos(np.radians(70))], atol=1e-6)
    M = np.diag([1.0, -1.0, 1.0])  # the take is mirror-symmetric: the right forearm is the left's mirror image
    assert np.allclose(m.orientations["right_forearm"], M @ F @ M, atol=1e-9)


def test_a_segments_rest_back_of_the_hand_turns_as_the_hands_geometry_does(library, monkeypatch):
    _, files, es = library
    by_hand = readers.read_entry(es[0], files[es[0].file]).orientations
    rig = readers.RIGS["cmu_cgspeed"]
    monkeypatch.setitem(readers.RIGS, "cmu_cgspeed", dataclasses.replace(rig, forearm=("segment", "lHand")))
    by_segment = readers.read_entry(es[0], files[es[0].file]).orientations
    for side in ("left_forearm", "right_forearm"):
        assert np.allclose(by_segment[side], by_hand[side], atol=1e-9)


def test_a_mirrored_take_a_glitch_and_a_wrong_unit_are_refused_by_name(library):
    _, _, es = library
    for data, units, what in (
        (_bvh(mirror=True), 0.01, "left is not left"),
        (_bvh(glitch=True), 0.01, "faster"),
        (_bvh(), 0.1, "upper arm"),
    ):
        e = dataclasses.replace(es[0], units_m=units)
        with pytest.raises(RecordingError, match=what) as err:
            readers.read_entry(e, data)
        assert es[0].file in str(err.value)


def test_training_never_gets_hdm05_and_arms_are_only_arms():
    with pytest.raises(InputError, match="never training"):
        catalog.select(["hdm05"], purpose="train")
    with pytest.raises(InputError, match="never training"):
        catalog.select(persons=["HDM05-bd"], purpose="train")
    assert not any(e.source == "hdm05" for e in catalog.select(purpose="train"))
    assert {e.source for e in catalog.select(["hdm05"], purpose="test")} == {"hdm05"}
    with pytest.raises(InputError, match="arm-only"):
        catalog.select(["tum_hrc"], purpose="train")
    assert {e.source for e in catalog.select(purpose="train", arms=True)} == {"tum_hrc"}
    assert not any(e.excluded for e in catalog.select(purpose="validation"))


def test_the_shipped_manifest_is_whole_and_pinned():
    es = catalog.entries()
    assert len(es) == 444 and len({e.file for e in es}) == 444
    assert all(len(e.commit) == 40 and e.file.endswith(e.path) for e in es)
    takes = [e for e in es if e.is_take]
    assert {e.skeleton for e in takes if e.skeleton} <= {e.file for e in es}
    assert {e.fps for e in takes if e.person in ("CMU-60", "CMU-61")} == {60.0}  # not the header's 120
    assert {e.group for e in takes if e.person in ("CMU-60", "CMU-61")} == {"CMU-60+61"}


# ------------------------------------------------------------------------------------- folders, archives


def test_load_reads_a_folder_of_files_and_an_archive_alike(library, tmp_path):
    root, files, es = library
    got = lib.load(root, purpose="validation")
    assert [e.file for _, e in got] == [e.file for e in es] and got[0][1].person == "CMU-90"
    arch = tmp_path / "arch"
    arch.mkdir()
    _tar(arch / "cmu.tar.xz", list(files.items()))
    again = lib.load(arch, purpose="validation")
    assert np.array_equal(again[1][0].joints["left_wrist"], got[1][0].joints["left_wrist"])
    assert lib.check_folder(arch)["cmu"] == {"files": 2, "bytes": sum(e.bytes for e in es), "persons": 2}


def _symlink(tar):
    ti = tarfile.TarInfo("someone__cgspeed/evil")
    ti.type, ti.linkname = tarfile.SYMTYPE, "/etc/passwd"
    tar.addfile(ti)


def _hardlink(tar):
    ti = tarfile.TarInfo("someone__cgspeed/hard")
    ti.type, ti.linkname = tarfile.LNKTYPE, "someone__cgspeed/a/01.bvh"
    tar.addfile(ti)


@pytest.mark.parametrize(
    "members, extra, what",
    [
        ([("../evil.bvh", b"x")], None, "'../evil.bvh': not a safe relative name"),
        ([("/abs.bvh", b"x")], None, "'/abs.bvh': not a safe relative name"),
        ([], _symlink, "'someone__cgspeed/evil': a link or device"),
        ([], _hardlink, "'someone__cgspeed/hard': a link or device"),
        ([("someone__cgspeed/big", bytes(5000))], None, "more than 4,096; refused"),
    ],
)
def test_a_hostile_archive_is_one_line_exit_3(library, tmp_path, capsys, monkeypatch, members, extra, what):
    _, files, _ = library
    monkeypatch.setattr(store, "MAX_MEMBER_BYTES", 4096)  # the hostile member comes first; the takes are larger
    d = tmp_path / "hostile"
    d.mkdir()
    _tar(d / "cmu.tar.xz", members + list(files.items()), extra)
    rc, err = _cli(["data", "check", str(d)], capsys)
    assert rc == 3 and len(err.splitlines()) == 1 and what in err, err


def test_an_xz_bomb_is_refused_by_its_headers_not_decompressed(library, tmp_path, capsys, monkeypatch):
    _, files, _ = library
    monkeypatch.setattr(store, "MAX_ARCHIVE_BYTES", 1 << 20)
    d = tmp_path / "bomb"
    d.mkdir()
    _tar(d / "cmu.tar.xz", [(f"someone__cgspeed/pad{i}", bytes(400_000)) for i in range(4)] + list(files.items()))
    assert (d / "cmu.tar.xz").stat().st_size < 20_000
    rc, err = _cli(["data", "check", str(d)], capsys)
    assert rc == 3 and "more than 10000 members or 1,048,576 bytes" in err


def test_data_check_names_the_first_file_that_differs_or_is_missing(library, capsys):
    root, files, es = library
    assert _cli(["data", "check", str(root)], capsys)[0] == 0
    p = root / es[1].file
    data = p.read_bytes()
    p.write_bytes(data[:-9] + bytes([data[-9] ^ 1]) + data[-8:])  # one bit of the last frame
    rc, err = _cli(["data", "check", str(root)], capsys)
    assert rc == 3 and f"{es[1].file}: sha256 differs" in err and len(err.splitlines()) == 1
    p.unlink()
    p.symlink_to(root / es[0].file)
    rc, err = _cli(["data", "check", str(root)], capsys)
    assert rc == 3 and "symbolic link" in err
    p.unlink()
    rc, err = _cli(["data", "check", str(root)], capsys)
    assert rc == 3 and f"{es[1].file}: missing" in err


def test_a_wrong_member_in_an_archive_fails_its_hash(library, tmp_path, capsys):
    _, files, es = library
    bad = dict(files)
    bad[es[0].file] = bad[es[0].file].replace(b"Frames: 40", b"Frames: 41")
    d = tmp_path / "wrong"
    d.mkdir()
    _tar(d / "cmu.tar.xz", list(bad.items()))
    rc, err = _cli(["data", "check", str(d)], capsys)
    assert rc == 3 and f"cmu.tar.xz: {es[0].file}: sha256 differs" in err


# ------------------------------------------------------------------------------------------------- fetch


@pytest.fixture
def server(tmp_path):
    """A loopback HTTP server of ``tmp_path/serve`` (URL/OWNER/REPO/COMMIT/PATH), stopped after the test."""
    root = tmp_path / "serve"
    root.mkdir()

    class Quiet(http.server.SimpleHTTPRequestHandler):
        def __init__(self, *a, **kw):
            super().__init__(*a, directory=str(root), **kw)

        def log_message(self, *a):
            pass

    httpd = http.server.ThreadingHTTPServer(("127.0.0.1", 0), Quiet)
    t = threading.Thread(target=httpd.serve_forever, daemon=True)
    t.start()
    yield root, f"http://127.0.0.1:{httpd.server_address[1]}"
    httpd.shutdown()
    httpd.server_close()
    t.join(timeout=10)


def _serve(root: Path, e: catalog.Entry, data: bytes) -> None:
    p = root / e.repository / e.commit / e.path
    p.parent.mkdir(parents=True, exist_ok=True)
    p.write_bytes(data)


def test_fetch_downloads_checks_and_resumes(library, server, tmp_path, capsys):
    _, files, es = library
    root, url = server
    for e in es:
        _serve(root, e, files[e.file])
    to = tmp_path / "got"
    rc, err = _cli(["data", "fetch", "--to", str(to), "--base-url", url], capsys)
    assert rc == 0 and "fetch" in err  # tqdm's bar on stderr
    assert all((to / e.file).read_bytes() == files[e.file] for e in es)
    assert fetch(to, url, bar=False) == {"fetched": 0, "kept": 2}
    (to / es[1].file).unlink()
    stale = to / Path(es[1].file).parent / ".02.bvh.part-1"  # a killed run's partial download
    stale.write_bytes(b"HIER")
    assert fetch(to, url, bar=False) == {"fetched": 1, "kept": 1}
    assert not stale.exists() and (to / es[1].file).read_bytes() == files[es[1].file]
    (to / es[0].file).write_bytes(b"not ours")
    with pytest.raises(UsageError, match="not overwritten"):
        fetch(to, url, bar=False)
    assert (to / es[0].file).read_bytes() == b"not ours"
    assert lib.load(to, purpose="validation", persons=["CMU-91"])[0][1].file == es[1].file


def test_fetch_refuses_a_wrong_hash_or_an_oversize_response_and_leaves_nothing(library, server, tmp_path, capsys):
    _, files, es = library
    root, url = server
    _serve(root, es[0], files[es[0].file][:-1] + b" ")  # same size, other bytes
    _serve(root, es[1], files[es[1].file] + b"more")
    to = tmp_path / "got"
    rc, err = _cli(["data", "fetch", "--to", str(to), "--base-url", url, "-q"], capsys)
    assert rc == 3 and f"{es[0].file}:" in err and "sha256 differs" in err and len(err.splitlines()) == 1
    assert not [p for p in to.rglob("*") if p.is_file()]
    _serve(root, es[0], files[es[0].file])
    rc, err = _cli(["data", "fetch", "--to", str(to), "--base-url", url, "-q"], capsys)
    assert rc == 3 and "sends more than the manifest's" in err
    assert [p.name for p in to.rglob("*") if p.is_file()] == ["01.bvh"]
    rc, err = _cli(["data", "fetch", "--to", str(to), "--base-url", url + "/nothing", "--only", "cmu", "-q"], capsys)
    assert rc == 3 and "cannot download" in err


# ------------------------------------------------------------------------------- the real data, if beside


needs_shared = pytest.mark.skipif(not (SHARED / "manifest.csv").is_file(), reason="../shared/mocap not beside")


@needs_shared
def test_the_shipped_manifest_matches_the_shared_one():
    rows = list(csv.DictReader((SHARED / "manifest.csv").open(encoding="utf-8")))
    assert {(r["file"], r["sha256"]) for r in rows} == {(e.file, e.sha256) for e in catalog.entries()}


@needs_shared
def test_real_takes_at_the_head_of_three_archives_read_pass_their_checks_and_transplant():
    es = catalog.entries()
    amc = next(e for e in es if e.source == "hdm05" and e.is_take)
    asf = next(e for e in es if e.file == amc.skeleton)
    idle = next(e for e in es if e.source == "reactidle")
    arm = next(e for e in es if e.source == "tum_hrc")
    got = {e.file: d for e, d in store.read_files(SHARED, [asf, amc, idle, arm])}  # each archive's first members
    m = readers.read_entry(amc, got[amc.file], got[asf.file])
    assert m.rate_hz == 120.0 and readers.left_side(m) > 0 and "left_forearm" in m.orientations
    body = readers.read_entry(idle, got[idle.file])
    assert body.rate_hz == 24.0 and "left_forearm" in body.orientations
    tum = readers.read_entry(arm, got[arm.file])
    assert tum.rate_hz == 100.0 and readers.RIGS[arm.rig].arm_only
    both = transplant_arm(body, tum)
    assert both.n_frames <= body.n_frames and np.allclose(
        both.joints["left_knee"], body.joints["left_knee"][: both.n_frames]
    )
