"""The recorder thread: writes the episode's queued frames and per-tick records into its MCAP."""

from __future__ import annotations

import logging
import queue
import threading
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from t2r_toolkit.demo.format import DemoWriter
from t2r_toolkit.types import Frame

log = logging.getLogger(__name__)


# -- recording --------------------------------------------------------------------------------------------
class Recorder:
    """Writes queued frames and tick records into the open episode file, in its own thread.

    Every call only queues, so the tick never waits for the disk; the operations run in call order."""

    def __init__(self):
        self._queue: queue.SimpleQueue = queue.SimpleQueue()
        self.writer: DemoWriter | None = None
        self.recording = False
        self.backlog_max = 0
        self.errors: list[str] = []
        self._thread = threading.Thread(target=self._run, name="collect recorder", daemon=True)
        self._thread.start()

    def open(self, path: Path, metadata: Mapping[str, Any]) -> None:
        self._queue.put(("open", path, dict(metadata)))
        self.recording = True

    def frame(self, frame: Frame, source: str) -> None:
        """A raw source frame (called from the source threads); dropped while no episode records."""
        if self.recording:
            self._queue.put(("frame", frame, source))

    def array(self, topic: str, data: np.ndarray, t_host: float) -> None:
        self._queue.put(("array", topic, data, t_host))

    def close(self, metadata: Mapping[str, Any]) -> None:
        """Finish the open file after everything queued before (adding ``metadata`` first)."""
        self.recording = False
        self._queue.put(("close", dict(metadata)))

    def delete(self, path: Path) -> None:
        self._queue.put(("delete", path))

    def drain(self, timeout: float = 30.0) -> bool:
        """Wait until everything queued so far is done; False on timeout."""
        done = threading.Event()
        self._queue.put(("sync", done))
        return done.wait(timeout)

    def finish(self, timeout: float = 30.0) -> bool:
        """Do everything queued, then end the thread; False on timeout."""
        done = self.drain(timeout)
        self._queue.put(("quit",))
        self._thread.join(timeout)
        return done

    def abort(self) -> None:
        """Close the file at once (from a signal handler); records still queued are lost."""
        writer = self.writer
        if writer is not None:
            writer.close()

    def _run(self) -> None:
        from t2r_toolkit.demo.format import DemoError

        while True:
            try:
                item = self._queue.get(timeout=0.1)
            except queue.Empty:
                writer = self.writer
                if writer is not None and not writer.closed:
                    writer.poll()
                continue
            self.backlog_max = max(self.backlog_max, self._queue.qsize())
            op = item[0]
            if op == "quit":
                return
            try:
                if op == "frame":
                    if self.writer is not None:
                        self.writer.write_frame(item[1], source=item[2])
                elif op == "array":
                    if self.writer is not None:
                        self.writer.write(item[1], item[2], t_host=item[3])
                elif op == "open":
                    self.writer = DemoWriter(item[1], metadata=item[2])
                elif op == "close":
                    writer, self.writer = self.writer, None
                    if writer is not None and not writer.closed:
                        writer.add_metadata(item[1])
                        writer.close()
                elif op == "delete":
                    item[1].unlink(missing_ok=True)
                elif op == "sync":
                    item[1].set()
            except (DemoError, OSError) as exc:  # a second signal closed the file, or the disk failed
                if op in ("open", "close", "delete"):
                    self.errors.append(str(exc))
                    log.warning("recorder: %s", exc)


