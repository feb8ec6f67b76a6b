"""``t2r distill``: distil a hand's teachers (a ``teachers.json`` from ``t2r teach --fleet``) into one real-time
student retargeter.

    t2r distill --hand leap --teachers runs/leap_four_tasks/teachers.json --out runs/student --preset cpu
    t2r distill ... --out runs/student --resume          # continue an interrupted run from its last epoch
    t2r eval demos/... --hand leap --retargeter student:runs/student --mode free
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from t2r_toolkit.errors import T2RError


def distill(
    hand: Annotated[str, typer.Option("--hand", help="Registered hand name or alias.")],
    teachers: Annotated[Path, typer.Option("--teachers", help="The teachers manifest (teachers.json) of "
                                                              "`t2r teach --fleet`: their selected checkpoints.")],
    out: Annotated[Path, typer.Option("--out", help="Run folder (created; must be new unless --resume).")],
    preset: Annotated[str, typer.Option("--preset", help="cpu (minutes on a CPU), paper (the paper's schedule, "
                                                         "longer) or tiny (smoke runs).")] = "cpu",
    seed: Annotated[int, typer.Option("--seed", help="Training seed (data noise, initialisation, batches).")] = 0,
    no_geometry: Annotated[bool, typer.Option("--no-geometry", help="Ablation: no object geometry feature.")]
    = False,
    no_contact_head: Annotated[bool, typer.Option("--no-contact-head", help="Ablation: no contact supervision.")]
    = False,
    finetune_geometry: Annotated[bool, typer.Option("--finetune-geometry", help="Train the pretrained PointNet with "
                                                                                 "the student (default: frozen).")]
    = False,
    pretrain: Annotated[bool, typer.Option("--pretrain", help="Pretrain a new PointNet in the run instead of the "
                                                              "shipped one.")] = False,
    data: Annotated[Path | None, typer.Option("--data", help="Reuse another run's student_data.npz (the same "
                                                             "teachers): train more seeds on one dataset.")] = None,
    resume: Annotated[bool, typer.Option("--resume", help="Continue the run in --out from its last epoch.")] = False,
) -> None:
    """Distil the teachers of one hand into a causal student: teacher rollouts with paired noise, a pretrained
    PointNet geometry feature, a causal Transformer with joint and contact heads, early stopping on the held-out
    demonstrations."""
    from t2r_toolkit.cli.progress import Progress
    from t2r_toolkit.distill.config import student_preset
    from t2r_toolkit.distill.train import distill as run_distill
    from t2r_toolkit.plugins import get_plugins

    spec = get_plugins().hands.get(hand)
    if not teachers.is_file():
        raise T2RError(f"{teachers}: no teachers manifest (train a fleet with `t2r teach --fleet FLEET.toml`)")
    config = student_preset(preset, seed=seed, geometry=not no_geometry, contact_head=not no_contact_head,
                            finetune_geometry=finetune_geometry)
    if pretrain:
        config = config.changed(pretrain="primitives")
    bars = Progress(unit="rollouts")

    def on_epoch(report) -> None:
        bars.task("training", unit="epochs").update(report.epoch, report.max_epochs,
                                                    f"train {report.train_loss:.4f} val {report.val_loss:.4f} "
                                                    f"(best epoch {report.best_epoch})")

    try:
        path = run_distill(spec, teachers, out=out, config=config, resume=resume, data=data,
                           progress=lambda stage, done, total: bars.task(stage).update(done, total),
                           epoch_progress=on_epoch)
    finally:
        bars.close()
    import json

    progress = json.loads((out / "manifest.json").read_text())["progress"]
    typer.echo(f"student for {spec.name}: {progress['epoch']} epochs ({progress['stopped_by']}), best epoch "
               f"{progress['best_epoch'] + 1} (validation loss {progress['best_val']:.4f}) in {progress['wall_s']:.0f} s;"
               f" {path}  ->  --retargeter student:{out}")
