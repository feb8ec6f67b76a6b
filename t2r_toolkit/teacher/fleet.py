"""A fleet of teachers: one TOML file of runs that ``t2r teach --fleet`` trains in sequence and can resume, and the
manifest of the checkpoints it selected (``teachers.json``), which the distillation stage reads.

    root = "."                          # optional: what every path below is relative to (from this file)
    manifest = "teachers.json"          # optional

    [[run]]
    name = "leap_pick_cube"             # optional: hand_task_object
    hand = "leap"
    task = "pick"
    object = "cube"
    demos = "demos/pick_cube/train"     # a folder of *.mcap, or a list of files: what the teacher trains on
    held_out = "demos/pick_cube/held_out"   # the checkpoint is selected on these (object tracking), never trained on
    test = "demos/pick_cube/test"       # optional: for the reported evaluation; neither trained nor selected on
    preset = "cpu"
    seed = 0
    out = "runs/leap_pick_cube"
    # optional: iterations, extra_iterations (train on until T_f = T), reference, no_tactile, no_curriculum, threads,
    # backend ("mujoco" or "warp");
    # cpus, gpus: what its task asks of a Ray node (``t2r teach --fleet FLEET.toml --ray auto``)

    fleet = load_fleet("benchmarks/fleets/leap_four_tasks.toml")
    entries = train_fleet(fleet, progress=...)    # trains, selects, writes teachers.json after every run

A run whose folder holds the iterations its settings ask for is skipped; one interrupted (a checkpoint, fewer
iterations) resumes from its last checkpoint, with the settings checked as ``t2r teach --resume`` checks them.
"""

from __future__ import annotations

import datetime
import json
import os
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Literal, Protocol

from pydantic import Field, field_validator

from t2r_toolkit.config import StrictModel, read_toml, validate
from t2r_toolkit.errors import ConfigError, T2RError, UnknownNameError
from t2r_toolkit.jsonio import write_json
from t2r_toolkit.teacher.config import PRESETS, Reference, TeacherConfig, preset
from t2r_toolkit.teacher.data import demo_files, file_sha256
from t2r_toolkit.teacher.run import RunFolder

FORMAT = "t2r.teachers/v1"
Paths = str | list[str]


class FleetRun(StrictModel):
    """One teacher of a fleet: its hand, task and object, its demonstrations and how to train it."""

    name: Annotated[str, Field(pattern=r"^[A-Za-z0-9][A-Za-z0-9_.-]*$")] | None = None
    """Default: ``<hand>_<task>_<object>``."""
    hand: str
    task: str
    object: str
    demos: Paths
    """Training demonstrations: a folder of ``*.mcap`` or a list of files."""
    held_out: Paths
    """Demonstrations of the same object the checkpoint is selected on (object tracking); never trained on."""
    test: Paths | None = None
    """Demonstrations kept for the reported evaluation (``t2r eval``): neither trained nor selected on."""
    preset: str = "cpu"
    seed: int = 0
    out: str
    """The run folder."""
    iterations: Annotated[int, Field(ge=1)] | None = None
    """Default: the preset's."""
    extra_iterations: Annotated[int, Field(ge=0)] | None = None
    """`CurriculumConfig.extra_iterations`: train on until every T_f = T, for at most this many more."""
    reference: Reference | None = None
    threads: Annotated[int, Field(ge=0)] | None = None
    """`EnvConfig.threads` (physics threads; 0 = all CPUs): how fast, not what it learns. On a shared 2-core machine
    1 thread ran 2x faster than 2, whose per-step barrier stalls whenever another process takes a core."""
    no_tactile: bool = False
    no_curriculum: bool = False
    backend: Literal["mujoco", "warp"] | None = None
    """`EnvConfig.backend`: C MuJoCo (default) or MuJoCo Warp's GPU worlds (``t2r teach --backend warp``)."""
    cpus: Annotated[float, Field(gt=0)] | None = None
    """CPUs the run's Ray task asks for (``--ray``). Default: its physics ``threads``, or 1 where those are 0 (all
    the node's CPUs: set ``threads`` on a cluster, or every run takes a whole node's cores)."""
    gpus: Annotated[float, Field(ge=0)] | None = None
    """GPUs (or a share, 0.25) its Ray task asks for. Default: 1 where the preset's policy update runs on CUDA or the
    physics on MuJoCo Warp's GPU, else 0."""

    @field_validator("preset")
    @classmethod
    def _known_preset(cls, value: str) -> str:
        if value not in PRESETS:
            raise ValueError(f"unknown preset {value!r}; expected one of {', '.join(PRESETS)}")
        return value

    @property
    def label(self) -> str:
        return self.name or f"{self.hand}_{self.task}_{self.object}"

    def config(self) -> TeacherConfig:
        cfg = preset(self.preset, no_tactile=self.no_tactile, no_curriculum=self.no_curriculum,
                     iterations=self.iterations, seed=self.seed, reference=self.reference)
        if self.extra_iterations is not None:
            cfg = cfg.changed(curriculum={"extra_iterations": self.extra_iterations})
        if self.threads is not None:
            cfg = cfg.changed(env={"threads": self.threads})
        if self.backend is not None:
            cfg = cfg.changed(env={"backend": self.backend})
        return cfg

    def resources(self) -> dict[str, float]:
        """``{"num_cpus": ..., "num_gpus": ...}``: what its Ray task asks of a node."""
        cfg = self.config()
        cpus = self.cpus if self.cpus is not None else float(cfg.env.threads or 1)
        on_gpu = cfg.device.startswith("cuda") or (cfg.env.backend == "warp" and cfg.env.warp.device != "cpu")
        gpus = self.gpus if self.gpus is not None else (1.0 if on_gpu else 0.0)
        return {"num_cpus": cpus, "num_gpus": gpus}


class FleetFile(StrictModel):
    root: str = "."
    """The folder every other path is relative to, itself relative to the fleet file (``"../.."``: a fleet file
    kept in ``benchmarks/fleets/`` naming ``demos/`` and ``runs/`` at the project's top)."""
    manifest: str = "teachers.json"
    """Where the selected checkpoints are listed."""
    run: Annotated[list[FleetRun], Field(min_length=1)]


@dataclass(frozen=True)
class Fleet:
    """A validated fleet file; its paths are relative to ``root`` (the file's folder, or its ``root`` from there)."""

    file: Path
    root: Path
    spec: FleetFile

    @property
    def runs(self) -> list[FleetRun]:
        return list(self.spec.run)

    @property
    def manifest_path(self) -> Path:
        return self.root / self.spec.manifest

    def path(self, value: str) -> Path:
        p = Path(value)
        return p if p.is_absolute() else self.root / p

    def files(self, value: Paths) -> list[Path]:
        """The demonstration files of a ``demos``/``held_out``/``test`` entry (a folder, or a list of files)."""
        return demo_files(self.path(value) if isinstance(value, str) else [self.path(v) for v in value])


def load_fleet(path: str | Path) -> Fleet:
    """Read and validate a fleet file: fields, presets, task and object names, unique names and run folders; every
    problem is a `ConfigError` naming the file and the field (``fleet.toml: run[2].object: ...``)."""
    from t2r_toolkit.tasks import get_task

    path = Path(path)
    spec = validate(FleetFile, read_toml(path, "fleet file"), path)
    seen_names: dict[str, int] = {}
    seen_out: dict[str, int] = {}
    for i, run in enumerate(spec.run):
        try:
            get_task(run.task).object_config(run.object)
        except UnknownNameError as exc:
            field = "task" if exc.kind == "task" else "object"
            raise ConfigError(path.name, f"run[{i}].{field}", str(exc)) from None
        for key, seen, value in (("name", seen_names, run.label), ("out", seen_out, run.out)):
            if value in seen:
                raise ConfigError(path.name, f"run[{i}].{key}", f"{value!r} is also run[{seen[value]}]'s")
            seen[value] = i
    root = Path(spec.root)
    return Fleet(path, root if root.is_absolute() else (path.resolve().parent / root).resolve(), spec)


class FleetProgress(Protocol):
    """What a display of `train_fleet` is told (every method optional in spirit: a no-op is fine)."""

    def run_started(self, index: int, total: int, run: FleetRun, status: str) -> None: ...
    def iteration(self, report) -> None: ...
    def data(self, name: str, done: int, total: int) -> None: ...
    def selecting(self, done: int, total: int) -> None: ...
    def run_finished(self, index: int, total: int, run: FleetRun, entry: dict) -> None: ...


def check_split(fleet: Fleet, run: FleetRun) -> None:
    """Refuse a run whose training, held-out and test demonstrations share a file (by sha256)."""
    sets = {"demos": run.demos, "held_out": run.held_out, "test": run.test}
    shas = {key: {file_sha256(f): f.name for f in fleet.files(value)} for key, value in sets.items() if value is not None}
    keys = list(shas)
    for i, a in enumerate(keys):
        for b in keys[i + 1:]:
            both = sorted(shas[a][s] for s in shas[a].keys() & shas[b].keys())
            if both:
                raise T2RError(f"fleet run {run.label!r}: {a} and {b} share demonstration(s) {', '.join(both)}: "
                               "split them by seed (training, held-out and test must be disjoint)")


def run_status(folder: RunFolder, config: TeacherConfig) -> str:
    """``new`` (no run yet), ``interrupted`` (a run that has iterations left) or ``finished``."""
    from t2r_toolkit.teacher.train import iterations_left

    if not folder.exists():
        return "new"
    return "interrupted" if iterations_left(folder, config) > 0 else "finished"


def _rel(path: str | Path, root: Path) -> str:
    try:
        return os.path.relpath(Path(path).resolve(), root)
    except ValueError:  # another drive
        return str(Path(path).resolve())


def _selection(fleet: Fleet, run: FleetRun, folder: RunFolder, progress) -> dict:
    """The run's selection, reused when ``selection.json`` covers exactly its checkpoints and held-out files."""
    from t2r_toolkit.teacher.select import load_selection, select_checkpoint

    held = fleet.files(run.held_out)
    saved = load_selection(folder.path)
    if saved is not None:
        same_ckpts = [c["checkpoint"] for c in saved["checkpoints"]] == [p.name for _, p in folder.checkpoints()]
        same_held = sorted(h["sha256"] for h in saved["held_out"]) == sorted(file_sha256(f) for f in held)
        if same_ckpts and same_held:
            return saved
    return select_checkpoint(folder.path, held, progress=progress).as_dict()


def fleet_entry(fleet: Fleet, run: FleetRun, folder: RunFolder, selection: dict) -> dict:
    """One teacher of ``teachers.json`` (paths relative to the manifest's folder)."""
    root = fleet.manifest_path.resolve().parent
    manifest = folder.manifest()
    progress = manifest["progress"]
    curriculum = progress.get("curriculum", {})
    test = fleet.files(run.test) if run.test is not None else []
    return {
        "name": run.label, "hand": manifest["hand"], "task": manifest["task"], "object": manifest["object"],
        "run": _rel(folder.path, root), "checkpoint": _rel(folder.path / selection["checkpoint"], root),
        "iteration": selection["iteration"],
        "selection": {"metric": selection["metric"], "value": selection["value"],
                      "position_error_mm": next(c["position_error_mm"] for c in selection["checkpoints"]
                                                if c["checkpoint"] == selection["checkpoint"]),
                      "rotation_error_deg": next(c["rotation_error_deg"] for c in selection["checkpoints"]
                                                 if c["checkpoint"] == selection["checkpoint"])},
        "held_out": [{"path": _rel(h["path"], root), "sha256": h["sha256"], "frames": h["frames"]}
                     for h in selection["held_out"]],
        "test": [_rel(f, root) for f in test],
        "training": {"preset": manifest["settings"]["preset"], "seed": manifest["settings"]["seed"],
                     "reference": manifest["settings"]["reference"],
                     "iterations": progress.get("iterations_done"), "env_steps": progress.get("env_steps"),
                     "free_fraction": curriculum.get("free_fraction", progress.get("free_fraction")),
                     "curriculum_complete": curriculum.get("complete"), "stopped_by": curriculum.get("stopped_by"),
                     "inputs": [_rel(i["path"], root) for i in manifest["inputs"]]},
    }


def write_teachers(fleet: Fleet, entries: list[dict]) -> Path:
    """``teachers.json``: the selected checkpoint of every finished run of the fleet."""
    path = fleet.manifest_path
    path.parent.mkdir(parents=True, exist_ok=True)
    now = datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds")
    doc = {"format": FORMAT, "fleet": _rel(fleet.file, path.resolve().parent), "updated": now, "teachers": entries}
    return write_json(path, doc)


def train_run(fleet: Fleet, run: FleetRun, *, progress: FleetProgress | None = None) -> dict:
    """One run of ``fleet``: train it (or resume it from its last checkpoint; a finished one is left as it is),
    select its checkpoint on its held-out demonstrations and return its ``teachers.json`` entry. The one body of
    both `train_fleet` and the Ray tasks of `t2r_toolkit.teacher.fleet_ray`."""
    from t2r_toolkit.plugins import get_plugins
    from t2r_toolkit.teacher.train import teach

    spec = get_plugins().hands.get(run.hand)
    config = run.config()
    folder = RunFolder(fleet.path(run.out))
    status = run_status(folder, config)
    check_split(fleet, run)  # before training: a missing folder or a shared file fails now, not hours later
    if status != "finished":
        try:
            teach(spec, fleet.files(run.demos), out=folder.path, config=config, task=run.task, object=run.object,
                  resume=status == "interrupted", progress=None if progress is None else progress.iteration,
                  data_progress=None if progress is None else progress.data)
        except T2RError as exc:
            raise T2RError(f"fleet run {run.label!r}: {exc}") from None
    selection = _selection(fleet, run, folder, None if progress is None else progress.selecting)
    return fleet_entry(fleet, run, folder, selection)


def train_fleet(fleet: Fleet, *, progress: FleetProgress | None = None,
                only: Callable[[FleetRun], bool] | None = None) -> list[dict]:
    """Train every run of ``fleet`` in order (skip the finished, resume the interrupted), select each one's checkpoint
    on its held-out demonstrations and rewrite ``teachers.json`` after each; returns its entries."""
    entries: list[dict] = []
    runs = [r for r in fleet.runs if only is None or only(r)]
    for index, run in enumerate(runs):
        if progress is not None:
            progress.run_started(index, len(runs), run, run_status(RunFolder(fleet.path(run.out)), run.config()))
        entry = train_run(fleet, run, progress=progress)
        entries.append(entry)
        write_teachers(fleet, entries)
        if progress is not None:
            progress.run_finished(index, len(runs), run, entry)
    return entries


def load_teachers(path: str | Path) -> list[dict]:
    """The entries of a ``teachers.json`` with ``run``, ``checkpoint``, ``held_out`` and ``test`` paths made absolute
    (they are stored relative to the file)."""
    path = Path(path)
    if not path.is_file():
        raise T2RError(f"{path}: no teachers manifest (train a fleet with `t2r teach --fleet FLEET.toml`)")
    doc = json.loads(path.read_text())
    if doc.get("format") != FORMAT:
        raise T2RError(f"{path}: not a teachers manifest (format {doc.get('format')!r}, expected {FORMAT!r})")
    root = path.resolve().parent
    out = []
    for e in doc["teachers"]:
        e = dict(e)
        e["run"], e["checkpoint"] = str(root / e["run"]), str(root / e["checkpoint"])
        e["held_out"] = [{**h, "path": str(root / h["path"])} for h in e["held_out"]]
        e["test"] = [str(root / t) for t in e["test"]]
        out.append(e)
    return out
