"""``t2r export``: demonstrations as robot-ready datasets (``docs/export.md``)."""

from __future__ import annotations

import os
import sys
from pathlib import Path
from typing import Annotated

import typer

from t2r_toolkit.cli.hands import ALLOW_OUTSIDE_HELP, get_hand_spec

app = typer.Typer(help="Turn demonstrations into robot-ready datasets.", no_args_is_help=True)


@app.command("lerobot")
def lerobot(
    demos: Annotated[list[Path], typer.Argument(help="Demonstration files (.mcap).")],
    hand: Annotated[str, typer.Option("--hand", help="Hand name or alias (t2r hands list), or a hand file (.toml).")],
    out: Annotated[Path, typer.Option("--out", help="The dataset folder (created; with --append: extended).")],
    retargeter: Annotated[str, typer.Option("--retargeter", help="Any registered retargeter: kinematic, "
                                            "kinematic:contact, teacher:RUN, a plugin's.")] = "kinematic:contact",
    fps: Annotated[int, typer.Option("--fps", min=1, help="Frames per second of the episodes [Hz].")] = 30,
    video: Annotated[bool, typer.Option("--video/--no-video", help="Render and encode robot frames.")] = True,
    width: Annotated[int, typer.Option("--width", min=16, help="Width of the rendered frames [px].")] = 320,
    mode: Annotated[str, typer.Option("--mode", help="tracked (the object on its tracked pose) or free "
                                      "(the object by physics).")] = "tracked",
    append: Annotated[bool, typer.Option("--append", help="Add episodes to an existing dataset with the same "
                                         "features.")] = False,
    processor: Annotated[str, typer.Option("--processor", help="Frame processor for recordings with their own "
                                           "camera: classical, a plugin's, or none (the rendered robot frames).")
                         ] = "classical",
    ray: Annotated[str | None, typer.Option("--ray", help="Make every DEMO's episode as a Ray task on the cluster "
                                                          "at this address (auto: the running one; local: start "
                                                          "one here); the dataset is written here, in DEMO order. "
                                                          "Needs the ray extra.")] = None,
    allow_outside: Annotated[bool, typer.Option("--allow-outside", help=ALLOW_OUTSIDE_HELP)] = False,
) -> None:
    """Retarget, simulate and render demonstrations as a LeRobot v3.0 dataset: the robot's joints and base pose,
    its tactile forces and contacts, the object pose, the retargeter's targets as actions, rendered robot frames,
    and the human streams as provenance."""
    from rich.console import Console
    from rich.progress import BarColumn, Progress, TaskProgressColumn, TextColumn, TimeRemainingColumn

    from t2r_toolkit.errors import T2RError
    from t2r_toolkit.export.lerobot import ExportOptions, export_lerobot
    from t2r_toolkit.export.render import TryOSMesa

    if mode not in ("tracked", "free"):
        raise T2RError(f"--mode {mode!r}: expected tracked or free")
    if ray is not None:
        from t2r_toolkit.cluster import require_ray

        require_ray()  # before any demonstration is read
    spec = get_hand_spec(hand, allow_outside=allow_outside)
    options = ExportOptions(retargeter=retargeter, fps=fps, video=video, width=width, mode=mode, append=append,
                            processor=processor)
    console = Console(stderr=True)
    columns = (TextColumn(f"[{{task.fields[number]}}/{len(demos)}] {{task.description}}"), BarColumn(),
               TaskProgressColumn(), TimeRemainingColumn())
    with Progress(*columns, console=console, transient=True, disable=not console.is_terminal) as bar:
        tasks: dict[int, int] = {}

        def report(number: int, name: str, done: int, total: int) -> None:
            """Frames retargeted, then simulated (and rendered), of demonstration ``number``."""
            if number not in tasks:
                if not console.is_terminal:
                    print(f"[{number}/{len(demos)}] {name}", file=sys.stderr, flush=True)
                tasks[number] = bar.add_task(name, total=total, number=number)
            bar.update(tasks[number], completed=done)

        try:
            summary = export_lerobot(demos, spec, out, options, progress=report, ray=ray,
                                     say=lambda text: console.print(text, markup=False, highlight=False))
        except TryOSMesa:
            _again_with_osmesa("lerobot")
    typer.echo(f"{summary.root}: {_count(summary.episodes, 'episode')}, {_count(summary.frames, 'frame')} added "
               f"({_count(summary.total_episodes, 'episode')}, {_count(summary.total_frames, 'frame')} in all) in "
               f"{summary.seconds:.1f} s, {summary.real_time_factor:.1f}x real time")


@app.command("foxglove")
def foxglove(
    demos: Annotated[list[Path], typer.Argument(help="Demonstration files (.mcap).")],
    hand: Annotated[str, typer.Option("--hand", help="Hand name or alias (t2r hands list), or a hand file (.toml).")],
    out: Annotated[Path, typer.Option("--out", help="Folder for the companions (DEMO.foxglove.mcap).")],
    retargeter: Annotated[str, typer.Option("--retargeter", help="Any registered retargeter.")] = "kinematic:contact",
    fps: Annotated[int, typer.Option("--fps", min=1, help="Frames per second [Hz].")] = 30,
    video: Annotated[bool, typer.Option("--video/--no-video", help="Render the robot frames.")] = True,
    width: Annotated[int, typer.Option("--width", min=16, help="Width of the rendered frames [px].")] = 320,
    mode: Annotated[str, typer.Option("--mode", help="tracked or free (as t2r export lerobot).")] = "tracked",
    allow_outside: Annotated[bool, typer.Option("--allow-outside", help=ALLOW_OUTSIDE_HELP)] = False,
) -> None:
    """Write a companion MCAP per demonstration in Foxglove's schemas: frame transforms of the wrist, keypoints and
    object, the simulated robot hand's geoms coloured by contact, the human hand, rendered and recorded images."""
    from t2r_toolkit.errors import T2RError
    from t2r_toolkit.export.foxglove import FoxgloveOptions, export_foxglove
    from t2r_toolkit.export.render import TryOSMesa

    if mode not in ("tracked", "free"):
        raise T2RError(f"--mode {mode!r}: expected tracked or free")
    spec = get_hand_spec(hand, allow_outside=allow_outside)
    options = FoxgloveOptions(retargeter=retargeter, fps=fps, video=video, width=width, mode=mode)
    for demo in demos:  # every file before the first is read
        if not demo.is_file():
            raise T2RError(f"{demo}: no such demonstration file")
    for number, demo in enumerate(demos, 1):
        if not sys.stderr.isatty():
            print(f"[{number}/{len(demos)}] {demo}", file=sys.stderr, flush=True)
        try:
            summary = export_foxglove(demo, spec, out, options)
        except TryOSMesa:
            _again_with_osmesa("foxglove")
        topics = ", ".join(f"{topic} {n}" for topic, n in summary.messages.items())
        typer.echo(f"{summary.path}: {_count(summary.frames, 'frame')} in {summary.seconds:.1f} s ({topics})")


def _again_with_osmesa(command: str) -> None:
    """EGL failed before anything was read or written; OSMesa needs a process that never loaded EGL's libraries.
    Called while `TryOSMesa` is handled."""
    if command not in sys.argv:  # called as a function with other arguments: say what to do instead
        raise  # noqa: PLE0704 - the TryOSMesa being handled
    os.execve(sys.executable, [sys.executable, "-m", "t2r_toolkit", *sys.argv[1:]], {**os.environ, "MUJOCO_GL": "osmesa"})


def _count(n: int, word: str) -> str:
    return f"{n} {word}{'' if n == 1 else 's'}"
