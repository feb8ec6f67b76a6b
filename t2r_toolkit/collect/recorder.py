"""The recorder thread: writes the episode's queued frames and per-tick records into its MCAP.

Nothing the thread does can end it: every failure (the folder cannot be written, the disk fills, a bug) is
caught, logged once and kept as the episode file's `FileResult.error` and as `Recorder.error`; the file keeps
what reached the disk before (`read_demo` reads it), and what was queued for it afterwards is counted as
``lost``. The loop reads the result once the file is closed and never reports a failed file as kept.
"""

from __future__ import annotations

import logging
import os
import queue
import tempfile
import threading
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from t2r_toolkit.demo.format import DemoWriter
from t2r_toolkit.types import Frame

log = logging.getLogger(__name__)

FINISH_TIMEOUT_S = 30.0
"""How long `Recorder.finish` waits for the queue to be written."""


def check_folder(folder: Path) -> None:
    """Create ``folder`` if needed and make sure files can be created in it; else a one-line `DemoError`."""
    from t2r_toolkit.demo.format import DemoError

    folder = Path(folder)
    if folder.exists() and not folder.is_dir():
        raise DemoError(f"{folder}: not a folder; the episode files need one (--out)")
    try:
        folder.mkdir(parents=True, exist_ok=True)
        fd, probe = tempfile.mkstemp(dir=folder, prefix=".t2r-write-check-")
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        raise DemoError(f"{folder}: cannot write episode files there: {exc.strerror or exc}") from None


@dataclass
class FileResult:
    """How writing one episode file went; final once ``done`` is set (the file closed, or failed)."""

    path: Path
    done: threading.Event = field(default_factory=threading.Event)
    error: str | None = None
    """Why the file is not whole (it keeps what was written before), or None."""
    messages: int = 0
    lost: int = 0
    """Records queued for the file after it failed."""
    skipped: dict[str, int] = field(default_factory=dict)
    """reason -> records the writer refused while the file went on (e.g. a stream that changed its shape)."""
    timestamps_replaced: dict[str, dict[str, int]] = field(default_factory=dict)
    """topic -> clock -> messages whose clock MCAP could not hold (see `DemoWriter`)."""


class Recorder:
    """Writes queued frames and tick records into the open episode file, in its own thread.

    Every call only queues, so the tick never waits for the disk; the operations run in call order."""

    def __init__(self):
        self._queue: queue.SimpleQueue = queue.SimpleQueue()
        self.writer: DemoWriter | None = None
        self.recording = False
        self.backlog_max = 0
        self.error: str | None = None
        """The first failure to write any file (the loop stops on it), or None."""
        self._file: FileResult | None = None
        self._thread = threading.Thread(target=self._run, name="collect recorder", daemon=True)
        self._thread.start()

    def open(self, path: Path, metadata: Mapping[str, Any]) -> FileResult:
        """Start a new episode file; its result is final once `close` has run."""
        result = FileResult(Path(path))
        self._queue.put(("open", result, dict(metadata)))
        self.recording = True
        return result

    def frame(self, frame: Frame, source: str) -> None:
        """A raw source frame (called from the source threads); dropped while no episode records."""
        if self.recording:
            self._queue.put(("frame", frame, source))

    def array(self, topic: str, data: np.ndarray, t_host: float) -> None:
        self._queue.put(("array", topic, data, t_host))

    def metadata(self, values: Mapping[str, Any]) -> None:
        """Metadata of the open file, written now (a killed episode keeps it; later keys override earlier)."""
        self._queue.put(("metadata", dict(values)))

    def close(self, metadata: Mapping[str, Any]) -> None:
        """Finish the open file after everything queued before (adding ``metadata`` first)."""
        self.recording = False
        self._queue.put(("close", dict(metadata)))

    def delete(self, path: Path) -> None:
        self._queue.put(("delete", path))

    def drain(self, timeout: float = FINISH_TIMEOUT_S) -> bool:
        """Wait until everything queued so far is done; False on timeout."""
        done = threading.Event()
        self._queue.put(("sync", done))
        return done.wait(timeout)

    def finish(self, timeout: float = FINISH_TIMEOUT_S) -> bool:
        """Do everything queued, then end the thread; False on timeout."""
        done = self.drain(timeout)
        self._queue.put(("quit",))
        self._thread.join(timeout)
        return done

    def abort(self) -> None:
        """Close the file at once (from a signal handler); records still queued are lost."""
        writer = self.writer
        if writer is not None:
            try:
                writer.close()
            except Exception as exc:  # noqa: BLE001 - the file then keeps what it had; the thread reports it
                log.warning("recorder: %s", exc)

    # -- the thread ------------------------------------------------------------------------------------------
    def _run(self) -> None:
        while True:
            try:
                item = self._queue.get(timeout=0.1)
            except queue.Empty:
                self._idle()
                continue
            self.backlog_max = max(self.backlog_max, self._queue.qsize())
            if item[0] == "quit":
                return
            try:
                self._do(*item)
            except Exception as exc:  # noqa: BLE001 - nothing may end this thread: report, keep going
                self._fail(item[0], exc)

    def _do(self, op: str, *args: Any) -> None:
        if op == "sync":
            args[0].set()
        elif op == "delete":
            try:
                args[0].unlink(missing_ok=True)
            except OSError as exc:
                log.warning("recorder: cannot delete the discarded %s: %s", args[0], exc.strerror or exc)
        elif op == "open":
            self._close_file()  # an episode that was never closed (the loop closes each one; defensive)
            self._file, metadata = args
            self.writer = DemoWriter(self._file.path, metadata=metadata)
        elif self.writer is None:  # no open file: it failed (counted) or none was opened
            if op == "close":
                self._close_file()
            elif self._file is not None:
                self._file.lost += 1
        elif op == "frame":
            self.writer.write_frame(args[0], source=args[1])
        elif op == "array":
            self.writer.write(args[0], args[1], t_host=args[2])
        elif op == "metadata":
            self.writer.add_metadata(args[0])
        elif op == "close":
            self.writer.add_metadata(args[0])
            self._close_file()

    def _close_file(self) -> None:
        writer, result, self.writer, self._file = self.writer, self._file, None, None
        try:
            if writer is not None:
                writer.close()
        finally:
            if result is not None:
                if writer is not None:
                    result.messages = writer.messages
                    result.timestamps_replaced = writer.replaced
                    result.error = result.error or writer.error
                result.done.set()

    def _fail(self, op: str, exc: Exception) -> None:
        """A failure of ``op``: a record the writer refused is skipped (counted); anything else ends the file."""
        from t2r_toolkit.demo.format import DemoError

        writer, result = self.writer, self._file
        if op in ("frame", "array", "metadata") and writer is not None and writer.error is None and not writer.closed:
            reason = f"{type(exc).__name__}: {exc}" if not isinstance(exc, DemoError) else str(exc)
            if result is not None:  # e.g. a stream that changed its shape: the file goes on without this record
                if reason not in result.skipped:
                    log.warning("recorder: %s: skipped a record: %s", result.path, reason)
                result.skipped[reason] = result.skipped.get(reason, 0) + 1
            return
        where = result.path if result is not None else "recorder"
        message = str(exc) if isinstance(exc, DemoError) else f"{where}: {type(exc).__name__}: {exc}"
        if self.error is None:
            self.error = message
        log.error("recorder: %s; the file keeps what reached the disk, nothing more is written to it", message)
        if result is not None and result.error is None:
            result.error = message
        self.writer = None
        try:
            if writer is not None:
                writer.close()  # a writer that failed closed itself; one that did not keeps its chunks
        except Exception as close_exc:  # noqa: BLE001 - the first error is the one to report
            log.debug("recorder: close after a failure: %s", close_exc)
        if op == "close":
            self._close_file()

    def _idle(self) -> None:
        writer = self.writer
        if writer is not None and not writer.closed:
            try:
                writer.poll()
            except Exception as exc:  # noqa: BLE001 - as in `_run`
                self._fail("poll", exc)
