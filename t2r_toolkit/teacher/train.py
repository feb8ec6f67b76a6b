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
    total: int
    completed: int = -1
    """The last iteration whose update finished (-1: none in this call)."""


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
    def bind(cls, run: Path, env: TeacherEnv, progress, start: int, total: int) -> None:
        key = str(Path(run).resolve())
        old = cls._bound.get(key)
        binding = _Binding(env, progress, start, time.monotonic(), int(total))
        if old is not None:  # a new stretch of the same training call: keep its clock and its count
            binding.t0, binding.completed = old.t0, old.completed
        cls._bound[key] = binding

    @classmethod
    def completed(cls, run: Path) -> int:
        b = cls._bound.get(str(Path(run).resolve()))
        return -1 if b is None else b.completed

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
            if b is not None:
                b.completed = self._it
            if b is not None and b.progress is not None:
                done = self._it - b.start + 1
                b.progress(IterationReport(self._it, b.total, dict(self._row),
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
    """Env steps of this call."""
    free_fraction: tuple[float, ...] = ()
    """Each demonstration's T_f / T at the end (1.0: all free)."""
    stopped_by: str = "iterations"
    """Why training ended: ``iterations`` (the budget, whatever T_f), ``curriculum complete`` (T_f = T everywhere
    during the extra iterations) or ``extra iterations spent`` (the curriculum still unfinished)."""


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


def curriculum_done(state: dict) -> bool:
    """Whether a saved environment state (``model_<it>.env.json``) has every demonstration free (T_f = T)."""
    cur = state["curriculum"]
    return bool(np.all(np.asarray(cur["free_until"]) >= np.asarray(cur["lengths"]) - 1))


def curriculum_progress(free_fraction, curves: list[dict], config: TeacherConfig, iterations: int) -> dict:
    """The manifest's ``progress.curriculum``: final T_f / T per demonstration, whether (and at which iteration)
    every one became free, and why training stopped."""
    fractions = [round(float(f), 4) for f in free_fraction]
    complete = bool(fractions) and min(fractions) >= 1.0
    at = next((int(r["it"]) for r in curves if r.get("curriculum/free_fraction", 0.0) >= 1.0 - 1e-9), None)
    if not config.curriculum.enabled:
        stopped = "iterations"  # all free from the start
    elif iterations > config.iterations:
        stopped = "curriculum complete" if complete else "extra iterations spent"
    else:
        stopped = "iterations"
    return {"enabled": config.curriculum.enabled, "free_fraction": fractions, "complete": complete,
            "complete_at_iteration": at if config.curriculum.enabled else 0, "stopped_by": stopped}


def last_checkpoint(run: RunFolder) -> tuple[int, Path | None, dict | None]:
    """(iterations done, latest checkpoint, its environment state) of a run folder; (0, None, None) before the
    first checkpoint."""
    ckpts = run.checkpoints()
    if not ckpts:
        return 0, None, None
    it, checkpoint = ckpts[-1]
    state_path = RunFolder.env_state_path(checkpoint)
    state = json.loads(state_path.read_text()) if state_path.is_file() else None
    return it + 1, checkpoint, state


def iterations_left(run: RunFolder, config: TeacherConfig) -> int:
    """How many more iterations ``config`` asks of the run in ``run`` (0: finished): up to ``iterations``, then,
    while its curriculum is unfinished, up to ``iterations + curriculum.extra_iterations``."""
    if not run.exists():
        return config.iterations
    done, _, state = last_checkpoint(run)
    if done < config.iterations:
        return config.iterations - done
    limit = config.iterations + (config.curriculum.extra_iterations if config.curriculum.enabled else 0)
    if state is not None and not curriculum_done(state) and done < limit:
        return limit - done
    return 0


def _resume_point(run: RunFolder) -> tuple[int, Path | None]:
    """(iterations done, checkpoint) of a run to resume: its latest checkpoint, or a fresh start in the same folder
    when it was stopped before its first one. Curve rows after the checkpoint (logged before an interruption)
    are dropped, so the resumed iterations are not counted twice."""
    done, checkpoint, _ = last_checkpoint(run)
    rows = [r for r in run.curves() if int(r["it"]) < done]
    if run.curves_path.is_file():
        run.curves_path.write_text("".join(dumps(r) + "\n" for r in rows))
    return done, checkpoint


def train(spec: HandSpec, data: TeacherData, config: TeacherConfig, out: str | Path, *, resume: bool = False,
          progress: Callable[[IterationReport], None] | None = None) -> TrainResult:
    """Train (or resume) the teacher on ``data`` into the run folder ``out``."""
    from rsl_rl.runners import OnPolicyRunner

    from t2r_toolkit.teacher.plots import curves_png

    run = RunFolder(out)
    if resume:
        run.manifest()  # a run folder (RunError otherwise)
        done, checkpoint = _resume_point(run)
    else:
        _check_new(run)
        run.path.mkdir(parents=True, exist_ok=True)
        run.write_manifest(new_manifest(data, config))
        data.save(run.data_path)
        done, checkpoint = 0, None
    state = json.loads(RunFolder.env_state_path(checkpoint).read_text()) if checkpoint is not None else None
    limit = config.iterations + (config.curriculum.extra_iterations if config.curriculum.enabled else 0)
    extending = done >= config.iterations and state is not None and not curriculum_done(state) and done < limit
    remaining = config.iterations - done
    if remaining <= 0 and not extending:
        raise RunError(f"{run.path} has already trained {done} iterations (settings ask for {config.iterations}"
                       + (", the curriculum is complete" if state is not None and curriculum_done(state) else "")
                       + f"): pass --iterations N with N > {done} to train on")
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
            env.load_state_dict(state)
            steps0 = env.steps
            runner.current_learning_iteration = done  # rsl-rl would repeat the saved iteration's index
        else:
            start_at_reference(runner.alg.actor)
        RunWriter.bind(run.path, env, progress, done, max(config.iterations, done + 1))
        try:
            if remaining > 0:
                runner.learn(remaining, init_at_random_ep_len=config.env.random_start)
                runner.current_learning_iteration += 1
            while not env.curriculum.done and runner.current_learning_iteration < limit:
                # the curriculum is unfinished: on, one checkpoint interval at a time
                chunk = min(config.ppo.save_interval, limit - runner.current_learning_iteration)
                RunWriter.bind(run.path, env, progress, done, runner.current_learning_iteration + chunk)
                runner.learn(chunk, init_at_random_ep_len=False)
                runner.current_learning_iteration += 1
        except KeyboardInterrupt:
            last = RunWriter.completed(run.path)
            if last >= done:  # keep what this call trained (an iteration cut short is not saved)
                runner.save(str(run.path / f"model_{last}.pt"))
            raise
        finally:
            RunWriter.unbind(run.path)
    wall = time.monotonic() - t0
    curves = run.curves()
    ckpts = run.checkpoints()
    total = ckpts[-1][0] + 1
    manifest = run.manifest()
    progress_ = manifest["progress"]
    progress_["wall_s"] = round(float(progress_.get("wall_s", 0.0)) + wall, 2)
    progress_["curriculum"] = curriculum_progress(env.curriculum.fraction, curves, config, total)
    run.write_manifest(manifest)
    curves_png(run.png_path, {f"{data.object} ({config.preset})": curves},
               title=f"teacher {data.task}/{data.object} on {data.hand}: reward terms per step, mean over envs")
    return TrainResult(run=run.path, object=data.object, iterations=total, checkpoint=ckpts[-1][1],
                       last=curves[-1] if curves else {}, wall_s=wall, env_steps=(env.steps - steps0) * env.num_envs,
                       free_fraction=tuple(progress_["curriculum"]["free_fraction"]),
                       stopped_by=progress_["curriculum"]["stopped_by"])
