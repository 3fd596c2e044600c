"""Real IMU recordings against the simulator's: acceleration magnitude distributions, spectra and the
still noise floor, as a table (text and JSON) and a plot.

Why: every training recording comes out of ``sensors.sensor_streams``; if its noise is far from a real
sensor's (too much white noise at rest, too little high-frequency energy on a wrist), the model learns to
rely on what a real phone and watch never show. Two real recordings that ship inside PyPI packages are read
at run time from the installed package (never copied into this repository):

* **wrist** -- seglearn 1.2.5's ``watch_dataset.npy`` (``seglearn.datasets.load_watch``): a smartwatch's
  6-axis IMU while 10 subjects did sets of 20 shoulder exercises (Burns et al. 2018, arXiv:1802.01489);
  140 recordings, 50 Hz (seglearn's docstring), left and right arms, no pose. Columns ``ax, ay, az`` are
  the raw accelerometer in **g including gravity** (the median magnitude over all 244,000 samples is
  1.07 g, not 9.8), device frame; ``wx, wy, wz`` the gyroscope, rad/s (median 2 rad/s while exercising).
  The file is a pickled dict, so it is read only through seglearn's own loader: unpickling runs code, and
  this one is trusted exactly as far as the installed seglearn wheel is. No user-given pickle is read.
* **thigh** -- scikit-kinematics 0.10.4's test recording ``walking_xsens_upperLeg.txt`` (installed as
  ``tests/data/`` next to ``skinematics``): an Xsens MTw on the upper leg while walking, 120 Hz (its
  header), 29 s, the first 2.5 s standing. ``Acc_X..Z`` in **m/s^2 including gravity** (median magnitude
  10.0 m/s^2; the standing start reads 9.84), ``Gyr_X..Z`` rad/s, sensor frame. Read here with NumPy
  from the tab-separated text (the format of Xsens MT Manager's export), so a team can pass its own.

Like with like: the real streams are raw accelerometers (gravity included); Core Motion's user
acceleration, which the simulator produces, excludes it. We add gravity back to the simulated stream using
the simulated attitude (``raw = user + R^T z``, z up in the reference frame; ``sensors.py``'s user
acceleration is the physical acceleration ``R^T a / g``, so that sum is the specific force a real
accelerometer measures). That is exact for our side -- the reported attitude is the one Core Motion would
have removed gravity with -- whereas removing gravity from the real data with a low-pass estimate would
smear the slow arm and thigh rotations (0.2-1 Hz pendulum swings, the 0.9 Hz stride) into "gravity" and
bias exactly the low bands we compare. Magnitudes are frame-free, so device axes need not match.

Everything is compared at ``RATE_HZ`` (25 Hz, the model's rate): the real streams are decimated with an
anti-aliasing polyphase filter (``scipy.signal.resample_poly``), the simulated ones (25 Hz with jitter)
taken by nearest sample onto a uniform grid. Measures per stream:

* magnitude percentiles 5/25/50/75/95/99 (g) over moving frames (real: not still; simulated: after the
  calibration phases), and a histogram;
* Welch power spectra of the magnitude (mean removed) per contiguous run, and their RMS in bands
  (``BANDS_HZ``), mg;
* the still noise floor: per-axis standard deviation in 1 s still windows (real: gyroscope below
  ``STILL_GYRO_RAD_S`` for the whole second; simulated: the table phase, user acceleration as reported,
  where the true value is zero), median over windows, mg. The watch set has no still second at all
  (its smallest gyroscope magnitude is 0.05 rad/s but never for a second), so only the thigh says it.

Label every figure: "real sensors" (seglearn, scikit-kinematics) and "procedural simulation" (ours).
"""

from __future__ import annotations

import os
from dataclasses import asdict, dataclass, field
from fractions import Fraction
from pathlib import Path

import numpy as np
from scipy import signal
from scipy.spatial.transform import Rotation

from smartposer.runtime_ref.errors import RecordingError
from smartposer.runtime_ref.files import check_fixed_output, json_with_keys, matplotlib_png, write_json, write_plot
from smartposer.runtime_ref.layout import GRAVITY_M_S2, RATE_HZ
from smartposer.runtime_ref.recording import Recording
from smartposer.training.simulator.phases import FS
from smartposer.training.simulator.procedural import procedural_motion
from smartposer.training.simulator.sensors import sensor_streams
from smartposer.training.simulator.trajectories import device_trajectories
from smartposer.training.simulator.wearer import Wearer

SOURCE_REAL = "real sensors"
SOURCE_SIM = "procedural simulation"
PERCENTILES = (5, 25, 50, 75, 95, 99)
BANDS_HZ = ((0.0, 1.0), (1.0, 3.0), (3.0, 6.0), (6.0, 12.0))
HIST_EDGES_G = np.arange(0.0, 3.01, 0.05)
STILL_GYRO_RAD_S = 0.1  # a second whose gyroscope magnitude stays below this is "still"
WELCH_SEGMENT_S = 5.12  # 128 samples at 25 Hz: 0.2 Hz resolution, enough for the 0-1 Hz band
WATCH_RATE_HZ = 50.0  # seglearn's docstring for load_watch
MAX_XSENS_BYTES = 50_000_000  # an Xsens text export of a few minutes is a few MB
THIGH_FILE = "walking_xsens_upperLeg.txt"
SIM_SEEDS = (900, 901, 902)  # wearers of the comparison (not the training seeds, though any would do)


@dataclass
class ImuSet:
    """Raw accelerometer streams of one placement: specific force in g, gravity included, device frame.

    ``use`` marks the frames the distribution and spectra are taken over, ``still`` the ones the noise
    floor is; ``noise_g`` is what the noise floor is measured on (real: the raw stream, whose gravity is
    constant when still; simulated: the user acceleration, zero when still but for noise and bias)."""

    placement: str  # "wrist" or "thigh"
    source: str  # SOURCE_REAL or SOURCE_SIM
    origin: str  # which data set or simulation, for the figure and the table
    rate_hz: float
    acc_g: list[np.ndarray]
    use: list[np.ndarray]
    still: list[np.ndarray]
    noise_g: list[np.ndarray] = field(default_factory=list)
    subset: str = "all"  # "walking" for the simulated phone's walking frames

    @property
    def seconds(self) -> float:
        return float(sum(len(a) for a in self.acc_g) / self.rate_hz)


def _check_units(acc: np.ndarray, what: str) -> float:
    """The factor to g from the median magnitude: ~1 means g, ~9.8 m/s^2; anything else is refused."""
    med = float(np.median(np.linalg.norm(acc, axis=1)))
    if 0.7 < med < 1.4:
        return 1.0
    if 0.7 * GRAVITY_M_S2 < med < 1.4 * GRAVITY_M_S2:
        return 1.0 / GRAVITY_M_S2
    raise RecordingError(f"{what}: median acceleration magnitude {med:.3g} is neither ~1 (g) nor ~9.8 (m/s^2)")


def _still_mask(gyro: np.ndarray, rate_hz: float) -> np.ndarray:
    """Frames in whole seconds (sliding by half) whose gyroscope magnitude stays below ``STILL_GYRO_RAD_S``."""
    n = max(int(round(rate_hz)), 1)
    quiet = np.linalg.norm(gyro, axis=1) < STILL_GYRO_RAD_S
    mask = np.zeros(len(gyro), bool)
    for i in range(0, len(gyro) - n + 1, max(n // 2, 1)):
        if quiet[i : i + n].all():
            mask[i : i + n] = True
    return mask


def _decimate(x: np.ndarray, rate_hz: float, target_hz: float) -> np.ndarray:
    """Polyphase resampling with its anti-aliasing filter; half a second at each end (filter edge) dropped."""
    ratio = Fraction(target_hz / rate_hz).limit_denominator(1000)
    y = signal.resample_poly(x, ratio.numerator, ratio.denominator, axis=0)
    trim = int(round(0.5 * target_hz))
    return y[trim : len(y) - trim] if len(y) > 4 * trim else y


def _real_set(
    placement: str, origin: str, rate_hz: float, streams: list[tuple[np.ndarray, np.ndarray]], target_hz: float
) -> ImuSet:
    acc, use, still = [], [], []
    for a, w in streams:
        a25, w25 = _decimate(a, rate_hz, target_hz), _decimate(w, rate_hz, target_hz)
        s = _still_mask(w25, target_hz)
        acc.append(a25)
        still.append(s)
        use.append(~s)
    return ImuSet(placement, SOURCE_REAL, origin, target_hz, acc, use, still, noise_g=list(acc))


def load_watch(limit: int | None = None, target_hz: float = RATE_HZ) -> ImuSet:
    """seglearn's smartwatch recordings (module docstring), resampled from 50 Hz to ``target_hz``.

    ``limit``: only the first recordings (tests). Read through ``seglearn.datasets.load_watch``, which
    unpickles the file inside the installed wheel (trusted as the wheel's code is)."""
    from seglearn.datasets import load_watch as _seglearn_watch

    data = _seglearn_watch()
    X = list(data["X"])[:limit]
    if not X or any(np.ndim(x) != 2 or np.shape(x)[1] != 6 for x in X):
        raise RecordingError("seglearn watch data: expected recordings of shape (N, 6) (ax, ay, az, wx, wy, wz)")
    X = [np.asarray(x, float) for x in X]
    scale = _check_units(np.concatenate([x[:, :3] for x in X]), "seglearn watch data")
    streams = [(x[:, :3] * scale, x[:, 3:]) for x in X]
    origin = f"seglearn {_version('seglearn')} watch_dataset: {len(X)} recordings, 50 Hz, shoulder exercises"
    return _real_set("wrist", origin, WATCH_RATE_HZ, streams, target_hz)


def _version(dist: str) -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version(dist)
    except PackageNotFoundError:
        return "?"


def thigh_file() -> Path:
    """Where scikit-kinematics' wheel installed its thigh recording (its ``tests/data``, beside the package)."""
    from importlib.metadata import PackageNotFoundError, distribution

    try:
        dist = distribution("scikit-kinematics")
    except PackageNotFoundError as exc:
        raise ModuleNotFoundError("scikit-kinematics is not installed", name="skinematics") from exc
    for f in dist.files or []:
        if f.name == THIGH_FILE:
            return Path(str(dist.locate_file(f)))
    raise RecordingError(f"scikit-kinematics {dist.version} has no {THIGH_FILE} (0.10.4 ships it in tests/data)")


def read_xsens_text(path: str | os.PathLike) -> tuple[float, np.ndarray, np.ndarray]:
    """An Xsens MT Manager text export: ``// Sample rate: 120.0Hz`` among its ``//`` header lines, a
    tab-separated header row naming ``Acc_X..Z`` and ``Gyr_X..Z``, then rows. Returns the rate (Hz), the
    accelerometer (N, 3) in g (from m/s^2 or g, by ``_check_units``) and the gyroscope (N, 3), rad/s."""
    p = Path(path)
    if p.is_symlink():  # as for recordings: we read regular files only, never where a link points
        raise RecordingError(f"{p}: a symbolic link; pass the file itself")
    if not p.is_file():
        raise RecordingError(f"{p}: no such file" if not p.exists() else f"{p}: not a regular file")
    if p.stat().st_size > MAX_XSENS_BYTES:
        raise RecordingError(
            f"{p}: {p.stat().st_size} bytes, more than an Xsens text export of this kind ({MAX_XSENS_BYTES})"
        )
    try:
        lines = p.read_text(encoding="utf-8", errors="strict").splitlines()
    except (UnicodeDecodeError, OSError) as exc:
        raise RecordingError(f"{p}: not an Xsens text export ({type(exc).__name__})") from None
    rate, k = None, 0
    while k < len(lines) and lines[k].startswith("//"):
        if "sample rate" in lines[k].lower():
            try:
                rate = float(lines[k].split(":", 1)[1].strip().lower().removesuffix("hz"))
            except ValueError:
                raise RecordingError(f"{p}: unreadable sample rate line {lines[k]!r}") from None
        k += 1
    if rate is None or not 1.0 <= rate <= 2000.0:
        raise RecordingError(f"{p}: no '// Sample rate: ...Hz' header line with a rate in 1-2000 Hz")
    if k >= len(lines):
        raise RecordingError(f"{p}: no column header row after the '//' lines")
    names = lines[k].split("\t")
    want = ["Acc_X", "Acc_Y", "Acc_Z", "Gyr_X", "Gyr_Y", "Gyr_Z"]
    if any(w not in names for w in want):
        raise RecordingError(f"{p}: header row lacks {[w for w in want if w not in names]}")
    cols = [names.index(w) for w in want]
    try:
        rows = np.array([[float(r.split("\t")[c]) for c in cols] for r in lines[k + 1 :] if r.strip()])
    except (ValueError, IndexError):
        raise RecordingError(f"{p}: a data row is short or not numeric") from None
    if len(rows) < 4 * rate or not np.isfinite(rows).all():
        raise RecordingError(f"{p}: {len(rows)} rows; need at least 4 s of finite samples")
    return rate, rows[:, :3] * _check_units(rows[:, :3], str(p)), rows[:, 3:]


def load_thigh(path: str | os.PathLike | None = None, target_hz: float = RATE_HZ) -> ImuSet:
    """The thigh-worn Xsens walk (module docstring), or a team's own Xsens text export at ``path``."""
    p = thigh_file() if path is None else Path(path)
    rate, acc, gyro = read_xsens_text(p)
    origin = (
        f"scikit-kinematics {_version('scikit-kinematics')} {THIGH_FILE}: Xsens, {rate:g} Hz, walking"
        if path is None
        else f"{p.name}: Xsens, {rate:g} Hz"
    )
    return _real_set("thigh", origin, rate, [(acc, gyro)], target_hz)


def _simulate(seed: int, duration_s: float, extended: bool) -> tuple[Recording, np.ndarray]:
    """``simulator.simulate_session(seed, ...)``, stage by stage, to keep the walking mask (pelvis
    speed above 0.5 m/s) at each phone sample; the recording is the same (tests check)."""
    rng = np.random.default_rng(seed)
    wearer = Wearer.random(rng)
    motion, family = procedural_motion(rng, duration_s, wearer, extended)
    rec = sensor_streams(device_trajectories(motion, wearer), rng, family, f"sim-{seed}")
    pelvis = motion.joints["pelvis"]
    speed = np.linalg.norm(np.gradient(pelvis[:, :2], 1 / FS, axis=0), axis=1)
    idx = np.clip(np.round(rec.phone_t * FS).astype(int), 0, len(speed) - 1)
    return rec, speed[idx] > 0.5


def raw_acceleration_g(
    t: np.ndarray, quat: np.ndarray, user_g: np.ndarray, target_hz: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A Core Motion stream as a raw accelerometer would read it: user acceleration plus gravity from the
    attitude (the reference frame's z is up, so gravity's reaction in the device frame is ``R^T z``), on a
    uniform ``target_hz`` grid (nearest sample). Returns the grid, the raw (N, 3) and the user acceleration (N, 3),
    g."""
    up = Rotation.from_quat(quat).as_matrix()[:, 2, :]  # row 2 of R (device -> reference) = R^T z
    grid = np.arange(t[0], t[-1], 1.0 / target_hz)
    # nearest sample, not linear interpolation: the streams are at 25 Hz with ms jitter already, and
    # interpolating between two samples would average their noise (down to 0.7x) and bias the floor
    k = np.clip(np.searchsorted(t, grid), 1, len(t) - 1)
    k -= (grid - t[k - 1]) < (t[k] - grid)
    return grid, (user_g + up)[k], user_g[k]


def simulated_sets(
    seeds: tuple[int, ...] | list[int] = SIM_SEEDS,
    duration_s: float = 120.0,
    extended: bool = False,
    target_hz: float = RATE_HZ,
) -> tuple[ImuSet, ImuSet, ImuSet]:
    """Our simulator's watch (wrist) and pocket phone (thigh) as raw accelerometers, and the phone's
    walking frames alone (the like-for-like of the real thigh walk). ``use`` is everything after the
    calibration phases; ``still`` the table phase (``calib_still``)."""
    out: dict[str, ImuSet] = {}
    label = f"simulate_session, {len(seeds)} wearers x {duration_s:g} s{', extended' if extended else ''}"
    for key in ("wrist", "thigh", "thigh-walking"):
        out[key] = ImuSet(
            key.split("-")[0],
            SOURCE_SIM,
            label + (", walking frames" if key == "thigh-walking" else ""),
            target_hz,
            [],
            [],
            [],
            [],
            subset="walking" if key == "thigh-walking" else "all",
        )
    for seed in seeds:
        rec, walking = _simulate(int(seed), duration_s, extended)
        motion_start = float(rec.calib_tpose[1]) + 1.0
        s0, s1 = float(rec.calib_still[0]), float(rec.calib_still[1])
        for key, t, q, a in (
            ("wrist", rec.watch_t, rec.watch_quat, rec.watch_acc_g),
            ("thigh", rec.phone_t, rec.phone_quat, rec.phone_acc_g),
        ):
            grid, raw, user = raw_acceleration_g(t, q, a, target_hz)
            moving, still = grid >= motion_start, (grid >= s0) & (grid <= s1)
            for k in (key, "thigh-walking") if key == "thigh" else (key,):
                s = out[k]
                s.acc_g.append(raw)
                s.noise_g.append(user)
                s.still.append(still)
                s.use.append(
                    moving if k != "thigh-walking" else moving & (np.interp(grid, t, walking.astype(float)) > 0.5)
                )
    return out["wrist"], out["thigh"], out["thigh-walking"]


def _runs(mask: np.ndarray, min_len: int) -> list[slice]:
    """Contiguous True runs of ``mask`` at least ``min_len`` long."""
    d = np.diff(np.concatenate([[0], mask.astype(np.int8), [0]]))
    starts, ends = np.flatnonzero(d == 1), np.flatnonzero(d == -1)
    return [slice(int(a), int(b)) for a, b in zip(starts, ends) if b - a >= min_len]


@dataclass
class SensorFigures:
    """One stream's measured figures (units in the names)."""

    placement: str
    source: str
    origin: str
    seconds_used: float
    percentiles_g: dict[str, float]
    band_rms_mg: dict[str, float]
    noise_floor_mg: float | None  # per-axis std in 1 s still windows, median; None without still seconds
    still_s: float
    subset: str = "all"
    hist_edges_g: list[float] = field(repr=False, default_factory=list)
    hist_fraction: list[float] = field(repr=False, default_factory=list)
    psd_f_hz: list[float] = field(repr=False, default_factory=list)
    psd_g2_hz: list[float] = field(repr=False, default_factory=list)


def measure(s: ImuSet) -> SensorFigures:
    """Distribution, spectrum and still noise floor of one ``ImuSet`` (module docstring)."""
    mags = [np.linalg.norm(a, axis=1) for a in s.acc_g]
    used = np.concatenate([m[u] for m, u in zip(mags, s.use)]) if mags else np.zeros(0)
    if len(used) < s.rate_hz:
        raise RecordingError(f"{s.placement} ({s.source}): {len(used)} usable frames; need at least a second")
    pct = {f"p{p}": float(v) for p, v in zip(PERCENTILES, np.percentile(used, PERCENTILES))}
    hist = np.histogram(np.clip(used, HIST_EDGES_G[0], HIST_EDGES_G[-1]), HIST_EDGES_G)[0] / len(used)
    nper = int(round(WELCH_SEGMENT_S * s.rate_hz))
    psd_sum, weight, f = None, 0, None
    for m, u in zip(mags, s.use):
        for r in _runs(u, nper):
            f, p = signal.welch(m[r], fs=s.rate_hz, nperseg=nper, detrend="constant")
            n = r.stop - r.start
            psd_sum = p * n if psd_sum is None else psd_sum + p * n
            weight += n
    if psd_sum is None:  # every run shorter than a Welch segment: one periodogram of the longest
        m, u = max(((m, u) for m, u in zip(mags, s.use)), key=lambda mu: mu[1].sum())
        f, psd_sum = signal.welch(m[u], fs=s.rate_hz, nperseg=min(nper, int(u.sum())), detrend="constant")
        weight = 1
    assert f is not None  # set by welch on either path
    psd = psd_sum / weight
    df = f[1] - f[0]
    bands = {}
    for lo, hi in BANDS_HZ:
        k = (f > lo) & (f <= min(hi, s.rate_hz / 2))  # f > 0: the mean (DC) is removed
        bands[f"{lo:g}-{hi:g} Hz"] = float(np.sqrt(psd[k].sum() * df) * 1000)
    win = int(round(s.rate_hz))
    stds = []
    for x, st in zip(s.noise_g or s.acc_g, s.still):
        for r in _runs(st, win):
            for i in range(r.start, r.stop - win + 1, win):
                stds.append(float(x[i : i + win].std(axis=0).mean()))
    return SensorFigures(
        placement=s.placement,
        source=s.source,
        origin=s.origin,
        seconds_used=len(used) / s.rate_hz,
        percentiles_g=pct,
        band_rms_mg=bands,
        noise_floor_mg=float(np.median(stds) * 1000) if stds else None,
        still_s=len(stds),
        subset=s.subset,
        hist_edges_g=HIST_EDGES_G.tolist(),
        hist_fraction=hist.tolist(),
        psd_f_hz=f.tolist(),
        psd_g2_hz=psd.tolist(),
    )


@dataclass
class SensorCheck:
    """The comparison: one ``SensorFigures`` per stream, paired real vs simulated by placement."""

    rows: list[SensorFigures]
    rate_hz: float

    def table(self) -> str:
        head = (
            ["placement", "source", "s"] + list(self.rows[0].percentiles_g) + list(self.rows[0].band_rms_mg) + ["floor"]
        )
        lines = [
            f"acceleration magnitude (raw, gravity included) at {self.rate_hz:g} Hz: percentiles in g; "
            "band RMS of the magnitude spectrum and still noise floor (per-axis std) in mg",
            "  ".join(f"{h:>9}" for h in head),
        ]
        for r in self.rows:
            name = "real" if r.source == SOURCE_REAL else "sim"
            if r.subset != "all":
                name += f"-{r.subset[:4]}"
            cells = [f"{r.placement:>9}", f"{name:>9}", f"{r.seconds_used:9.0f}"]
            cells += [f"{v:9.3f}" for v in r.percentiles_g.values()] + [f"{v:9.1f}" for v in r.band_rms_mg.values()]
            cells.append(f"{r.noise_floor_mg:9.1f}" if r.noise_floor_mg is not None else f"{'-':>9}")
            lines.append("  ".join(cells))
        lines.append("sources: " + "; ".join(sorted({f"{r.source}: {r.origin}" for r in self.rows})))
        return "\n".join(lines)

    def to_json(self) -> dict:
        return {
            "rate_hz": self.rate_hz,
            "bands_hz": [list(b) for b in BANDS_HZ],
            "percentiles": list(PERCENTILES),
            "rows": [asdict(r) for r in self.rows],
        }


def compare(real: list[ImuSet], simulated: list[ImuSet]) -> SensorCheck:
    """Measure every set (same rate required); rows real first, then simulated, each by placement."""
    sets = real + simulated
    rates = {s.rate_hz for s in sets}
    if len(rates) != 1:
        raise ValueError(f"sets at different rates {sorted(rates)}: resample them to one first")
    return SensorCheck([measure(s) for s in sets], rates.pop())


def plot_sensor_check(check: SensorCheck, path: str | os.PathLike) -> Path:
    """Per placement: the magnitude histogram and the magnitude power spectrum, real vs simulated, each
    curve labelled by its source ("real sensors", "procedural simulation")."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    placements = list(dict.fromkeys(r.placement for r in check.rows))
    fig, axes = plt.subplots(len(placements), 2, figsize=(15, 3.6 * len(placements)), squeeze=False)
    styles = {SOURCE_REAL: {"color": "k", "lw": 1.8}, SOURCE_SIM: {"color": "tab:orange", "lw": 1.4}}
    for row, place in zip(axes, placements):
        for r in (r for r in check.rows if r.placement == place):
            label = f"{r.source}\n  {r.origin}"
            st = dict(styles[r.source])
            if r.subset != "all":
                st.update(color="tab:blue", ls="--")
            edges, frac = np.asarray(r.hist_edges_g), np.asarray(r.hist_fraction)
            row[0].step(edges[:-1], frac * 100, where="post", label=label, **st)
            row[1].semilogy(r.psd_f_hz[1:], r.psd_g2_hz[1:], label=label, **st)
        row[0].set_xlabel(f"{place}: |acceleration| incl. gravity (g)")
        row[0].set_ylabel("% of frames")
        row[1].set_xlabel("frequency (Hz)")
        row[1].set_ylabel(f"{place}: PSD of |acceleration| (g$^2$/Hz)")
        for lo, _ in BANDS_HZ[1:]:
            row[1].axvline(lo, color="0.8", lw=0.8, zorder=0)
        row[1].legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.02, 1.0), frameon=False)
    fig.suptitle(f"real sensors vs procedural simulation: acceleration magnitude at {check.rate_hz:g} Hz")
    fig.tight_layout()
    out = Path(path)
    try:
        write_plot(fig, out, dpi=100)
    finally:
        plt.close(fig)
    return out


SENSOR_CHECK_PNG, SENSOR_CHECK_JSON = "sensor_check.png", "sensor_check.json"
#: an earlier ``sensor_check.json``, by its fields: the only file of that name check-sensors replaces
SENSOR_CHECK_RECOGNISER = json_with_keys("rate_hz", "bands_hz", "rows")


@dataclass
class SensorCheckRun:
    check: SensorCheck
    plot: Path
    json_path: Path


def run_sensor_check(
    out: str | os.PathLike,
    seeds: tuple[int, ...] | list[int] = SIM_SEEDS,
    duration_s: float = 120.0,
    extended: bool = False,
    thigh_path: str | os.PathLike | None = None,
    watch_limit: int | None = None,
) -> SensorCheckRun:
    """The CLI's ``check-sensors``: load both real sets, simulate ``seeds``, compare, write
    ``sensor_check.png`` and ``sensor_check.json`` into ``out``."""
    folder = Path(out)
    # first: a link or someone else's file at either name is refused before anything is loaded or simulated
    check_fixed_output(folder / SENSOR_CHECK_PNG, matplotlib_png, "plot")
    check_fixed_output(folder / SENSOR_CHECK_JSON, SENSOR_CHECK_RECOGNISER, "sensor check table")
    thigh = load_thigh(thigh_path)  # a bad --thigh file fails before any simulation
    wrist = load_watch(watch_limit)
    sim_wrist, sim_thigh, sim_walk = simulated_sets(seeds, duration_s, extended)
    check = compare([wrist, thigh], [sim_wrist, sim_thigh, sim_walk])
    plot = plot_sensor_check(check, folder / SENSOR_CHECK_PNG)
    json_path = write_json(
        folder / SENSOR_CHECK_JSON, check.to_json(), SENSOR_CHECK_RECOGNISER, "sensor check table", indent=1
    )
    return SensorCheckRun(check, plot, json_path)


__all__ = [
    "BANDS_HZ",
    "PERCENTILES",
    "SOURCE_REAL",
    "SOURCE_SIM",
    "ImuSet",
    "SensorCheck",
    "SensorFigures",
    "compare",
    "load_thigh",
    "load_watch",
    "measure",
    "plot_sensor_check",
    "raw_acceleration_g",
    "read_xsens_text",
    "run_sensor_check",
    "simulated_sets",
    "thigh_file",
]
