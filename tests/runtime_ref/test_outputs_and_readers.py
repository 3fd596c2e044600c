"""Issue 27 (hostile outputs and inputs), the numpy-only half: one rule for every output (replace only what we
wrote, recognised by content, checked again at the rename, never through a link, an OSError a one-line exit
2, SIGTERM leaves no temporary), bounded readers (the .npy header, not only the zip directory), strict
manifests, and the Python API's arguments. Runs on the core install (no torch)."""

from __future__ import annotations

import errno
import json
import os
import subprocess
import sys
import threading
import zipfile
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from smartposer.runtime_ref import SmartPoserRuntime, StreamingPoser
from smartposer.runtime_ref.bundle import DEFAULT_BUNDLE
from smartposer.runtime_ref.errors import (
    EXIT_USAGE,
    BundleError,
    InputError,
    ManifestError,
    RecordingError,
    UsageError,
    exit_code_of,
)
from smartposer.runtime_ref.files import WRITTEN, atomic_dir, atomic_write, json_with_keys, read_npz, write_json
from smartposer.runtime_ref.manifest import MANIFEST_FILENAME, Manifest, verify
from smartposer.runtime_ref.recording import load_recording
from smartposer.runtime_ref.synthetic import random_frames


@pytest.fixture(scope="module")
def runtime() -> SmartPoserRuntime:
    return SmartPoserRuntime.from_bundle()


def _text(tmp: Path) -> None:
    tmp.write_text("new")


def _refuse(path: Path) -> None:
    raise ValueError("not ours")


# -- outputs -------------------------------------------------------------------------------------------------
def test_atomic_write_never_writes_through_or_replaces_a_link(tmp_path):
    target = tmp_path / "victim.txt"
    target.write_text("precious")
    link = tmp_path / "bench.json"
    link.symlink_to(target)
    with pytest.raises(UsageError, match="symbolic link"):
        atomic_write(link, _text)
    assert target.read_text() == "precious" and link.is_symlink()
    assert not list(tmp_path.glob(".tmp-*"))


def test_atomic_write_replaces_only_what_its_recogniser_accepts(tmp_path):
    out = tmp_path / "report.json"
    out.write_text("my own notes")
    with pytest.raises(UsageError, match="not a report written by this toolkit"):
        write_json(out, {"a": 1}, json_with_keys("a"), "report")
    assert out.read_text() == "my own notes"
    out.write_text(json.dumps({"a": 0}))  # an earlier report of ours: replaced
    write_json(out, {"a": 1}, json_with_keys("a"), "report")
    assert json.loads(out.read_text()) == {"a": 1}


def test_atomic_write_checks_again_at_the_rename(tmp_path):
    """A file that appears while the output is being written is never replaced unchecked."""
    out = tmp_path / "rec.npz"

    def write(tmp: Path) -> None:
        tmp.write_text("new")
        out.write_text("the user's file, made meanwhile")

    with pytest.raises(UsageError, match="appeared while"):
        atomic_write(out, write, new_only=True)
    assert out.read_text() == "the user's file, made meanwhile"
    with pytest.raises(UsageError, match="not a recording"):
        atomic_write(out, write, replaces=_refuse, what="recording")
    assert out.read_text() == "the user's file, made meanwhile"
    assert not list(tmp_path.glob(".tmp-*"))


def test_atomic_dir_never_replaces_a_folder_that_appeared_while_building(tmp_path):
    """`export --out race1` deleted a folder the user made at race1 while the build ran."""
    out = tmp_path / "race1"

    def build(folder: Path) -> None:
        (folder / "manifest.json").write_text("{}")
        out.mkdir()  # the user, meanwhile (an empty folder: a plain rename would replace it)

    with pytest.raises(UsageError, match="appeared while"):
        atomic_dir(out, build)
    assert out.is_dir() and not any(out.iterdir())
    assert not list(tmp_path.glob(".tmp-race1-*"))


def test_atomic_dir_with_force_replaces_only_what_is_still_ours_at_the_rename(tmp_path):
    out = tmp_path / "exp"
    out.mkdir()
    (out / "manifest.json").write_text("{}")

    def build(folder: Path) -> None:
        (folder / "new").write_text("x")
        (out / "thesis.txt").write_text("written meanwhile")

    def ours(path: Path) -> None:
        if (path / "thesis.txt").exists():
            raise ValueError("holds a file we did not write")

    with pytest.raises(UsageError, match="no longer an output of ours"):
        atomic_dir(out, build, force=True, replaces=ours)
    assert (out / "thesis.txt").read_text() == "written meanwhile"


@pytest.mark.parametrize("err", [errno.ENOSPC, errno.EROFS])
def test_a_full_or_read_only_disk_is_one_line_exit_2(tmp_path, monkeypatch, err):
    def replace(src, dst):
        raise OSError(err, os.strerror(err), str(dst))

    monkeypatch.setattr(os, "replace", replace)
    out = tmp_path / "out.txt"
    out.write_text("old")
    with pytest.raises(UsageError) as info:
        atomic_write(out, _text)
    assert str(out) in str(info.value) and os.strerror(err) in str(info.value)
    assert info.value.exit_code == EXIT_USAGE and out.read_text() == "old"
    assert not list(tmp_path.glob(".tmp-*"))
    # and an OSError of that kind that reaches the command line anyway is a usage error, not a bug
    assert exit_code_of(OSError(err, os.strerror(err), "x")) == EXIT_USAGE


def test_sigterm_during_atomic_write_leaves_no_temporary(tmp_path):
    """SIGTERM during `simulate` left .tmp-*.npz behind."""
    out = tmp_path / "rec.npz"
    code = (
        "import time; from pathlib import Path; from smartposer.runtime_ref.files import atomic_write\n"
        "def write(tmp):\n    tmp.write_bytes(b'x'); print('writing', flush=True); time.sleep(60)\n"
        f"atomic_write(Path({str(out)!r}), write)\n"
    )
    proc = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    assert proc.stdout.readline().strip() == "writing"
    assert list(tmp_path.glob(".tmp-*.npz"))
    proc.terminate()
    _, err = proc.communicate(timeout=30)
    assert "terminated (SIGTERM)" in err
    assert not list(tmp_path.glob(".tmp-*")) and not out.exists()


def test_the_interrupted_line_says_what_was_written(tmp_path):
    from smartposer.cli import interrupted_line

    WRITTEN.clear()
    assert interrupted_line(KeyboardInterrupt()) == "interrupted; nothing was written"
    atomic_write(tmp_path / "first.txt", _text)
    line = interrupted_line(KeyboardInterrupt())
    assert "nothing was written" not in line and "first.txt" in line and "1 output(s)" in line
    WRITTEN.clear()


def test_files_written_inside_a_deleted_build_folder_are_not_said_to_be_kept(tmp_path):
    """Issue 43: an interrupted export said a file in its (deleted) temporary folder was kept."""
    from smartposer.cli import interrupted_line
    from smartposer.runtime_ref.files import atomic_dir

    WRITTEN.clear()

    def build(folder):
        atomic_write(folder / "weights.npz", _text)  # a part of the output, written inside the build folder
        raise KeyboardInterrupt("terminated (SIGTERM)")

    with pytest.raises(KeyboardInterrupt):
        atomic_dir(tmp_path / "exp", build)
    assert interrupted_line(KeyboardInterrupt("terminated (SIGTERM)")) == "terminated (SIGTERM); nothing was written"
    atomic_dir(tmp_path / "exp", lambda f: atomic_write(f / "weights.npz", _text))
    assert WRITTEN == [tmp_path / "exp"]  # the folder, not its part at a temporary path
    WRITTEN.clear()


def test_write_json_is_strict(tmp_path):
    with pytest.raises(InputError, match="NaN or infinity"):
        write_json(tmp_path / "e.json", {"x": float("inf")}, json_with_keys("x"), "summary")
    assert not (tmp_path / "e.json").exists()


# -- readers -------------------------------------------------------------------------------------------------
def _npz_with_header(path: Path, shape: tuple[int, ...]) -> Path:
    """An .npz whose one member's .npy header declares ``shape`` but holds 8 bytes: the zip directory says
    the member is tiny."""
    header = {"descr": "<f8", "fortran_order": False, "shape": shape}
    import io

    buf = io.BytesIO()
    np.lib.format.write_array_header_1_0(buf, header)
    with zipfile.ZipFile(path, "w") as zf:
        zf.writestr("phone_t.npy", buf.getvalue() + b"\0" * 8)
    return path


def test_npz_header_shape_is_checked_before_allocating(tmp_path):
    """A recording or bundle whose .npy header declares (10**12,) got past the memory check (MemoryError)."""
    path = _npz_with_header(tmp_path / "huge.npz", (10**12,))
    with pytest.raises(RecordingError, match=r"declares shape \(1000000000000,\)"):
        load_recording(path)
    with pytest.raises(BundleError, match="refused before loading"):
        SmartPoserRuntime.from_bundle(path)


def test_npz_reader_refuses_a_fifo(tmp_path):
    fifo = tmp_path / "rec.npz"
    os.mkfifo(fifo)
    with pytest.raises(RecordingError, match="not a regular file"):
        read_npz(fifo, RecordingError, "recording")


@pytest.fixture(scope="module")
def recording_data() -> dict:
    """A valid recording's arrays, made by hand (no simulator on the core install): 12 s at 25 Hz, still."""
    from smartposer.runtime_ref.recording import RECORDING_FORMAT, RECORDING_VERSION

    t = np.arange(300) / 25.0
    quat = np.tile([0.0, 0.0, 0.0, 1.0], (len(t), 1))
    return {
        "format": np.array(RECORDING_FORMAT),
        "format_version": np.array(RECORDING_VERSION),
        "arm_span_m": np.array(1.7),
        "phone_t": t,
        "phone_quat": quat,
        "phone_acc_g": np.zeros((len(t), 3)),
        "watch_t": t,
        "watch_quat": quat,
        "watch_acc_g": np.zeros((len(t), 3)),
        "uwb_t": t,
        "uwb_distance_m": np.full(len(t), 0.5),
        "calib_still": np.array([0.0, 3.0]),
        "calib_tpose": np.array([3.5, 6.0]),
    }


def test_the_hand_made_recording_loads(tmp_path, recording_data, npz_with_changes):
    assert len(load_recording(npz_with_changes(tmp_path / "ok.npz", recording_data)).phone_t) == 300


def test_unknown_family_code_is_reported(tmp_path, recording_data, npz_with_changes):
    """An unknown `family` code dropped the per-activity rows silently."""
    fam = np.ones(len(recording_data["phone_t"]), dtype=np.int64)
    fam[7] = 9
    path = npz_with_changes(tmp_path / "fam.npz", recording_data, family=fam)
    with pytest.raises(RecordingError, match="unknown code 9 at index 7"):
        load_recording(path)


@pytest.mark.parametrize("code", [3.99, np.nan, 1e300, -0.5])
def test_a_float_family_code_is_refused_not_truncated(tmp_path, recording_data, npz_with_changes, code):
    """Issue 43: a float `family` code was truncated (3.99 -> 3, idle) and scored under another activity."""
    fam = np.ones(len(recording_data["phone_t"]), dtype=np.float64)
    fam[11] = code
    path = npz_with_changes(tmp_path / "fam.npz", recording_data, family=fam)
    with pytest.raises(RecordingError, match="'family' holds .* at index 11; expected whole numbers"):
        load_recording(path)
    fam[11] = 3.0  # a whole number stored as a float is the code it says
    assert load_recording(npz_with_changes(tmp_path / "ok.npz", recording_data, family=fam)).family[11] == 3


def test_ground_truth_of_1e308_is_refused(tmp_path, recording_data, npz_with_changes):
    """Ground truth of 1e308 gave a page that never draws and an evaluation.json with NaN/Infinity."""
    gt = np.zeros((len(recording_data["phone_t"]), 3, 3))
    gt[3, 2, 0] = 1e308
    path = npz_with_changes(tmp_path / "gt.npz", recording_data, gt_joints_m=gt, gt_distance_m=np.full(len(gt), 0.5))
    with pytest.raises(RecordingError, match="'gt_joints_m' at index 3"):
        load_recording(path)


def test_evaluate_data_ignores_leftover_temporaries(tmp_path, recording_data, npz_with_changes, caplog):
    """A .tmp-*.npz left by a killed `simulate` broke `evaluate --data`."""
    pytest.importorskip("scipy")
    from smartposer.training.data import recording_files

    npz_with_changes(tmp_path / "a.npz", recording_data)
    (tmp_path / ".tmp-abc123.npz").write_bytes(b"half a zip")
    import logging

    logger = logging.getLogger("smartposer")  # the CLI's configure_output stops propagation: listen here
    logger.addHandler(caplog.handler)
    try:
        assert recording_files(tmp_path) == [tmp_path / "a.npz"]
    finally:
        logger.removeHandler(caplog.handler)
    assert ".tmp-abc123.npz" in caplog.text and "interrupted write" in caplog.text


# -- manifests -----------------------------------------------------------------------------------------------
def _rewrite(folder: Path, change) -> None:
    data = json.loads((folder / MANIFEST_FILENAME).read_text())
    change(data)
    (folder / MANIFEST_FILENAME).write_text(json.dumps(data))


def test_manifest_with_a_5000_digit_integer_is_a_manifest_error(tiny_export, cli):
    text = (tiny_export / MANIFEST_FILENAME).read_text()
    (tiny_export / MANIFEST_FILENAME).write_text(text[:-1] + ', "n": ' + "9" * 5000 + "}")
    with pytest.raises(ManifestError, match="not readable JSON"):
        Manifest.read(tiny_export)
    res = cli("verify", str(tiny_export))
    assert res.returncode == 3 and "Traceback" not in res.stderr and len(res.stderr.strip().splitlines()) == 1


def test_source_checkpoint_must_be_an_object(tiny_export):
    """`"source_checkpoint": "oops"` passed verify and made validate exit 70 after 19 s."""
    _rewrite(tiny_export, lambda d: d.update(source_checkpoint="oops"))
    with pytest.raises(ManifestError, match="'source_checkpoint' must be an object"):
        Manifest.read(tiny_export)


def test_layout_version_as_an_integer_says_what_is_expected(tiny_export):
    """It said "version 1, this toolkit uses 1"."""
    from smartposer.runtime_ref.layout import METADATA_PREFIX

    def change(d):
        d["metadata"][METADATA_PREFIX + "layout_version"] = 1

    _rewrite(tiny_export, change)
    with pytest.raises(ManifestError) as info:
        Manifest.read(tiny_export)
    assert "the int 1" in str(info.value) and "the text '1'" in str(info.value)


@pytest.mark.parametrize("kind", ["dir", "link"])
def test_verify_flags_a_report_name_that_is_a_folder_or_a_link(tiny_export, tmp_path, kind):
    """verify passed an export whose parity.json was a directory or parity.md a symlink."""
    if kind == "dir":
        (tiny_export / "parity.json").mkdir()
    else:
        (tiny_export / "parity.md").symlink_to(tmp_path / "elsewhere.md")
    problems = verify(tiny_export)
    assert any(
        p.file in ("parity.json", "parity.md") and "symbolic link or not a regular file" in p.problem for p in problems
    )


def test_verify_escapes_control_characters_it_prints(tiny_export, cli):
    (tiny_export / "evil\x1b]0;owned\x07.txt").write_text("x")
    res = cli("verify", str(tiny_export))
    assert res.returncode == 1
    assert "\x1b" not in res.stdout and "\x07" not in res.stdout and "evil\\x1b]0;owned\\x07.txt" in res.stdout


# -- the Python API ------------------------------------------------------------------------------------------
def test_chunk_minus_one_is_refused(runtime):
    frames = random_frames(np.random.default_rng(0), 200)
    with pytest.raises(InputError, match="chunk"):
        runtime.predict_recording(frames, chunk=-1)
    poser = StreamingPoser(runtime, 1.7)
    with pytest.raises(InputError, match="chunk"):
        poser.push_many(frames, chunk=-1)
    assert poser.frames_pushed == 0  # and the stream did not advance


@pytest.mark.parametrize("threads", [10**6, 0, -1, True, 2.0])
def test_from_export_threads_are_bounded_on_every_backend(tiny_export, threads):
    with pytest.raises(InputError, match="threads"):
        SmartPoserRuntime.from_export(tiny_export, threads=threads)


@pytest.mark.parametrize("stamp", ["1.5", True, b"1"])
def test_timestamps_must_be_numbers(runtime, stamp):
    poser = StreamingPoser(runtime, 1.7)
    frame = random_frames(np.random.default_rng(0), 1)[0]
    with pytest.raises(InputError, match="timestamp at frame 0"):
        poser.push(frame, stamp)
    with pytest.raises(InputError, match="timestamp at frame 0"):
        poser.push_many(frame[None], [stamp])
    assert poser.frames_pushed == 0


@pytest.mark.parametrize("dtype", ["bogus", "int32", object, "i4,"])
def test_from_bundle_dtype_is_an_input_error(dtype):
    with pytest.raises(InputError, match="dtype"):
        SmartPoserRuntime.from_bundle(dtype=dtype)


def test_four_threads_pushing_lose_no_frames(runtime):
    poser = StreamingPoser(runtime, 1.7)
    frames = random_frames(np.random.default_rng(3), 4 * 60)
    poses: list = []
    lock = threading.Lock()

    def pusher(part: np.ndarray) -> None:
        for f in part:
            out = poser.push(f)
            with lock:
                poses.append(out)

    threads = [threading.Thread(target=pusher, args=(frames[k::4],)) for k in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert poser.frames_pushed == len(frames)
    reported = sorted(p.frame_index for p in poses if p is not None)
    assert reported == list(range(len(frames) - poser.lag))  # every frame's pose exactly once


# -- fuzzed manifests ----------------------------------------------------------------------------------------
JSON_VALUES = st.recursive(
    st.none() | st.booleans() | st.integers(-(2**80), 2**80) | st.floats(allow_nan=False) | st.text(max_size=6),
    lambda inner: st.lists(inner, max_size=3) | st.dictionaries(st.text(max_size=6), inner, max_size=3),
    max_leaves=10,
)
MANIFEST_PATHS = [
    ("format",),
    ("format_version",),
    ("metadata",),
    ("weights",),
    ("weights", "file"),
    ("weights", "size_bytes"),
    ("artifacts",),
    ("artifacts", 0),
    ("artifacts", 0, "file"),
    ("artifacts", 0, "sha256"),
    ("companions",),
    ("source_checkpoint",),
    ("model_config",),
    ("identity",),
]


@settings(
    max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture]
)
@given(data=st.data())
def test_fuzzed_manifests_read_and_verify_or_raise_manifest_errors(make_tiny_export, tmp_path_factory, data):
    folder = tmp_path_factory.mktemp("fuzz")
    make_tiny_export(folder, DEFAULT_BUNDLE)
    manifest = json.loads((folder / MANIFEST_FILENAME).read_text())
    for _ in range(data.draw(st.integers(1, 3))):
        path = data.draw(st.sampled_from(MANIFEST_PATHS))
        node = manifest
        for key in path[:-1]:
            present = key in node if isinstance(node, dict) else isinstance(node, list) and key < len(node)
            node = node[key] if present else None
        if isinstance(node, dict) or (isinstance(node, list) and isinstance(path[-1], int) and path[-1] < len(node)):
            node[path[-1]] = data.draw(JSON_VALUES)
    text = json.dumps(manifest)
    if data.draw(st.booleans()):
        cut = data.draw(st.integers(0, len(text)))
        text = text[:cut] + data.draw(st.sampled_from(["", "9" * 5000, "[" * 100, "\x00", "\ud800", '"\x1b[2J"']))
    (folder / MANIFEST_FILENAME).write_text(text, encoding="utf-8", errors="surrogatepass")
    try:
        m = Manifest.read(folder)
    except ManifestError:
        return
    for problem in verify(folder, m):
        assert isinstance(problem.problem, str)
