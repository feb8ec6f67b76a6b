"""``t2r teach``: train one RL teacher (tactile-guided residual PPO) on a folder of demonstrations of one object.

    t2r teach --hand leap --task pick --demos demos/pick_cube --out runs/pick_cube --preset cpu
    t2r teach --hand leap --task pick --demos demos/pick_cube --out runs/pick_cube --preset cpu --resume \
        --iterations 600

Progress on stderr (rich bars on a terminal: the demonstrations' retargeting, then the iterations with their
rewards; a line every few seconds in a pipe); at the end one summary line on stdout, the run folder holding
checkpoints, ``manifest.json``, ``curves.jsonl`` and ``rewards.png``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer


def _iteration_info(report) -> str:
    """The reward terms, the curriculum's free fraction and the pace of one PPO iteration."""
    s, nan = report.scalars, float("nan")
    eta = report.seconds_per_iteration * (report.total - report.iteration - 1)
    return (f"reward {s.get('reward/total', nan):+.3f} = object {s.get('reward/object', nan):+.3f} tactile "
            f"{s.get('reward/tactile', nan):+.3f} action {s.get('reward/action', nan):+.3f} | T_f "
            f"{100 * s.get('curriculum/free_fraction', 0):.0f}% | {report.seconds_per_iteration:.1f} s/it, "
            f"ETA {eta / 60:.1f} min")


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
    from t2r_toolkit.cli.progress import Progress
    from t2r_toolkit.plugins import get_plugins
    from t2r_toolkit.teacher.config import preset as make_preset
    from t2r_toolkit.teacher.train import teach as run_teach

    spec = get_plugins().hands.get(hand)
    get_plugins()["tasks"].get(task)
    config = make_preset(preset, no_tactile=no_tactile, no_curriculum=no_curriculum, iterations=iterations, seed=seed,
                         reference=reference)
    with Progress(unit="frames") as bars:
        def on_iteration(report) -> None:
            bars.task("PPO", unit="iterations").update(report.iteration + 1, report.total, _iteration_info(report))

        def on_data(name: str, done: int, total: int) -> None:
            bars.task(f"retargeting {name}").update(done, total)

        result = run_teach(spec, demos, out=out, config=config, task=task, object=object_name, resume=resume,
                           progress=on_iteration, data_progress=on_data)
    last = result.last
    typer.echo(f"teacher {task}/{result.object} on {spec.name}: {result.iterations} iterations, "
               f"{result.env_steps} env steps in {result.wall_s:.0f} s; "
               f"last reward {last.get('reward/total', float('nan')):+.3f}"
               f"; checkpoint {result.checkpoint}")
