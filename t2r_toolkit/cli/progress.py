"""Progress of long work on stderr: a `rich` progress bar on a terminal, a plain line now and then in a pipe.

    with Progress("retarget", unit="frames", min_total=300) as progress:
        run(progress=progress.update)        # update(done, total, info="")

On a terminal (or with ``TTY_COMPATIBLE=1`` / ``FORCE_COLOR``, as rich reads them) one live bar per task:
description, bar, done/total, elapsed and remaining time, and an info text (a reward, a phase). In a pipe (a log
file, CI) a line ``DESCRIPTION: DONE/TOTAL UNIT (PCT%) INFO`` at most every ``pipe_interval_s`` and one when the
task completes, so a log shows it moved without filling up. Nothing goes to stdout, which stays the command's
result.
"""

from __future__ import annotations

import time
from types import TracebackType
from typing import Self

PIPE_INTERVAL_S = 5.0
"""Seconds between progress lines when stderr is not a terminal."""


class Progress:
    """One or more tasks (`task`) shown until `close` (or the end of a ``with`` block)."""

    def __init__(self, description: str = "", *, unit: str = "", min_total: int = 0,
                 pipe_interval_s: float = PIPE_INTERVAL_S):
        from rich.console import Console

        self.console = Console(stderr=True)
        self.unit, self.min_total, self.pipe_interval_s = unit, min_total, pipe_interval_s
        self.live = self.console.is_terminal
        self._bar = None
        self._tasks: dict[str, _Task] = {}
        self._default = description

    # -- the default task: progress.update(done, total) ----------------------------------------------------
    def update(self, done: int, total: int | None = None, info: str = "") -> None:
        """``done`` of ``total`` units of the default task (the description given to the constructor)."""
        self.task(self._default).update(done, total, info)

    def task(self, description: str, unit: str | None = None) -> _Task:
        """The task named ``description`` (counting ``unit``, default the constructor's), added on first use: a new
        bar below the others."""
        if description not in self._tasks:
            self._tasks[description] = _Task(self, description, self.unit if unit is None else unit)
        return self._tasks[description]

    def _rich(self):
        if self._bar is None:
            from rich.progress import BarColumn, MofNCompleteColumn, TextColumn, TimeElapsedColumn, TimeRemainingColumn
            from rich.progress import Progress as RichProgress

            self._bar = RichProgress(TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(),
                                     TextColumn("{task.fields[unit]}"), TimeElapsedColumn(), TimeRemainingColumn(),
                                     TextColumn("{task.fields[info]}"), console=self.console)
            self._bar.start()
        return self._bar

    def close(self) -> None:
        """Stop the live display (the bars stay on screen as they were last drawn); in a pipe, print each task's
        last state if it was not printed yet."""
        for task in self._tasks.values():
            task.flush()
        if self._bar is not None:
            self._bar.stop()
            self._bar = None

    def __enter__(self) -> Self:
        return self

    def __exit__(self, kind: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None) -> None:
        self.close()


class _Task:
    def __init__(self, progress: Progress, description: str, unit: str):
        self.progress, self.description, self.unit = progress, description, unit
        self._id = None
        self._shown_at = time.monotonic()  # in a pipe, a task done within the interval prints only its last line
        self._state: tuple[int, int | None, str] | None = None
        self._printed: tuple[int, int | None, str] | None = None

    def update(self, done: int, total: int | None = None, info: str = "") -> None:
        p = self.progress
        if total is not None and total < p.min_total:
            return
        if p.live:
            bar = p._rich()
            if self._id is None:
                self._id = bar.add_task(self.description, total=total, info=info, unit=self.unit)
            bar.update(self._id, completed=done, total=total, info=info)
            return
        self._state = (done, total, info)
        finished = total is not None and done >= total
        if finished or time.monotonic() - self._shown_at >= p.pipe_interval_s:
            self.flush()

    def flush(self) -> None:
        """In a pipe: print the newest state unless it is the one printed last."""
        p = self.progress
        if p.live or self._state is None or self._state == self._printed:
            return
        done, total, info = self._printed = self._state
        self._shown_at = time.monotonic()
        of = f"{done}" if total is None else f"{done}/{total}"
        pct = f" ({100 * done // total}%)" if total else ""
        unit = f" {self.unit}" if self.unit else ""
        p.console.print(f"{self.description}: {of}{unit}{pct}" + (f"; {info}" if info else ""),
                        markup=False, highlight=False, soft_wrap=True)
