"""A teacher's run folder and its manifest: every number traced to its inputs and code.

    RUN/
      manifest.json          inputs (demo files + sha256), hand, task, object, settings, code and library versions,
                             progress (iterations done, latest checkpoint)
      teacher_data.npz       the references the teacher learned from (`TeacherData`)
      model_<it>.pt          rsl-rl checkpoints (actor, critic, optimizer, iteration)
      model_<it>.env.json    the environment state at that checkpoint (curriculum T_f per demonstration, steps)
      curves.jsonl           one line per iteration: every logged scalar (reward/<term>, Loss/..., curriculum/...)
      rewards.png            the reward curves, drawn at the end
      train.log              rsl-rl's console output
"""

from __future__ import annotations

import datetime
import hashlib
import json
import os
import re
import subprocess
from pathlib import Path

from t2r_toolkit.errors import T2RError
from t2r_toolkit.jsonio import write_json
from t2r_toolkit.teacher.config import TeacherConfig
from t2r_toolkit.teacher.data import TeacherData

FORMAT = "t2r.teacher/v1"
RESUMABLE = ("iterations", "curriculum.extra_iterations", "env.threads", "env.backend", "env.warp.device",
             "env.warp.nconmax", "env.warp.njmax", "env.warp.graph")
"""Settings a resumed run may change: how long it trains, and on which physics (threads, engine, device; not what it
learns)."""


class RunError(T2RError):
    """A run folder that is missing, incomplete, or does not match what was asked."""


RESULT_CODE = ("teacher", "reference", "retarget", "sim", "tasks", "demo", "hands", "sensors", "geometry.py",
               "types.py")
"""The parts of the package whose code shapes a teacher's results: the references it learns residuals on, the
simulation, the tasks and their scenes, the demonstrations and the glove's binarisation, the hand models."""


def code_sha256(parts: tuple[str, ...] = RESULT_CODE) -> str:
    """One hash of the sources (``.py`` and the data files they load: hand files, models, layouts) of ``parts``."""
    import t2r_toolkit

    root = Path(t2r_toolkit.__file__).resolve().parent
    h = hashlib.sha256()
    for part in parts:
        files = [root / part] if (root / part).is_file() else sorted(
            f for f in (root / part).rglob("*") if f.is_file() and f.suffix in (".py", ".toml", ".xml", ".urdf", ".json"))
        for path in files:
            h.update(path.relative_to(root).as_posix().encode() + b"\0" + path.read_bytes())
    return h.hexdigest()


def code_version() -> dict:
    """The toolkit's version, its git commit (read-only queries) and a hash of the sources that shape the results
    (`RESULT_CODE`)."""
    import t2r_toolkit

    root = Path(t2r_toolkit.__file__).resolve().parent
    out = {"t2r_toolkit": t2r_toolkit.__version__, "code_sha256": code_sha256()}
    env = {**os.environ, "GIT_OPTIONAL_LOCKS": "0"}  # never touch the index
    try:
        commit = subprocess.run(["git", "-C", str(root), "rev-parse", "HEAD"], capture_output=True, text=True,
                                timeout=5, env=env, check=False)
        if commit.returncode == 0:
            out["git_commit"] = commit.stdout.strip()
            status = subprocess.run(["git", "-C", str(root), "status", "--porcelain", "--untracked-files=no"],
                                    capture_output=True, text=True, timeout=10, env=env, check=False)
            out["git_dirty"] = bool(status.stdout.strip()) if status.returncode == 0 else None
    except (OSError, subprocess.TimeoutExpired):
        pass
    return out


def library_versions() -> dict:
    from importlib.metadata import version

    import mujoco
    import numpy
    import torch

    return {"torch": torch.__version__, "rsl_rl": version("rsl-rl-lib"), "mujoco": mujoco.__version__,
            "numpy": numpy.__version__}


def _now() -> str:
    return datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds")


class RunFolder:
    def __init__(self, path: str | Path):
        self.path = Path(path)

    manifest_path = property(lambda self: self.path / "manifest.json")
    data_path = property(lambda self: self.path / "teacher_data.npz")
    curves_path = property(lambda self: self.path / "curves.jsonl")
    png_path = property(lambda self: self.path / "rewards.png")
    log_path = property(lambda self: self.path / "train.log")

    def exists(self) -> bool:
        return self.manifest_path.is_file()

    def checkpoints(self) -> list[tuple[int, Path]]:
        """(iteration, path) of every ``model_<it>.pt``, in order."""
        found = []
        for p in self.path.glob("model_*.pt"):
            m = re.fullmatch(r"model_(\d+)\.pt", p.name)
            if m:
                found.append((int(m.group(1)), p))
        return sorted(found)

    def latest_checkpoint(self) -> Path:
        if not self.exists():
            raise RunError(f"{self.path}: not a teacher run (no manifest.json)")
        ckpts = self.checkpoints()
        if not ckpts:
            raise RunError(f"no teacher checkpoint for object {self.manifest().get('object')!r} in {self.path}/ "
                           "(model_<it>.pt): train it first with `t2r teach`")
        return ckpts[-1][1]

    @staticmethod
    def env_state_path(checkpoint: Path) -> Path:
        return checkpoint.with_suffix(".env.json")

    def manifest(self) -> dict:
        if not self.exists():
            raise RunError(f"{self.path}: not a teacher run (no manifest.json)")
        return json.loads(self.manifest_path.read_text())

    def write_manifest(self, manifest: dict) -> None:
        write_json(self.manifest_path, {**manifest, "updated": _now()})

    def config(self) -> TeacherConfig:
        return TeacherConfig.model_validate(self.manifest()["settings"])

    def data(self) -> TeacherData:
        return TeacherData.load(self.data_path)

    def curves(self) -> list[dict]:
        if not self.curves_path.is_file():
            return []
        return [json.loads(line) for line in self.curves_path.read_text().splitlines() if line.strip()]


def new_manifest(data: TeacherData, config: TeacherConfig) -> dict:
    return {
        "format": FORMAT,
        "hand": data.hand, "task": data.task, "object": data.object, "regions": list(data.regions),
        "rate_hz": data.rate_hz,
        "inputs": [{"name": d.name, "path": d.source, "sha256": d.sha256, "frames": d.frames, "seed": d.seed}
                   for d in data.demos],
        "settings": config.model_dump(mode="json"),
        "code": code_version(),
        "libraries": library_versions(),
        "created": _now(),
        "progress": {"iterations_done": 0, "checkpoint": None, "env_steps": 0, "wall_s": 0.0},
    }


def _flatten(d: dict, prefix: str = "") -> dict:
    out = {}
    for k, v in d.items():
        if isinstance(v, dict):
            out.update(_flatten(v, f"{prefix}{k}."))
        else:
            out[f"{prefix}{k}"] = v
    return out


def check_resume(manifest: dict, *, hand: str, task: str, inputs: dict[str, str], config: TeacherConfig,
                 run: Path) -> None:
    """Raise `RunError` unless resuming ``run`` continues the same teacher: hand, task, the same demonstration
    files (``inputs``: name -> sha256; so the same object) and the same settings (but `RESUMABLE`)."""
    problems = []
    for key, value in (("hand", hand), ("task", task)):
        if manifest.get(key) != value:
            problems.append(f"{key} {value!r} (the run has {manifest.get(key)!r})")
    before = {i["name"]: i["sha256"] for i in manifest.get("inputs", [])}
    if before != inputs:
        changed = sorted(n for n in before.keys() & inputs.keys() if before[n] != inputs[n])
        added, removed = sorted(inputs.keys() - before.keys()), sorted(before.keys() - inputs.keys())
        parts = [f"changed {', '.join(changed)}" if changed else "", f"added {', '.join(added)}" if added else "",
                 f"missing {', '.join(removed)}" if removed else ""]
        problems.append("demonstrations " + "; ".join(p for p in parts if p))
    old = _flatten(manifest.get("settings", {}))
    new = _flatten(config.model_dump(mode="json"))
    for key in sorted(old.keys() | new.keys()):
        if key in RESUMABLE:
            continue
        if old.get(key) != new.get(key):
            problems.append(f"{key} = {new.get(key)!r} (the run has {old.get(key)!r})")
    if problems:
        raise RunError(f"{run}: cannot resume with different settings: " + "; ".join(problems)
                       + ". Resume with the run's own settings, or train into a new --out")
