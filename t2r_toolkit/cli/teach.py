"""``t2r teach``: train one RL teacher (tactile-guided residual PPO) on a folder of demonstrations of one object.

    t2r teach --hand leap --task pick --demos demos/pick_cube --out runs/pick_cube --preset cpu
    t2r teach --hand leap --task pick --demos demos/pick_cube --out runs/pick_cube --preset cpu --resume \
        --iterations 600

Progress on stderr (one updating line on a terminal, a line every few seconds in a pipe); at the end one summary
line on stdout, the run folder holding checkpoints, ``manifest.json``, ``curves.jsonl`` and ``rewards.png``.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path
from typing import Annotated

import typer

PIPE_INTERVAL_S = 10.0
"""Seconds between progress lines when stderr is not a terminal."""


class _Progress:
    def __init__(self):
        self.tty = sys.stderr.isatty()
        self.shown = -1e9
        self.data_shown = -1e9

    def data(self, name: str, done: int, total: int) -> None:
        now = time.monotonic()
        if done == total or now - self.data_shown > 1.0:
            self.data_shown = now
            text = f"retargeting {name}: {done}/{total} frames"
            sys.stderr.write("\r" + text + "\033[K" if self.tty else text + "\n")
            if done == total and self.tty:
                sys.stderr.write("\n")
            sys.stderr.flush()

    def __call__(self, report) -> None:
        s, done, total = report.scalars, report.iteration + 1, report.total
        width = 24
        filled = int(width * done / total)
        bar = "#" * filled + "-" * (width - filled)
        eta = report.seconds_per_iteration * (total - done)
        nan = float("nan")
        line = (f"it {done}/{total} [{bar}] reward {s.get('reward/total', nan):+.3f} = object "
                f"{s.get('reward/object', nan):+.3f} tactile {s.get('reward/tactile', nan):+.3f} "
                f"action {s.get('reward/action', nan):+.3f} | T_f {100 * s.get('curriculum/free_fraction', 0):.0f}% "
                f"| {report.seconds_per_iteration:.1f} s/it, ETA {eta / 60:.1f} min")
        now = time.monotonic()
        if self.tty:
            sys.stderr.write("\r" + line + "\033[K" + ("\n" if done == total else ""))
        elif done == total or now - self.shown >= PIPE_INTERVAL_S:
            sys.stderr.write(line + "\n")
            self.shown = now
        sys.stderr.flush()


def teach(
    hand: Annotated[str, typer.Option("--hand", help="Registered hand name or alias.")],
    task: Annotated[str, typer.Option("--task", help="The demonstrations' task (t2r tasks list).")],
    demos: Annotated[Path, typer.Option("--demos", help="Folder of demonstrations (*.mcap) of one object.")],
    out: Annotated[Path, typer.Option("--out", help="Run folder (created; must be new unless --resume).")],
    preset: Annotated[str, typer.Option("--preset", help="paper (the paper's PPO settings, a GPU-scale job), cpu "
                                                         "(learns on a laptop CPU) or tiny (smoke runs).")] = "paper",
    no_tactile: Annotated[bool, typer.Option("--no-tactile", help="Ablation: no tactile reward (λ2 = 0).")] = False,
    no_curriculum: Annotated[bool, typer.Option("--no-curriculum", help="Ablation: free dynamics from the start.")]
    = False,
    iterations: Annotated[int | None, typer.Option("--iterations", min=1, help="PPO iterations in total "
                                                                                "(default: the preset's).")] = None,
    object_name: Annotated[str | None, typer.Option("--object", help="Train on this object only "
                                                                      "(default: the demonstrations' one).")] = None,
    seed: Annotated[int | None, typer.Option("--seed", help="Training seed (default: the preset's).")] = None,
    reference: Annotated[str, typer.Option("--reference", help="The retargeter the residual is added to: "
                                                               "kinematic:contact (object-aware: tips the human "
                                                               "holds on the object are put on it) or kinematic "
                                                               "(the hand motion alone).")] = "kinematic:contact",
    resume: Annotated[bool, typer.Option("--resume", help="Continue the run in --out from its last checkpoint.")]
    = False,
) -> None:
    """Train an object-specific teacher: residual PPO on the kinematic reference, rewarded for the demonstrated object
    motion and the human's contacts, with the guided-to-free dynamics curriculum."""
    from t2r_toolkit.plugins import get_plugins
    from t2r_toolkit.teacher.config import preset as make_preset
    from t2r_toolkit.teacher.train import teach as run_teach

    spec = get_plugins().hands.get(hand)
    get_plugins()["tasks"].get(task)
    config = make_preset(preset, no_tactile=no_tactile, no_curriculum=no_curriculum, iterations=iterations, seed=seed,
                         reference=reference)
    progress = _Progress()
    result = run_teach(spec, demos, out=out, config=config, task=task, object=object_name, resume=resume,
                       progress=progress, data_progress=progress.data)
    last = result.last
    typer.echo(f"teacher {task}/{result.object} on {spec.name}: {result.iterations} iterations, "
               f"{result.env_steps} env steps in {result.wall_s:.0f} s; "
               f"last reward {last.get('reward/total', float('nan')):+.3f}"
               f"; checkpoint {result.checkpoint}")
