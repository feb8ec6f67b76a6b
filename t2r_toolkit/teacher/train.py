"""Training a teacher: rsl-rl's `OnPolicyRunner`, unchanged, on a `TeacherEnv`, into a run folder.

    result = teach(spec, "demos/pick_cube", out="runs/pick_cube", config=preset("cpu"))
    result = teach(spec, "demos/pick_cube", out="runs/pick_cube", config=preset("cpu", iterations=600), resume=True)

The runner owns the loop (rollouts, PPO updates, checkpoints every ``save_interval``); it logs through `RunWriter`,
an rsl-rl `LogWriter` that appends each iteration's scalars (``reward/<term>``, ``Loss/...``, ``curriculum/...``)
to ``curves.jsonl``, reports progress, and stores the environment's state (the curriculum) next to every
checkpoint. A new run refuses an ``--out`` that already holds one; a resumed run refuses other demonstrations or
other settings (`check_resume`).
"""

from __future__ import annotations

import contextlib
import json
import logging
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import ClassVar

import numpy as np
import torch
from rsl_rl.utils.log_writer import LogWriter

from t2r_toolkit.hands.spec import HandSpec
from t2r_toolkit.jsonio import dumps
from t2r_toolkit.teacher.config import TeacherConfig
from t2r_toolkit.teacher.data import TeacherData, demo_files, file_sha256, teacher_data_from_demos
from t2r_toolkit.teacher.env import TeacherEnv
from t2r_toolkit.teacher.run import RunError, RunFolder, check_resume, new_manifest

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class IterationReport:
    """What a progress display gets after every iteration."""

    iteration: int
    """0-based, as rsl-rl counts."""
    total: int
    scalars: dict
    seconds_per_iteration: float


@dataclass
class _Binding:
    env: TeacherEnv
    progress: Callable[[IterationReport], None] | None
    start: int
    t0: float


class RunWriter(LogWriter):
    """rsl-rl log writer of a run folder (built by the runner from ``cfg["logger"]``)."""

    _bound: ClassVar[dict[str, _Binding]] = {}

    def __init__(self, log_dir: str, total: int, steps_per_iteration: int):
        self.run = RunFolder(log_dir)
        self.total = int(total)
        self.steps_per_iteration = int(steps_per_iteration)
        self._it: int | None = None
        self._row: dict[str, float] = {}

    @classmethod
    def bind(cls, run: Path, env: TeacherEnv, progress, start: int) -> None:
        cls._bound[str(Path(run).resolve())] = _Binding(env, progress, start, time.monotonic())

    @classmethod
    def unbind(cls, run: Path) -> None:
        cls._bound.pop(str(Path(run).resolve()), None)

    @property
    def _binding(self) -> _Binding | None:
        return self._bound.get(str(self.run.path.resolve()))

    def add_scalar(self, tag: str, scalar_value: float, global_step: int) -> None:
        if tag.endswith("/time"):  # rsl-rl's duplicates of Train/* against wall seconds, not iterations
            return
        if self._it is not None and global_step != self._it:
            self._flush()
        self._it = int(global_step)
        self._row[tag] = float(scalar_value)
        if tag == "Perf/learning_time":  # the last scalar rsl-rl always logs in an iteration
            b = self._binding
            if b is not None and b.progress is not None:
                done = self._it - b.start + 1
                b.progress(IterationReport(self._it, self.total, dict(self._row),
                                           (time.monotonic() - b.t0) / max(done, 1)))

    def _flush(self) -> None:
        if self._it is None or not self._row:
            return
        row = {"it": self._it, "env_steps": (self._it + 1) * self.steps_per_iteration, **self._row}
        with open(self.run.curves_path, "a") as f:  # one line per iteration; a crash loses at most the last
            f.write(dumps(row) + "\n")  # a NaN loss is null: every line stays JSON
        self._row = {}

    def save_model(self, model_path: str, it: int) -> None:
        """Called by ``runner.save``: store the env state beside the checkpoint, note it in the manifest."""
        b = self._binding
        if b is None:
            return
        ckpt = Path(model_path)
        RunFolder.env_state_path(ckpt).write_text(json.dumps({"iteration": int(it), **b.env.state_dict()}))
        manifest = self.run.manifest()
        progress = manifest.get("progress", {})
        progress.update(iterations_done=int(it) + 1, checkpoint=ckpt.name, env_steps=int(b.env.steps) * b.env.num_envs,
                        free_fraction=[round(float(f), 4) for f in b.env.curriculum.fraction])
        self.run.write_manifest({**manifest, "progress": progress})

    def stop(self) -> None:
        self._flush()


@dataclass(frozen=True)
class TrainResult:
    run: Path
    object: str
    iterations: int
    """Iterations done in total (this call and any before)."""
    checkpoint: Path
    last: dict
    """The last iteration's scalars."""
    wall_s: float
    env_steps: int


def input_hashes(files: Sequence[Path]) -> dict[str, str]:
    return {Path(f).stem: file_sha256(f) for f in files}


def teach(spec: HandSpec, demos, *, out: str | Path, config: TeacherConfig, task: str | None = None,
          object: str | None = None, resume: bool = False, progress: Callable[[IterationReport], None] | None = None,
          data_progress: Callable[[str, int, int], None] | None = None) -> TrainResult:
    """Build the teacher data from demonstration files (a folder or a list) and train, or resume a run."""
    run = RunFolder(out)
    files = demo_files(demos)
    if resume:
        manifest = run.manifest()
        check_resume(manifest, hand=spec.name, task=task or manifest["task"], inputs=input_hashes(files),
                     config=config, run=run.path)
        data = run.data()
    else:
        _check_new(run)
        data = teacher_data_from_demos(files, spec, task=task, object=object, rate_hz=config.env.rate_hz,
                                       reference=config.reference, progress=data_progress)
    return train(spec, data, config, run.path, resume=resume, progress=progress)


def _check_new(run: RunFolder) -> None:
    if run.exists():
        raise RunError(f"{run.path} already holds a teacher run: pass --resume to continue it, or choose another --out")
    if run.path.exists() and any(run.path.iterdir()):
        raise RunError(f"{run.path} exists and is not empty: choose a new or empty --out")


def start_at_reference(actor: torch.nn.Module, gain: float = 0.01) -> None:
    """Shrink the actor's output layer so the initial mean residual is ~0: the deterministic teacher starts as
    the kinematic reference (the baseline it must improve on) instead of a random offset of up to a whole
    penalty-free range, which a fresh network's unit-scale outputs would be."""
    head = [m for m in actor.mlp.modules() if isinstance(m, torch.nn.Linear)][-1]
    with torch.no_grad():
        head.weight.mul_(gain)
        head.bias.zero_()


def train(spec: HandSpec, data: TeacherData, config: TeacherConfig, out: str | Path, *, resume: bool = False,
          progress: Callable[[IterationReport], None] | None = None) -> TrainResult:
    """Train (or resume) the teacher on ``data`` into the run folder ``out``."""
    from rsl_rl.runners import OnPolicyRunner

    from t2r_toolkit.teacher.plots import curves_png

    run = RunFolder(out)
    if resume:
        manifest = run.manifest()
        done = int(manifest.get("progress", {}).get("iterations_done", 0))
        checkpoint = run.latest_checkpoint()
    else:
        _check_new(run)
        run.path.mkdir(parents=True, exist_ok=True)
        run.write_manifest(new_manifest(data, config))
        data.save(run.data_path)
        done, checkpoint = 0, None
    remaining = config.iterations - done
    if remaining <= 0:
        raise RunError(f"{run.path} has already trained {done} iterations (settings ask for {config.iterations}): "
                       f"pass --iterations N with N > {done} to train on")
    torch.manual_seed(config.seed)
    np.random.seed(config.seed)
    env = TeacherEnv(spec, data, config)
    cfg = config.runner_cfg()
    cfg["logger"] = {"class_name": f"{__name__}:RunWriter", "total": config.iterations,
                     "steps_per_iteration": env.num_envs * config.ppo.num_steps_per_env}
    t0 = time.monotonic()
    steps0 = 0
    with open(run.log_path, "a") as console, contextlib.redirect_stdout(console):
        runner = OnPolicyRunner(env, cfg, log_dir=str(run.path), device=config.device)
        if checkpoint is not None:
            runner.load(str(checkpoint), map_location=config.device)
            state = json.loads(RunFolder.env_state_path(checkpoint).read_text())
            env.load_state_dict(state)
            steps0 = env.steps
            runner.current_learning_iteration = done  # rsl-rl would repeat the saved iteration's index
        else:
            start_at_reference(runner.alg.actor)
        RunWriter.bind(run.path, env, progress, done)
        try:
            runner.learn(remaining, init_at_random_ep_len=config.env.random_start)
        except KeyboardInterrupt:
            runner.save(str(run.path / f"model_{runner.current_learning_iteration}.pt"))
            raise
        finally:
            RunWriter.unbind(run.path)
    wall = time.monotonic() - t0
    manifest = run.manifest()
    manifest["progress"]["wall_s"] = round(float(manifest["progress"].get("wall_s", 0.0)) + wall, 2)
    run.write_manifest(manifest)
    curves = run.curves()
    curves_png(run.png_path, {f"{data.object} ({config.preset})": curves},
               title=f"teacher {data.task}/{data.object} on {data.hand}: reward terms per step, mean over envs")
    last = run.checkpoints()[-1][1]
    return TrainResult(run=run.path, object=data.object, iterations=config.iterations, checkpoint=last,
                       last=curves[-1] if curves else {}, wall_s=wall,
                       env_steps=(env.steps - steps0) * env.num_envs)
