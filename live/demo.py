"""``smartposer demo``: the first run. A simulated session, the shipped model, the viewer page; one command.

Prints one line per stage (simulating, predicting, writing) and the page's path; opens it in a browser where
one is available (``--no-open`` to skip).
"""

from __future__ import annotations

import logging
import time
import webbrowser
from collections.abc import Callable
from pathlib import Path

from smartposer.runtime_ref import SmartPoserRuntime
from smartposer.runtime_ref.errors import UsageError
from smartposer.runtime_ref.files import check_replaceable
from smartposer.runtime_ref.recording import load_recording

from .viewer import check_page_out, page_data, write_page

logger = logging.getLogger(__name__)

DEMO_SESSION, DEMO_PAGE = "demo_session.npz", "demo.html"


def run_demo(
    out: Path = Path("smartposer-demo"),
    seconds: float = 30.0,
    open_browser: bool = True,
    seed: int = 0,
    log: Callable[[str], None] = logger.info,
) -> Path:
    """Simulate ``seconds`` of one wearer into ``out``, predict with the shipped default model, write the page."""
    from smartposer.training.simulator.procedural import simulate_session

    if not 15 <= seconds <= 600:
        raise UsageError(f"--seconds {seconds}: choose 15-600 (the first 8 s are calibration)")
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise UsageError(f"--out {out}: exists and is not a folder")
    # an earlier demo's files are replaced; a file of those names that is not one (by content) is refused
    check_replaceable(out / DEMO_SESSION, True, load_recording, "recording", UsageError)
    check_page_out(out / DEMO_PAGE)
    t0 = time.perf_counter()
    log(f"[1/3] simulating {seconds:.0f} s of a wearer (procedural simulation; seed {seed})")
    rec = simulate_session(seed, seconds).save(out / DEMO_SESSION)
    log("[2/3] predicting every frame with the shipped default model (runtime_ref, numpy)")
    data = page_data(rec, SmartPoserRuntime.from_bundle())
    page = write_page(data, out / DEMO_PAGE)
    log(f"[3/3] wrote {page} ({len(data['t'])} frames) in {time.perf_counter() - t0:.1f} s")
    if open_browser:
        try:
            opened = webbrowser.open(page.resolve().as_uri())
        except webbrowser.Error:
            opened = False
        log("opened it in your browser" if opened else "open it in a browser (no network needed)")
    return page
