"""``t2r eval DEMOS... --ray auto|local|HOST:PORT``: every demonstration evaluated as one Ray task (1 CPU), the
results in the order the demonstrations were given, so the tables and ``metrics.json`` are those of the
in-process path (`t2r_toolkit.eval.evaluate.evaluate_demo` in both).

A task whose worker dies is run again by Ray (``max_retries``: an evaluation keeps no state, so a retry starts
over); an error of the evaluation itself (a `T2RError`: a demonstration without its task's metadata, a retargeter
that needs ``--mode free``) is raised at once, naming the demonstration. The demonstration files are read by the
workers: on a cluster they must be on a filesystem every node sees at the same path (docs/scale.md).
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Sequence
from pathlib import Path

from t2r_toolkit.cluster import absolute_retargeter, connect, task_error
from t2r_toolkit.eval.evaluate import DemoEvaluation, evaluate_demo
from t2r_toolkit.hands.spec import HandSpec

logger = logging.getLogger(__name__)


def _task(demo: Path, replay: Path | None, spec: HandSpec, options: dict) -> DemoEvaluation:
    """One demonstration, in the worker (the hand's spec is sent, a few KiB: a hand file given by path works as a
    registered hand does, its model files read from the shared filesystem)."""
    source = demo
    if replay is not None:
        from t2r_toolkit.robot.recording import with_replay

        source = with_replay(demo, replay)
    return evaluate_demo(source, spec, **options)


def evaluate_demos_ray(demos: Sequence[Path], spec: HandSpec, *, replay: Sequence[Path] | None = None,
                       address: str = "auto", max_retries: int = 2, say: Callable[[str], None] = logger.info,
                       **options) -> list[DemoEvaluation]:
    """`evaluate_demo` of every file of ``demos`` (with its ``replay`` recording, if given) on the Ray cluster at
    ``address``; ``options`` are `evaluate_demo`'s (``retargeter``, ``mode``, ``rate_hz``, ``threshold``). ``say``
    gets a line per demonstration as it finishes."""
    import ray

    connect(address)
    if "retargeter" in options:
        options = {**options, "retargeter": absolute_retargeter(options["retargeter"])}
    remote = ray.remote(_task).options(num_cpus=1, max_retries=max_retries, retry_exceptions=False)
    replays = list(replay) if replay else [None] * len(demos)
    refs = [remote.remote(Path(d).resolve(), None if r is None else Path(r).resolve(), spec, options)
            for d, r in zip(demos, replays)]
    index = {ref: i for i, ref in enumerate(refs)}
    results: list[DemoEvaluation | None] = [None] * len(refs)
    pending = list(refs)
    try:
        while pending:
            ready, pending = ray.wait(pending, num_returns=1)
            i = index[ready[0]]
            try:
                results[i] = ray.get(ready[0])
            except Exception as exc:  # noqa: BLE001 - the evaluation's error, or a worker that died every try
                raise task_error(exc, Path(demos[i]).name) from None
            done = sum(r is not None for r in results)
            say(f"[{done}/{len(refs)}] {Path(demos[i]).name}: {results[i].frames} frames evaluated")
    finally:
        for ref in pending:  # an error or Ctrl-C: the rest is not wanted
            ray.cancel(ref, force=True)
    return results
