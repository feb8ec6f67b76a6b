"""``t2r teach``: train one RL teacher (tactile-guided residual PPO) on a folder of demonstrations of one object, or
a fleet of them from a TOML file.

    t2r teach --hand leap --task pick --demos demos/pick_cube --out runs/pick_cube --preset cpu
    t2r teach --hand leap --task pick --demos demos/pick_cube --out runs/pick_cube --preset cpu --resume \
        --iterations 600
    t2r teach ... --held-out demos/pick_cube_held_out          # then select a checkpoint by object tracking
    t2r teach --fleet benchmarks/fleets/leap_four_tasks.toml    # every run in turn; resumable; teachers.json
    t2r teach --fleet benchmarks/fleets/leap_four_tasks.toml --ray auto   # every run a Ray task (docs/scale.md)

Without ``--preset`` a machine without a GPU gets ``cpu`` (the ``paper`` preset takes days on a CPU), and says so.
Progress on stderr (rich bars on a terminal: the demonstrations' retargeting, then the iterations with their
rewards; a line every few seconds in a pipe); at the end one summary line per teacher on stdout, the run folder holding checkpoints, ``manifest.json``, ``curves.jsonl`` and ``rewards.png``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from t2r_toolkit.errors import T2RError


def default_preset() -> tuple[str, str]:
    """(preset, why): ``paper`` where torch sees a GPU, else ``cpu``."""
    import torch

    if torch.cuda.is_available():
        return "paper", f"a GPU ({torch.cuda.get_device_name(0)}): using the paper preset"
    return "cpu", ("no GPU (torch.cuda.is_available() is False): using the cpu preset; --preset paper for the "
                   "paper's settings (days on a CPU)")


def _iteration_info(report) -> str:
    """The reward terms, the curriculum's free fraction and the pace of one PPO iteration."""
    s, nan = report.scalars, float("nan")
    eta = report.seconds_per_iteration * (report.total - report.iteration - 1)
    return (f"reward {s.get('reward/total', nan):+.3f} = object {s.get('reward/object', nan):+.3f} tactile "
            f"{s.get('reward/tactile', nan):+.3f} action {s.get('reward/action', nan):+.3f} | T_f "
            f"{100 * s.get('curriculum/free_fraction', 0):.0f}% | {report.seconds_per_iteration:.1f} s/it, "
            f"ETA {eta / 60:.1f} min")


class _Display:
    """The callbacks of `teach`, the selection and a fleet, on `t2r_toolkit.cli.progress.Progress` bars (a fresh
    set per fleet run)."""

    def __init__(self):
        from t2r_toolkit.cli.progress import Progress

        self._make = lambda: Progress(unit="frames")
        self.bars = self._make()

    def say(self, text: str) -> None:
        self.bars.console.print(text, markup=False, highlight=False, soft_wrap=True)

    def close(self) -> None:
        self.bars.close()

    def iteration(self, report) -> None:
        self.bars.task("PPO", unit="iterations").update(report.iteration + 1, report.total, _iteration_info(report))

    def data(self, name: str, done: int, total: int) -> None:
        self.bars.task(f"retargeting {name}").update(done, total)

    def selecting(self, done: int, total: int) -> None:
        self.bars.task("selecting on the held-out demonstrations", unit="checkpoints").update(done, total)

    # -- a fleet (`t2r_toolkit.teacher.fleet.FleetProgress`) -----------------------------------------------------
    def run_started(self, index: int, total: int, run, status: str) -> None:
        self.bars.close()
        self.bars = self._make()
        what = {"new": "training", "interrupted": "resuming from its last checkpoint",
                "finished": "trained already, skipped"}[status]
        self.say(f"[{index + 1}/{total}] {run.label} ({run.hand}, {run.task}/{run.object}, preset {run.preset}, "
                 f"seed {run.seed}): {what}")

    def run_finished(self, index: int, total: int, run, entry: dict) -> None:
        self.bars.task("fleet", unit="runs").update(index + 1, total)
        self.bars.close()


def _summary(entry: dict, checkpoint: Path) -> str:
    """One line per teacher of a fleet: its selected checkpoint (``checkpoint``, the path to show), where its
    curriculum stopped, the selection's score."""
    sel, tr = entry["selection"], entry["training"]
    fractions = tr.get("free_fraction") or []
    t_f = f"T_f/T {min(fractions):.2f}-{max(fractions):.2f}" if fractions else "T_f/T ?"
    return (f"teacher {entry['task']}/{entry['object']} on {entry['hand']}: {checkpoint} (iteration "
            f"{entry['iteration']} of {tr['iterations']}; {t_f}, {tr.get('stopped_by')}), selected by {sel['metric']} "
            f"{sel['value']:.3f} ({sel['position_error_mm']:.1f} mm, {sel['rotation_error_deg']:.1f} deg) on "
            f"{len(entry['held_out'])} held-out demonstration(s)")


def _fleet(fleet_path: Path, given: dict[str, object], ray: str | None, retries: int) -> None:
    from t2r_toolkit.teacher.fleet import load_fleet, train_fleet

    used = [name for name, value in given.items() if value not in (None, False)]
    if used:
        raise T2RError(f"--fleet trains the runs its file lists; {', '.join(used)} cannot be combined with it "
                       "(set them per run in the file)")
    fleet = load_fleet(fleet_path)
    failed = []
    if ray is not None:
        entries, failed = _fleet_on_ray(fleet, ray, retries)
    else:
        progress = _Display()
        try:
            entries = train_fleet(fleet, progress=progress)
        finally:
            progress.close()
    for entry in entries:  # checkpoints as paths from here (teachers.json has them relative to itself)
        checkpoint = (fleet.manifest_path.parent / entry["checkpoint"]).resolve()
        try:
            checkpoint = checkpoint.relative_to(Path.cwd().resolve())
        except ValueError:
            pass
        typer.echo(_summary(entry, checkpoint))
    typer.echo(f"teachers: {fleet.manifest_path}")
    if failed:
        typer.echo(f"error: {len(failed)} of {len(fleet.runs)} fleet runs failed: "
                   + "; ".join(f"{f.label} ({f.attempts} attempt(s)): {f.error}" for f in failed), err=True)
        raise typer.Exit(1)


def _fleet_on_ray(fleet, address: str, retries: int):
    from t2r_toolkit.cluster import require_ray

    require_ray()
    from t2r_toolkit.teacher.fleet_ray import train_fleet_ray

    outcome = train_fleet_ray(fleet, address=address, max_retries=retries, say=lambda text: typer.echo(text, err=True))
    return outcome.entries, outcome.failed


def teach(
    hand: Annotated[str | None, typer.Option("--hand", help="Registered hand name or alias.")] = None,
    task: Annotated[str | None, typer.Option("--task", help="The demonstrations' task (t2r tasks list).")] = None,
    demos: Annotated[Path | None, typer.Option("--demos", help="Folder of demonstrations (*.mcap) of one object.")]
    = None,
    out: Annotated[Path | None, typer.Option("--out", help="Run folder (created; must be new unless --resume).")]
    = None,
    preset: Annotated[str | None, typer.Option("--preset", help="paper (the paper's PPO settings, a GPU-scale job), "
                                                                "cpu (learns on a laptop CPU) or tiny (smoke runs); "
                                                                "default: paper with a GPU, else cpu.")] = None,
    no_tactile: Annotated[bool, typer.Option("--no-tactile", help="Ablation: no tactile reward (λ2 = 0).")] = False,
    no_curriculum: Annotated[bool, typer.Option("--no-curriculum", help="Ablation: free dynamics from the start.")]
    = False,
    iterations: Annotated[int | None, typer.Option("--iterations", min=1, help="PPO iterations in total "
                                                                                "(default: the preset's).")] = None,
    until_free: Annotated[int | None, typer.Option("--until-free", min=0, help="After --iterations, train on while "
                                                                                "the curriculum is unfinished, for at "
                                                                                "most this many more iterations.")]
    = None,
    object_name: Annotated[str | None, typer.Option("--object", help="Train on this object only "
                                                                      "(default: the demonstrations' one).")] = None,
    seed: Annotated[int | None, typer.Option("--seed", help="Training seed (default: the preset's).")] = None,
    reference: Annotated[str, typer.Option("--reference", help="The retargeter the residual is added to: "
                                                               "kinematic:contact (object-aware: tips the human "
                                                               "holds on the object are put on it) or kinematic "
                                                               "(the hand motion alone).")] = "kinematic:contact",
    resume: Annotated[bool, typer.Option("--resume", help="Continue the run in --out from its last checkpoint.")]
    = False,
    held_out: Annotated[Path | None, typer.Option("--held-out", help="Demonstrations of the same object, not trained "
                                                                     "on: select a checkpoint on them by object "
                                                                     "tracking (RUN/selection.json).")] = None,
    fleet: Annotated[Path | None, typer.Option("--fleet", help="A fleet file (TOML): train its runs in turn "
                                                               "(finished ones skipped, interrupted ones resumed) "
                                                               "and write teachers.json.")] = None,
    ray: Annotated[str | None, typer.Option("--ray", help="With --fleet: every run a Ray task, on the cluster at "
                                                          "this address (auto: the running one, `ray start --head`; "
                                                          "local: start one here). Needs the ray extra.")] = None,
    retries: Annotated[int, typer.Option("--retries", min=0, help="With --ray: submit a failed run this many more "
                                                                  "times (each resumes from its last checkpoint).")]
    = 2,
    backend: Annotated[str | None, typer.Option("--backend", help="The physics: mujoco (C MuJoCo on CPU threads) or "
                                                                  "warp (MuJoCo Warp's worlds on a GPU; the warp "
                                                                  "extra). Default: mujoco.")] = None,
) -> None:
    """Train an object-specific teacher: residual PPO on the kinematic reference, rewarded for the demonstrated object
    motion and the human's contacts, with the guided-to-free dynamics curriculum."""
    if fleet is not None:
        _fleet(fleet, {"--hand": hand, "--task": task, "--demos": demos, "--out": out, "--preset": preset,
                       "--no-tactile": no_tactile, "--no-curriculum": no_curriculum, "--iterations": iterations,
                       "--until-free": until_free, "--object": object_name, "--seed": seed, "--resume": resume,
                       "--held-out": held_out, "--backend": backend,
                       "--reference": None if reference == "kinematic:contact" else reference}, ray, retries)
        return
    if ray is not None:
        raise T2RError("--ray runs a fleet's runs as Ray tasks: give it with --fleet FLEET.toml")
    missing = [name for name, value in (("--hand", hand), ("--task", task), ("--demos", demos), ("--out", out))
               if value is None]
    if missing:
        raise T2RError(f"t2r teach needs {', '.join(missing)} (or --fleet FLEET.toml)")
    from t2r_toolkit.plugins import get_plugins
    from t2r_toolkit.teacher.config import preset as make_preset
    from t2r_toolkit.teacher.train import teach as run_teach

    if backend not in (None, "mujoco", "warp"):
        raise T2RError(f"--backend {backend!r}: expected mujoco or warp")
    if backend == "warp":  # before the demonstrations are retargeted: minutes wasted otherwise
        from t2r_toolkit.teacher.physics_warp import cuda_device, require_warp

        cuda_device(require_warp())
    spec = get_plugins().hands.get(hand)
    get_plugins()["tasks"].get(task)
    progress = _Display()
    if preset is None:
        preset, why = default_preset()
        progress.say(why)
    config = make_preset(preset, no_tactile=no_tactile, no_curriculum=no_curriculum, iterations=iterations, seed=seed,
                         reference=reference)
    if until_free is not None:
        config = config.changed(curriculum={"extra_iterations": until_free})
    if backend is not None:
        config = config.changed(env={"backend": backend})
    try:
        result = run_teach(spec, demos, out=out, config=config, task=task, object=object_name, resume=resume,
                           progress=progress.iteration, data_progress=progress.data)
        selection = None
        if held_out is not None:
            from t2r_toolkit.teacher.select import select_checkpoint

            selection = select_checkpoint(result.run, held_out, spec, progress=progress.selecting)
    finally:
        progress.close()
    last = result.last
    fractions = result.free_fraction
    t_f = f"; T_f/T {min(fractions):.2f}-{max(fractions):.2f} ({result.stopped_by})" if fractions else ""
    typer.echo(f"teacher {task}/{result.object} on {spec.name}: {result.iterations} iterations, "
               f"{result.env_steps} env steps in {result.wall_s:.0f} s; "
               f"last reward {last.get('reward/total', float('nan')):+.3f}"
               f"{t_f}; checkpoint {result.checkpoint}")
    if selection is not None:
        best = next(s for s in selection.scores if s.checkpoint == selection.checkpoint)
        typer.echo(f"selected {selection.checkpoint} by {selection.metric} {selection.value:.3f} "
                   f"({best.position_error_mm:.1f} mm, {best.rotation_error_deg:.1f} deg) on "
                   f"{len(selection.held_out)} held-out demonstration(s)")
