"""``t2r demo synth``: synthesize demonstrations with the simulated demonstrator (no hardware needed).

    t2r demo synth --task pick --style pinch --seed 1 --count 3 --out demos/

writes ``demos/<task>_<object>_<style>_<seed>.mcap`` for seeds 1, 2, 3, shows progress on stderr (seconds
simulated, attempt, phase) and prints one line per demonstration (completion, assistance, duration). Unknown task,
object or style names are errors (exit 2) listing the valid ones; a demonstration the scripted human could not
complete in its attempts is reported and the command exits 1 after the others.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Annotated

import typer

from t2r_toolkit.errors import T2RError


def _assist_text(a: dict) -> str:
    if not a.get("fraction_assisted"):
        return "assistance none"
    return (f"assistance {100 * a['fraction_assisted']:.0f}% of steps, force mean {a['mean_force_n']:.2f} N / "
            f"max {a['max_force_n']:.2f} N, torque max {1000 * a['max_torque_nm']:.0f} mN m")


def synth(
    task: Annotated[str, typer.Option("--task", help="The task to demonstrate (t2r tasks list).")],
    out: Annotated[Path, typer.Option("--out", help="Folder for the demonstration files.")],
    object: Annotated[str | None, typer.Option("--object", help="The task's object (default: its first).")] = None,
    style: Annotated[str | None, typer.Option("--style", help="Grasp style: pinch, tripod or power, as the "
                                                               "task's script has them (default: its first).")] = None,
    seed: Annotated[int, typer.Option("--seed", help="Scene and person seed of the first demonstration.")] = 0,
    count: Annotated[int, typer.Option("--count", min=1, help="Demonstrations, seeds SEED..SEED+COUNT-1.")] = 1,
    speed: Annotated[str, typer.Option("--speed", help="The person's pace: slow, normal or fast.")] = "normal",
    side: Annotated[str, typer.Option("--side", help="Hand: right or left.")] = "right",
    config: Annotated[Path | None, typer.Option("--config", help="A TOML file of synthesizer settings "
                                                                   "(rates, noise, retries, assistance).")] = None,
    camera: Annotated[bool, typer.Option("--camera", help="Also record the task camera's view (rendered): "
                                                          "/camera/camera/image, as a real camera's.")] = False,
) -> None:
    """Synthesize demonstrations of TASK performed by a simulated person wearing the gloves."""
    from t2r_toolkit.cli.progress import Progress
    from t2r_toolkit.synth import SynthConfig, SynthesisError, demo_filename, load_synth_config, synthesize
    from t2r_toolkit.synth.runner import resolve

    cfg = load_synth_config(config) if config is not None else SynthConfig()
    if camera:
        cfg = cfg.model_copy(update={"camera": cfg.camera.model_copy(update={"enabled": True})})
    _, object_name, style_name, _ = resolve(task, object, style, speed, cfg)  # bad names fail here, exit 2
    if side not in ("right", "left"):
        raise T2RError(f"unknown hand side {side!r}; expected 'right' or 'left'")
    out.mkdir(parents=True, exist_ok=True)
    failed = 0
    for s in range(seed, seed + count):
        name = demo_filename(task, object_name, style_name, s)
        t0 = time.perf_counter()
        try:
            with Progress(name, unit="s simulated") as progress:
                r = synthesize(task, object=object_name, style=style_name, seed=s, speed=speed, side=side,
                               config=cfg, path=out / name,
                               progress=lambda attempt, t, phase, p=progress: p.update(int(t), None,
                                                                                       f"attempt {attempt}, {phase}"))
        except SynthesisError as exc:
            typer.echo(f"{name}: FAILED: {exc}")
            failed += 1
            continue
        tries = "1 attempt" if r.attempts == 1 else f"{r.attempts} attempts"
        typer.echo(f"{out / name}: completion {100 * r.completion:.0f}%, {_assist_text(r.assistance)}, "
                   f"duration {r.duration_s:.2f} s ({tries}, {time.perf_counter() - t0:.1f} s wall)")
    if failed:
        raise typer.Exit(1)
