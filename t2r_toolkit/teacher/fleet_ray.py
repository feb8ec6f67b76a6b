"""A fleet on Ray: ``t2r teach --fleet FLEET.toml --ray auto|local|ADDRESS`` runs each run of the fleet as one Ray
task, with the CPUs and GPUs it asks for (`FleetRun.resources`), on whichever node has them free.

    outcome = train_fleet_ray(load_fleet("fleet.toml"), address="auto", say=print)
    outcome.entries     # teachers.json's entries, in fleet order (the finished runs)
    outcome.failed      # the runs that kept failing, one `RunFailure` each

Every task calls `t2r_toolkit.teacher.fleet.train_run`, the body of the sequential path: train (or resume from the
last checkpoint), select on the held-out demonstrations, make the entry. A task that fails is submitted again, up to
``max_retries`` times, and so resumes from the last checkpoint its run folder holds; a `T2RError` (bad input, the
same on every try) is not retried. Only this driver writes ``teachers.json``, in fleet order, after each run
finishes. Progress is read from the run folders (``manifest.json``, ``curves.jsonl``), so the fleet's ``root`` must
be on a filesystem every node sees at the same path (docs/scale.md). Ray is imported here only: the rest of the
toolkit runs without it (the ``ray`` extra).
"""

from __future__ import annotations

import json
import logging
import time
from collections.abc import Callable
from dataclasses import dataclass

from t2r_toolkit.cluster import connect
from t2r_toolkit.errors import T2RError
from t2r_toolkit.teacher.fleet import Fleet, FleetRun, run_status, train_run, write_teachers
from t2r_toolkit.teacher.run import RunFolder

logger = logging.getLogger(__name__)

WorkerProgress = Callable[[FleetRun], object]
"""Made in the task for its run: a `FleetProgress` of the worker (its ``iteration``/``data``/``selecting``)."""


@dataclass(frozen=True)
class RunFailure:
    """A run that failed on every try (or once, for a `T2RError`)."""

    index: int
    label: str
    attempts: int
    error: str
    """One line: the exception, or why the worker died."""


@dataclass(frozen=True)
class FleetOutcome:
    entries: list[dict]
    """``teachers.json``'s entries, in fleet order: the runs that finished."""
    failed: list[RunFailure]


def _task(fleet: Fleet, index: int, worker_progress: WorkerProgress | None) -> dict:
    """The body of one Ray task: the fleet's run ``index``, in the worker."""
    run = fleet.runs[index]
    return train_run(fleet, run, progress=None if worker_progress is None else worker_progress(run))


def _first_line(exc: BaseException) -> str:
    cause = getattr(exc, "cause", None) or exc
    text = str(cause).strip().splitlines()
    return f"{type(cause).__name__}: {text[0] if text else ''}"


def run_progress(fleet: Fleet, run: FleetRun) -> str:
    """A line of a running run, read from its folder: iterations done (the last checkpoint) and the last logged
    iteration's reward."""
    folder = RunFolder(fleet.path(run.out))
    total = run.config().iterations
    if not folder.exists():
        return f"  {run.label}: starting (no run folder yet: the worker imports, then retargets the demonstrations)"
    try:
        done = folder.manifest()["progress"]["iterations_done"]
        lines = folder.curves_path.read_text().splitlines() if folder.curves_path.is_file() else []
        last = json.loads(lines[-1]) if lines else {}
    except (OSError, ValueError, KeyError):  # a file being rewritten: the next poll reads it
        return f"  {run.label}: running"
    reward = f", iteration {int(last['it']) + 1} reward {last.get('reward/total', float('nan')):+.3f}" if last else ""
    return f"  {run.label}: {done}/{total} iterations checkpointed{reward}"


def _describe(run: FleetRun, status: str) -> str:
    what = {"new": "training", "interrupted": "resuming from its last checkpoint",
            "finished": "trained already (selection only)"}[status]
    res = run.resources()
    return (f"{run.label} ({run.hand}, {run.task}/{run.object}, preset {run.preset}, seed {run.seed}; "
            f"{res['num_cpus']:g} CPU, {res['num_gpus']:g} GPU): {what}")


def train_fleet_ray(fleet: Fleet, *, address: str = "auto", max_retries: int = 2, poll_s: float = 30.0,
                    say: Callable[[str], None] = logger.info,
                    worker_progress: WorkerProgress | None = None) -> FleetOutcome:
    """Every run of ``fleet`` as a Ray task at once (Ray queues those the cluster has no room for); a failed task is
    retried up to ``max_retries`` times; ``teachers.json`` rewritten (fleet order) after each run finishes. ``say``
    gets one line per run started, finished, retried or failed, and every ``poll_s`` seconds one per running run."""
    import ray

    connect(address)
    remote = ray.remote(_task)
    runs = fleet.runs
    total = len(runs)
    pending: dict = {}

    def submit(index: int, attempt: int) -> None:
        run = runs[index]
        ref = remote.options(**run.resources(), max_retries=0, name=f"t2r-teach-{run.label}").remote(
            fleet, index, worker_progress)
        pending[ref] = (index, attempt)

    for index, run in enumerate(runs):
        say(f"[{index + 1}/{total}] {_describe(run, run_status(RunFolder(fleet.path(run.out)), run.config()))}")
        submit(index, 1)
    entries: dict[int, dict] = {}
    failed: list[RunFailure] = []
    next_report = time.monotonic() + poll_s
    try:
        while pending:
            ready, _ = ray.wait(list(pending), num_returns=1, timeout=max(0.0, next_report - time.monotonic()))
            if not ready:
                for index, _ in sorted(pending.values()):
                    say(run_progress(fleet, runs[index]))
                next_report = time.monotonic() + poll_s
                continue
            index, attempt = pending.pop(ready[0])
            run = runs[index]
            try:
                entries[index] = ray.get(ready[0])
            except Exception as exc:  # noqa: BLE001 - a task's error or a dead worker: reported per run
                error = _first_line(exc)
                if isinstance(getattr(exc, "cause", None) or exc, T2RError) or attempt > max_retries:
                    failed.append(RunFailure(index, run.label, attempt, error))
                    say(f"[{index + 1}/{total}] {run.label}: failed after {attempt} attempt(s): {error}")
                else:
                    say(f"[{index + 1}/{total}] {run.label}: attempt {attempt} failed ({error}); retry "
                        f"{attempt}/{max_retries}, from its last checkpoint")
                    submit(index, attempt + 1)
                continue
            write_teachers(fleet, [entries[i] for i in sorted(entries)])
            e = entries[index]
            say(f"[{index + 1}/{total}] {run.label}: finished, checkpoint {e['checkpoint']} (iteration "
                f"{e['iteration']}, {e['selection']['metric']} {e['selection']['value']:.3f}); "
                f"{len(entries)}/{total} runs done")
    except BaseException:  # Ctrl-C or any error here: stop the tasks; their run folders keep their last checkpoints
        for ref in pending:
            ray.cancel(ref, force=True)
        raise
    return FleetOutcome([entries[i] for i in sorted(entries)], sorted(failed, key=lambda f: f.index))
