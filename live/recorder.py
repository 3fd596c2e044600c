"""``smartposer serve --record DIR``: every accepted sample of each session, as it arrived, to a new session
log in DIR (``runtime_ref.session_log``: the wire message plus the receiver's arrival time).

The receiver knows nothing of files: it calls ``accepted`` where a session takes a sample and ``ended`` where
a session ends. A session's log is opened at its first sample and closed (its end line written) when it
ends. "Accepted" means the receiver took the line as a well-formed sample of an authenticated session; the
session's own value checks (a quaternion's norm, an acceleration's range) are the log reader's too, so a
sample the live session dropped is dropped again on import. Logging never stops a session: a log that
cannot be written is closed and its remaining samples counted in ``failed``.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Hashable
from pathlib import Path

from smartposer.runtime_ref.files import WRITTEN
from smartposer.runtime_ref.session_log import MAX_LOG_BYTES, SessionLogWriter, sample_line, session_header

log = logging.getLogger(__name__)


class SessionRecorder:
    """Session logs in ``folder`` (made if missing), one per session, each at most ``max_bytes``."""

    def __init__(self, folder: Path, max_bytes: int = MAX_LOG_BYTES, recorder: str = "smartposer serve") -> None:
        self.folder = Path(folder)
        self.folder.mkdir(parents=True, exist_ok=True)  # a folder that cannot be made fails at start, not at a sample
        self.max_bytes = max_bytes
        self.recorder = recorder
        self.written: list[Path] = []
        self.failed = 0
        self._open: dict[Hashable, SessionLogWriter | None] = {}
        self._t0: dict[Hashable, float] = {}
        self._lock = threading.Lock()
        self._stopped = False

    def accepted(
        self, key: Hashable, arm_span: float, msg, upper_arm: float | None = None, forearm: float | None = None
    ) -> None:
        """A sample (``live.wire.Sample``) the session ``key`` accepted; its log is opened at the first, with
        the hello's arm span and measured bone lengths (``upper_arm``, ``forearm``, when it gave them) in its
        header, so an import decodes on the same bones as the live session."""
        rx = time.monotonic()
        with self._lock:
            if self._stopped:
                return
            if key not in self._open:
                try:
                    self.folder.mkdir(parents=True, exist_ok=True)
                    writer = SessionLogWriter(
                        self.folder,
                        session_header(arm_span, recorder=self.recorder, upper_arm=upper_arm, forearm=forearm),
                        self.max_bytes,
                    )
                except (OSError, ValueError) as exc:
                    log.warning("recording: cannot start a session log in %s: %s", self.folder, exc)
                    writer = None
                self._open[key], self._t0[key] = writer, rx
                if writer is not None:
                    self.written.append(writer.path)
                    log.info("recording to %s", writer.path)
            writer = self._open[key]
            if writer is None:
                self.failed += 1
                return
            try:
                over = writer.over_limit
                writer.write(sample_line(msg.kind, msg.t, msg.q, msg.a, msg.d, msg.phase, rx - self._t0[key]))
                if writer.over_limit == 1 and over == 0:
                    log.warning(
                        "recording: %s reached its size limit (%d bytes); later samples are not recorded",
                        writer.path,
                        writer.max_bytes,
                    )
            except (OSError, ValueError) as exc:
                log.warning(
                    "recording: %s cannot be written (%s); the rest of the session is not recorded", writer.path, exc
                )
                self._close(key)
                self._open[key] = None
                self.failed += 1

    def _close(self, key: Hashable) -> None:
        writer = self._open.get(key)
        if writer is not None:
            try:
                writer.close()
            except OSError as exc:
                log.warning("recording: %s could not be closed: %s", writer.path, exc)
            # a kept output: an interrupted serve's last line names it (``files.WRITTEN``), not "nothing written"
            WRITTEN.append(writer.path)

    def ended(self, key: Hashable) -> None:
        """The session ``key`` ended: its log gets its end line and is closed."""
        with self._lock:
            self._close(key)
            self._open.pop(key, None)
            self._t0.pop(key, None)

    def close(self) -> None:
        """Close every open log (the receiver is stopping)."""
        with self._lock:
            self._stopped = True
            for key in list(self._open):
                self._close(key)
            self._open.clear()
