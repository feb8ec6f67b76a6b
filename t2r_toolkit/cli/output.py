"""Small helpers for plain, stable CLI output (tables and JSON) that tests can compare exactly."""

from __future__ import annotations

import contextlib
import os
import sys
from collections.abc import Iterator, Sequence
from typing import TextIO

from t2r_toolkit.jsonio import dumps


def table(headers: Sequence[str], rows: Sequence[Sequence[object]], *, right: Sequence[int] = ()) -> str:
    """A whitespace-aligned table; columns listed in ``right`` are right-aligned."""
    cells = [[str(h) for h in headers]] + [[str(c) for c in row] for row in rows]
    widths = [max(len(r[i]) for r in cells) for i in range(len(headers))]
    lines = []
    for row in cells:
        parts = [c.rjust(w) if i in right else c.ljust(w) for i, (c, w) in enumerate(zip(row, widths))]
        lines.append("  ".join(parts).rstrip())
    return "\n".join(lines)


def emit_json(obj: object, *, indent: int | None = 2, file: TextIO | None = None) -> None:
    """``obj`` as JSON on ``file`` (default stdout), NaN as null (`t2r_toolkit.jsonio.dumps`)."""
    out = sys.stdout if file is None else file
    out.write(dumps(obj, indent=indent) + "\n")
    out.flush()


@contextlib.contextmanager
def stdout_to_stderr() -> Iterator[TextIO]:
    """While the block runs, whatever would print on stdout goes to stderr: a library's banner (viser's), a C
    library's message on file descriptor 1. Yields the real stdout, for the command's own output (its result, its
    ``--json``), which so stays the only thing there."""
    sys.stdout.flush()
    real = sys.stdout
    saved = None
    try:
        out_fd, err_fd = sys.stdout.fileno(), sys.stderr.fileno()
    except (AttributeError, OSError, ValueError):  # not a real file (a test's capture): Python-level only
        out_fd = err_fd = None
    if out_fd is not None and out_fd != err_fd:
        saved = os.dup(out_fd)
        os.dup2(err_fd, out_fd)
        real = os.fdopen(os.dup(saved), "w", buffering=1, encoding=sys.stdout.encoding, errors="replace")
    try:
        with contextlib.redirect_stdout(sys.stderr):
            yield real
    finally:
        real.flush()
        sys.stderr.flush()
        if saved is not None:
            real.close()
            os.dup2(saved, out_fd)
            os.close(saved)


def say(text: str, *, err: bool = False, end: str = "\n", file: TextIO | None = None) -> bool:
    """Write a line to stdout (stderr with ``err``, or ``file``); False, and nothing raised, once the terminal is
    gone (after SIGHUP the terminal of a dropped SSH session fails every write): a recording still finalises its
    files then."""
    stream = file if file is not None else sys.stderr if err else sys.stdout
    try:
        stream.write(text + end)
        stream.flush()
        return True
    except (OSError, ValueError):  # EIO / EPIPE, or a closed stream
        _discard(stream)
        return False


def _discard(stream) -> None:
    """Send what is still buffered for a dead terminal, and all later output, to the null device (else every later
    write, and the flush at exit, fails again)."""
    try:
        null = os.open(os.devnull, os.O_WRONLY)
        os.dup2(null, stream.fileno())
        os.close(null)
    except (OSError, ValueError):
        pass


HANGUP_SIGNALS = ("SIGINT", "SIGTERM", "SIGHUP")
"""The signals after which ``collect`` and ``sensors record`` finalise their files (SIGHUP: the SSH session or
terminal went away)."""
