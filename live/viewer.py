"""``smartposer view RECORDING``: one self-contained HTML page that plays a recording's predicted arm.

No network at run time: the data is embedded as JSON and the drawing is plain JavaScript on canvases
(nothing vendored). The page shows the predicted arm (solid) and, when the recording has ground truth, the
true arm (dashed) from the front, side and top of the body frame; a time slider and play/pause; the
per-frame joint errors; and the raw, corrected and true UWB distance over time with a cursor.

The page reports its own state in ``document.body.dataset`` (``status``, ``frames``, ``error``) so a
headless browser test can read it from the DOM; with ``#selftest`` in the URL it also moves the slider and
checks that the drawn wrist moves.
"""

from __future__ import annotations

import base64
import hashlib
import html
import json
import logging
import os
import re
from pathlib import Path

import numpy as np

from smartposer.runtime_ref import SmartPoserRuntime
from smartposer.runtime_ref.errors import RecordingError, UsageError
from smartposer.runtime_ref.files import atomic_write, check_replaceable, read_regular_bytes
from smartposer.runtime_ref.recording import load_recording
from smartposer.runtime_ref.recording_pipeline import process_recording

logger = logging.getLogger(__name__)

#: the most frames one page embeds (2 minutes at 25 Hz); a longer recording is cut, and the page and the
#: command say so
MAX_PAGE_FRAMES = 3000
#: how every page we write begins (``viewer_page`` recognises an earlier one by it, so only a page of ours is
#: ever replaced)
PAGE_HEAD = '<!doctype html>\n<html lang="en"><head><meta charset="utf-8">\n<meta http-equiv="Content-Security-Policy"'

_PAGE = r"""<!doctype html>
<html lang="en"><head><meta charset="utf-8">
<meta http-equiv="Content-Security-Policy" content="default-src 'none'; script-src '__SCRIPT_HASH__'; style-src 'unsafe-inline'; img-src data:">
<title>SmartPoser viewer: __TITLE__</title>
<style>
body{font:14px system-ui,sans-serif;margin:16px;background:#fafafa;color:#222}
.views{display:flex;gap:12px}.view{background:#fff;border:1px solid #ccc}
#dist{background:#fff;border:1px solid #ccc;margin-top:12px}
.row{margin:8px 0;display:flex;gap:12px;align-items:center}
#slider{width:600px}.legend span{margin-right:14px}
</style></head><body>
<h2>SmartPoser: __TITLE__</h2>
<p id="truncated" hidden></p>
<div class="legend"><span style="color:#1f77b4">&#9644; predicted arm</span><span style="color:#d62728">&#9476; true arm</span>
<span>shoulder-origin body frame; x forward, y left, z up; metres</span></div>
<div class="views"><canvas class="view" id="front" width="300" height="300"></canvas>
<canvas class="view" id="side" width="300" height="300"></canvas><canvas class="view" id="top" width="300" height="300"></canvas></div>
<div class="row"><button id="play">play</button><input id="slider" type="range" min="0" value="0">
<span id="time"></span></div>
<div class="row" id="err"></div>
<canvas id="dist" width="924" height="180"></canvas>
<script type="application/json" id="data">__DATA__</script>
<script>__SCRIPT__</script></body></html>
"""

_SCRIPT = r"""
"use strict";
window.onerror = function (msg, src, line) { document.body.dataset.error = msg + " (line " + line + ")"; };
const D = JSON.parse(document.getElementById("data").textContent);
const N = D.t.length;
if (D.truncated) {
  const note = document.getElementById("truncated");
  note.hidden = false;
  note.textContent = "showing the first " + N + " of " + D.frames_total + " frames";
}
const views = [["front", 1, 2, "y (left)", "z (up)", true], ["side", 0, 2, "x (forward)", "z (up)", false], ["top", 0, 1, "x (forward)", "y (left)", false]];
const slider = document.getElementById("slider");
slider.max = N - 1;
let frame = 0, playing = false, timer = null;
const scale = 200;  // pixels per metre
function project(p, a, b, mirror) { return [150 + (mirror ? -1 : 1) * p[a] * scale, 150 - p[b] * scale]; }
function arm(ctx, joints, a, b, mirror, colour, dashed) {
  ctx.strokeStyle = colour; ctx.fillStyle = colour; ctx.lineWidth = 4; ctx.setLineDash(dashed ? [6, 5] : []);
  ctx.beginPath();
  joints.forEach((j, k) => { const q = project(j, a, b, mirror); if (k === 0) ctx.moveTo(q[0], q[1]); else ctx.lineTo(q[0], q[1]); });
  ctx.stroke(); ctx.setLineDash([]);
  joints.forEach(j => { const q = project(j, a, b, mirror); ctx.beginPath(); ctx.arc(q[0], q[1], 5, 0, 7); ctx.fill(); });
}
function wristPixel(name) { const v = views.find(x => x[0] === name); return project(D.pred[frame][2], v[1], v[2], v[5]); }
function draw() {
  for (const [name, a, b, xl, yl, mirror] of views) {
    const c = document.getElementById(name), ctx = c.getContext("2d");
    ctx.clearRect(0, 0, c.width, c.height);
    ctx.strokeStyle = "#ddd"; ctx.lineWidth = 1; ctx.beginPath(); ctx.moveTo(0, 150); ctx.lineTo(300, 150); ctx.moveTo(150, 0); ctx.lineTo(150, 300); ctx.stroke();
    ctx.fillStyle = "#555"; ctx.fillText(name + ": " + xl + " / " + yl, 8, 16);
    if (D.truth) arm(ctx, D.truth[frame], a, b, mirror, "#d62728", true);
    arm(ctx, D.pred[frame], a, b, mirror, "#1f77b4", false);
  }
  document.getElementById("time").textContent = "t = " + (D.t[frame] - D.t[0]).toFixed(2) + " s, frame " + frame + " / " + (N - 1);
  let text = "";
  if (D.err) text = "error (cm): elbow " + D.err[frame][1].toFixed(1) + ", wrist " + D.err[frame][2].toFixed(1);
  document.getElementById("err").textContent = text;
  drawDistance();
  slider.value = frame;
  document.body.dataset.frame = frame;
}
function drawDistance() {
  const c = document.getElementById("dist"), ctx = c.getContext("2d"), W = c.width, H = c.height;
  ctx.clearRect(0, 0, W, H);
  const series = [["raw", "#999"], ["corrected", "#1f77b4"], ["true", "#d62728"]].filter(s => D.dist[s[0]]);
  const hi = Math.min(3.0, Math.max(...series.map(s => Math.max(...D.dist[s[0]])))) * 1.05;
  for (const [key, colour] of series) {
    ctx.strokeStyle = colour; ctx.lineWidth = key === "raw" ? 1 : 2; ctx.beginPath();
    D.dist[key].forEach((v, k) => { const x = k / (N - 1) * W, y = H - 18 - Math.min(v, hi) / hi * (H - 30); if (k === 0) ctx.moveTo(x, y); else ctx.lineTo(x, y); });
    ctx.stroke();
  }
  ctx.fillStyle = "#333"; ctx.fillText("UWB distance (m, 0 - " + hi.toFixed(2) + "): grey raw, blue corrected, red true", 8, H - 4);
  const x = frame / (N - 1) * W; ctx.strokeStyle = "#000"; ctx.beginPath(); ctx.moveTo(x, 0); ctx.lineTo(x, H - 16); ctx.stroke();
}
function step() { frame = (frame + 1) % N; draw(); }
document.getElementById("play").onclick = function () {
  playing = !playing; this.textContent = playing ? "pause" : "play";
  if (playing) timer = setInterval(step, 1000 / D.rate); else clearInterval(timer);
};
slider.oninput = function () { frame = +this.value; draw(); };
const start = /^#frame=(\d+)$/.exec(location.hash);
if (start) frame = Math.min(N - 1, +start[1]);
draw();
document.body.dataset.frames = N;
if (location.hash === "#selftest") {
  const before = wristPixel("front").concat(wristPixel("side"));
  document.getElementById("play").click();
  setTimeout(function () {
    const played = frame;
    document.getElementById("play").click();
    slider.value = Math.floor(N / 2); slider.dispatchEvent(new Event("input"));
    const after = wristPixel("front").concat(wristPixel("side"));
    const moved = Math.hypot(after[0] - before[0], after[1] - before[1], after[2] - before[2], after[3] - before[3]);
    document.body.dataset.played = played;
    document.body.dataset.sliderFrame = frame;
    document.body.dataset.wristMovedPx = moved.toFixed(1);
    document.body.dataset.status = (played > 0 && frame === Math.floor(N / 2) && moved > 1) ? "ok" : "fail";
  }, 400);
} else {
  document.body.dataset.status = "ok";
}
"""


def display_name(path: str | os.PathLike) -> str:
    """A file name as text for a page or a terminal: its bytes decoded as UTF-8 whatever the locale (under
    ``LC_ALL=C`` Python holds non-ASCII names as surrogate escapes, which no encoder writes)."""
    return os.fsencode(Path(path).name).decode("utf-8", errors="replace")


def page_data(recording: Path, runtime: SmartPoserRuntime, max_frames: int | None = None) -> dict:
    """The page's data: the first ``max_frames`` (default ``MAX_PAGE_FRAMES``) predicted frames (``truncated``
    says how many of how many when the recording is longer; a warning is logged). Values that are not finite
    (ground truth of 1e308 overflows the error) are refused: JSON has no NaN, and the page would never draw."""
    max_frames = MAX_PAGE_FRAMES if max_frames is None else max_frames
    rec = load_recording(recording)
    proc = process_recording(rec)
    # predict_recording gives a row per frame but the last `lag`, each from frames up to its own + lag: a cut
    # page predicts only the frames it shows (the same rows), not an hour of recording it then drops
    lag = runtime.config.lag
    total = len(proc.features) - lag
    frames = proc.features if total <= max_frames else proc.features[: max_frames + lag]
    joints, distance = runtime.predict_recording(frames)
    n = min(len(joints), max_frames)
    if total > n:
        logger.warning(
            "the page shows the first %d of %d frames (%.0f of %.0f s); it embeds at most %d",
            n,
            total,
            n / 25,
            total / 25,
            max_frames,
        )
    span = proc.arm_span_m
    data = {
        "title": display_name(recording),
        "frames_total": int(total),
        "truncated": total > n,
        "rate": 25,
        "arm_span": span,
        "t": proc.t[:n].round(3).tolist(),
        "pred": (joints[:n] * span).round(4).tolist(),
        "dist": {
            "raw": proc.raw_distance_m[:n].round(4).tolist(),
            "corrected": (distance[:n] * span).round(4).tolist(),
        },
        "truth": None,
        "err": None,
    }
    if proc.gt_joints_m is not None:
        data["truth"] = proc.gt_joints_m[:n].round(4).tolist()
        data["err"] = (np.linalg.norm(joints[:n] * span - proc.gt_joints_m[:n], axis=-1) * 100).round(2).tolist()
    if proc.gt_distance_m is not None:
        data["dist"]["true"] = proc.gt_distance_m[:n].round(4).tolist()
    for key in ("t", "pred", "truth", "err"):
        _finite(data[key], key, recording)
    for key, values in data["dist"].items():
        _finite(values, f"dist.{key}", recording)
    return data


def _finite(values: object, name: str, recording: Path) -> None:
    if values is None:
        return
    arr = np.asarray(values, dtype=float)
    if not np.isfinite(arr).all():
        idx = int(np.argwhere(~np.isfinite(arr))[0][0])
        raise RecordingError(
            f"{recording}: the page's {name!r} is not finite at frame {idx} (ground truth or "
            "values too large to draw?); nothing written"
        )


def render_page(data: dict) -> str:
    """The page for ``data``. Every string that reaches it is escaped: the title as HTML text, the data as JSON
    inside a ``<script type="application/json">`` (``<``, ``>``, ``&`` as ``\\u`` escapes, so no name can
    close the element), read with ``JSON.parse``. One pass over the template, so a file name holding a
    placeholder is text, not a placeholder. The Content-Security-Policy allows only the page's own script
    (by hash): no network access, no inline event handlers."""
    payload = json.dumps(data, allow_nan=False).replace("<", "\\u003c").replace(">", "\\u003e").replace("&", "\\u0026")
    digest = base64.b64encode(hashlib.sha256(_SCRIPT.encode()).digest()).decode()
    values = {
        "TITLE": html.escape(str(data["title"])),
        "DATA": payload,
        "SCRIPT": _SCRIPT,
        "SCRIPT_HASH": f"sha256-{digest}",
    }
    return re.sub(r"__(TITLE|DATA|SCRIPT|SCRIPT_HASH)__", lambda m: values[m.group(1)], _PAGE)


def viewer_page(path: Path) -> None:
    """Accepts a page this module wrote (by how it begins), refuses anything else: what ``view`` and ``demo``
    may replace."""
    head = read_regular_bytes(path, ValueError, "file", 1 << 30)[:4096]
    if not head.startswith(PAGE_HEAD.encode()) or b"<title>SmartPoser viewer: " not in head:
        raise ValueError("not a viewer page")


def check_page_out(out: Path, recording: Path | None = None) -> Path:
    """Before any work: ``out`` is not the recording, and is new or an earlier viewer page (by content)."""
    out = Path(out)
    if recording is not None and (
        out == Path(recording) or (out.exists() and Path(recording).exists() and os.path.samefile(out, recording))
    ):
        raise UsageError(f"--out {out}: is the recording itself; choose another page name")
    check_replaceable(out, True, viewer_page, "viewer page", UsageError)
    return out


def write_page(data: dict, out: Path) -> Path:
    """The page, as UTF-8 whatever the locale, through a temporary file; it replaces only a viewer page."""
    page = render_page(data)
    return atomic_write(
        out, lambda tmp: tmp.write_text(page, encoding="utf-8"), replaces=viewer_page, what="viewer page"
    )
