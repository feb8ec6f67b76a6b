"""``t2r distill``: build the data, pretrain the geometry encoder, train the student with early stopping; resumable.

    RUN/
      manifest.json          hand, teachers (manifest path + sha256 + checkpoints), settings, code and library
                             versions, the data report, the encoder's pretraining scores, progress
      student_data.npz       the rollouts (`StudentData`), built once
      geometry_encoder.pt    the pretrained PointNet
      checkpoint.pt          the latest epoch (model, optimiser, RNG, epoch, best): what --resume continues
      student.pt             the best epoch by validation loss: what ``student:RUN`` loads
      curves.jsonl           one line per epoch: train / val losses (total, q, contact), wall time
      .lock                  held while a process trains in the folder

    distill(spec, "runs/leap_four_tasks/teachers.json", out="runs/student", config=student_preset("cpu"))
"""

from __future__ import annotations

import contextlib
import fcntl
import hashlib
import json
import logging
import shutil
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from torch import nn

from t2r_toolkit.distill.config import StudentConfig
from t2r_toolkit.distill.dataset import Episode, StudentData, build_dataset
from t2r_toolkit.distill.geometry import SHIPPED_ENCODER, PointNetEncoder, load_encoder, pretrain_encoder
from t2r_toolkit.distill.model import StudentNet
from t2r_toolkit.errors import T2RError
from t2r_toolkit.hands.spec import HandSpec
from t2r_toolkit.jsonio import write_json

log = logging.getLogger(__name__)
FORMAT = "t2r.student/v1"
VALIDATION_WINDOWS = 2048
"""Windows of the held-out rollouts scored after each epoch (a fixed random subset, the same every epoch)."""


class StudentRunError(T2RError):
    """A student run folder that is in use, incomplete, or does not match what was asked."""


@dataclass(frozen=True)
class EpochReport:
    epoch: int
    max_epochs: int
    train_loss: float
    val_loss: float
    best_epoch: int
    wall_s: float


@contextlib.contextmanager
def run_lock(folder: Path) -> Iterator[None]:
    """Hold ``folder/.lock`` (an flock) for the block; another process holding it is a one-line error."""
    folder.mkdir(parents=True, exist_ok=True)
    with open(folder / ".lock", "w") as f:
        try:
            fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise StudentRunError(f"{folder}: another `t2r distill` is training in this run folder") from None
        try:
            yield
        finally:
            fcntl.flock(f, fcntl.LOCK_UN)


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


class Windows:
    """Training windows of H frames ending at any frame of any episode (frames before the start repeat frame 0),
    gathered from one concatenation of the episodes."""

    def __init__(self, episodes: list[Episode], features: dict[str, torch.Tensor], H: int):
        self.H = H
        self.x = torch.from_numpy(np.concatenate([e.features for e in episodes]))
        self.y = torch.from_numpy(np.concatenate([e.target for e in episodes]))
        self.c = torch.from_numpy(np.concatenate([e.contact for e in episodes]).astype(np.float32))
        self.g = torch.stack([features[e.name] for e in episodes])
        starts = np.cumsum([0] + [e.frames for e in episodes])[:-1]
        self.episode = np.concatenate([np.full(e.frames, i) for i, e in enumerate(episodes)])
        self.start = starts[self.episode]
        """Per row of the concatenation: its episode, and that episode's first row."""
        self.offsets = np.arange(-H + 1, 1)

    def __len__(self) -> int:
        return len(self.episode)

    def batch(self, rows: np.ndarray):
        """(x (B, H, F), y (B, H, A), c (B, H, K), g (B, G)) of the windows ending at concatenation rows ``rows``."""
        idx = torch.from_numpy(np.maximum(rows[:, None] + self.offsets, self.start[rows][:, None]))
        return self.x[idx], self.y[idx], self.c[idx], self.g[torch.from_numpy(self.episode[rows])]


def _statistics(episodes: list[Episode], dof6: int):
    x = np.concatenate([e.features for e in episodes])
    residual = np.concatenate([e.target - e.features[:, :dof6] for e in episodes])
    return x.mean(0), x.std(0), residual.mean(0), residual.std(0)


def _losses(net: StudentNet, batch, cfg: StudentConfig, *, regions: int, train: bool, gen: torch.Generator):
    x, y, c, g = batch
    A = net.outputs
    if train and cfg.train.tactile_dropout > 0:  # the whole c_H of a window, masked
        drop = torch.rand(len(x), generator=gen) < cfg.train.tactile_dropout
        if drop.any():
            x = x.clone()
            x[drop, :, -1 - regions:-1] = 0.0
            x[drop, :, -1] = 1.0
    if not cfg.model.geometry:
        g = torch.zeros_like(g)
    residual, logits = net(x, g)
    q_loss = nn.functional.mse_loss(net.normalised_residual(residual), net.normalised_residual(y - x[..., :A]))
    c_loss = nn.functional.binary_cross_entropy_with_logits(logits, c)
    weight = cfg.train.contact_weight if cfg.model.contact_head else 0.0
    return q_loss + weight * c_loss, q_loss, c_loss


Progress = Callable[[str, int, int], None]
"""``progress(stage, done, total)``: ``data`` (per teacher rollouts), ``pretrain`` (steps)."""


def distill(spec: HandSpec, teachers: str | Path, *, out: str | Path, config: StudentConfig, resume: bool = False,
            data: str | Path | None = None, progress: Progress | None = None,
            epoch_progress: Callable[[EpochReport], None] | None = None) -> Path:
    """Train a student for ``spec`` from the teachers manifest ``teachers`` into ``out``; returns ``student.pt``.
    ``data``: another run's ``student_data.npz`` of the same teachers, reused instead of rolling them out again
    (the training-seed repeats of one dataset)."""
    from t2r_toolkit.teacher.fleet import load_teachers
    from t2r_toolkit.teacher.run import code_version, library_versions

    teachers, folder = Path(teachers), Path(out)
    entries = load_teachers(teachers)
    manifest_path = folder / "manifest.json"
    if folder.exists() and any(folder.iterdir()) and not resume and manifest_path.is_file():
        raise StudentRunError(f"{folder}: a student run is already there: --resume to continue it, or a new --out")
    with run_lock(folder):
        settings = config.model_dump(mode="json")
        if resume and manifest_path.is_file():
            old = json.loads(manifest_path.read_text())
            if old.get("settings") != settings or old.get("hand") != spec.name:
                raise StudentRunError(f"{folder}: cannot resume with other settings or another hand than the run's "
                                      f"({old.get('hand')}, preset {old.get('settings', {}).get('preset')})")
            manifest = old
        else:
            manifest = {"format": FORMAT, "hand": spec.name, "joints": list(spec.joints),
                        "regions": list(spec.region_names),
                        "teachers": {"manifest": str(teachers), "sha256": _sha256(teachers),
                                     "checkpoints": [{"name": e["name"], "checkpoint": e["checkpoint"],
                                                      "object": f"{e['task']}/{e['object']}"} for e in entries]},
                        "settings": settings, "code": code_version(), "libraries": library_versions(),
                        "progress": {"epoch": 0, "best_epoch": None, "best_val": None, "done": False}}
        torch.manual_seed(config.seed)
        data_path = folder / "student_data.npz"
        if data is not None and not data_path.is_file():
            given = StudentData.load(data)
            if given.hand != spec.name or given.joints != tuple(spec.joints):
                raise StudentRunError(f"{data}: student data for hand {given.hand!r}, not {spec.name!r}")
            if sorted(given.report) != sorted(e["name"] for e in entries):
                raise StudentRunError(f"{data}: rolled out from teachers {', '.join(sorted(given.report))}, the "
                                      f"manifest lists {', '.join(sorted(e['name'] for e in entries))}")
            shutil.copyfile(data, data_path)
            manifest["data_from"] = {"path": str(data), "sha256": _sha256(Path(data))}
        if data_path.is_file():
            data = StudentData.load(data_path)
        else:
            cb = None if progress is None else (lambda name, done, total: progress(f"data {name}", done, total))
            data = build_dataset(entries, spec, config.data, seed=config.seed, progress=cb)
            data.save(data_path)
        manifest["data"] = data.report
        encoder_path = folder / "geometry_encoder.pt"
        if encoder_path.is_file():
            encoder, report = load_encoder(encoder_path)
        elif config.pretrain == "shipped":
            encoder, report = load_encoder(SHIPPED_ENCODER)
        else:
            cb = None if progress is None else (lambda done, total: progress("pretrain geometry", done, total))
            small = config.preset == "tiny"
            encoder, pre = pretrain_encoder(dim=config.model.geometry_dim, points=config.data.points,
                                            shapes=100 if small else 2000, steps=20 if small else 1500,
                                            seed=config.seed, progress=cb)
            report = pre.as_dict()
        if encoder.dim != config.model.geometry_dim:
            raise StudentRunError(f"the geometry encoder makes {encoder.dim}-D features, the settings ask for "
                                  f"{config.model.geometry_dim} (pretrain = \"primitives\" trains a new one)")
        torch.save({"state": encoder.state_dict(), "report": report}, encoder_path)
        manifest["geometry_encoder"] = {"source": config.pretrain, **report}
        write_json(manifest_path, manifest)
        return _train(spec, data, encoder, config, folder, manifest, epoch_progress)


def _train(spec: HandSpec, data: StudentData, encoder: PointNetEncoder, config: StudentConfig, folder: Path,
           manifest: dict, epoch_progress) -> Path:
    train_eps, val_eps = data.split("train"), data.split("val")
    if not val_eps:
        raise StudentRunError("no validation rollouts (every held-out rollout lost its object): early stopping "
                              "needs the held-out demonstrations")
    dof6, K = spec.dof + 6, len(spec.region_names)
    net = StudentNet(train_eps[0].features.shape[1], dof6, K, config.model)
    net.set_statistics(*_statistics(train_eps, dof6))
    params = list(net.parameters()) + (list(encoder.parameters()) if config.model.finetune_geometry else [])
    opt = torch.optim.AdamW(params, lr=config.train.learning_rate, weight_decay=config.train.weight_decay)
    gen = torch.Generator().manual_seed(config.seed)
    rng = np.random.default_rng(config.seed)
    state_path, best_path, curves = folder / "checkpoint.pt", folder / "student.pt", folder / "curves.jsonl"
    start, best_val, best_epoch, bad, wall0 = 0, float("inf"), -1, 0, 0.0
    if state_path.is_file():
        saved = torch.load(state_path, map_location="cpu", weights_only=False)
        net.load_state_dict(saved["net"])
        encoder.load_state_dict(saved["encoder"])
        opt.load_state_dict(saved["optimizer"])
        gen.set_state(saved["generator"])
        rng.bit_generator.state = saved["rng"]
        start, best_val, best_epoch, bad, wall0 = (saved[k] for k in ("epoch", "best_val", "best_epoch", "bad",
                                                                     "wall_s"))
    t0 = time.perf_counter() - wall0
    H, tcfg = config.model.history, config.train
    val_rows = np.random.default_rng(0).permutation(sum(e.frames for e in val_eps))[:VALIDATION_WINDOWS]
    windows: Windows | None = None
    val_windows = Windows(val_eps, _keys(encoder, val_eps), H)
    val_rows = val_rows[val_rows < len(val_windows)]
    for epoch in range(start, tcfg.max_epochs):
        if bad >= tcfg.patience:
            break
        net.train()
        if windows is None or config.model.finetune_geometry:  # the rows never change; only g follows a trained encoder
            keys = _keys(encoder, train_eps, grad=config.model.finetune_geometry)
            windows = windows or Windows(train_eps, keys, H)
            windows.g = torch.stack([keys[e.name] for e in train_eps])
        total = 0.0
        for _ in range(tcfg.steps_per_epoch):
            rows = rng.integers(0, len(windows), tcfg.batch_size)
            loss, _, _ = _losses(net, windows.batch(rows), config, regions=K, train=True, gen=gen)
            opt.zero_grad()
            loss.backward()
            nn.utils.clip_grad_norm_(params, tcfg.grad_clip)
            opt.step()
            total += float(loss.detach())
            if config.model.finetune_geometry:  # the features follow the encoder
                keys = _keys(encoder, train_eps, grad=True)
                windows.g = torch.stack([keys[e.name] for e in train_eps])
        if config.model.finetune_geometry:  # the held-out features follow the encoder too
            keys = _keys(encoder, val_eps)
            val_windows.g = torch.stack([keys[e.name] for e in val_eps])
        val = _validate(net, val_windows, val_rows, config, K, gen)
        improved = val["loss"] < best_val
        if improved:
            best_val, best_epoch, bad = val["loss"], epoch, 0
            save_student(best_path, net, encoder, spec, data, config, epoch=epoch, val=val)
        else:
            bad += 1
        wall = time.perf_counter() - t0
        with open(curves, "a") as f:
            f.write(json.dumps({"epoch": epoch, "train_loss": total / tcfg.steps_per_epoch, **{f"val_{k}": v for k, v in
                                val.items()}, "wall_s": wall}) + "\n")
        torch.save({"net": net.state_dict(), "encoder": encoder.state_dict(), "optimizer": opt.state_dict(),
                    "generator": gen.get_state(), "rng": rng.bit_generator.state, "epoch": epoch + 1,
                    "best_val": best_val, "best_epoch": best_epoch, "bad": bad, "wall_s": wall}, state_path)
        manifest["progress"] = {"epoch": epoch + 1, "best_epoch": best_epoch, "best_val": best_val, "done": False,
                                "wall_s": wall}
        write_json(folder / "manifest.json", manifest)
        if epoch_progress is not None:
            epoch_progress(EpochReport(epoch + 1, tcfg.max_epochs, total / tcfg.steps_per_epoch, val["loss"],
                                       best_epoch + 1, wall))
    manifest["progress"]["done"] = True
    manifest["progress"]["stopped_by"] = "early stopping" if bad >= tcfg.patience else "max_epochs"
    write_json(folder / "manifest.json", manifest)
    return best_path


def _keys(encoder: PointNetEncoder, episodes: list[Episode], *, grad: bool = False) -> dict[str, torch.Tensor]:
    """The geometry feature of each episode, keyed as `Windows` looks it up."""
    with torch.set_grad_enabled(grad):
        cache: dict[bytes, torch.Tensor] = {}
        out = {}
        for e in episodes:
            key = e.points.tobytes()
            if key not in cache:
                cache[key] = encoder(torch.from_numpy(e.points)[None])[0]
            out[e.name] = cache[key]
        return out


@torch.no_grad()
def _validate(net, windows: Windows, rows: np.ndarray, config, K, gen) -> dict:
    """The mean losses of the held-out windows ending at ``rows``."""
    net.eval()
    totals = np.zeros(3)
    for chunk in np.array_split(rows, max(1, len(rows) // 512)):
        losses = _losses(net, windows.batch(chunk), config, regions=K, train=False, gen=gen)
        totals += np.array([float(v) for v in losses]) * len(chunk)
    loss, q, c = totals / len(rows)
    return {"loss": float(loss), "q": float(q), "contact": float(c)}


def save_student(path: Path, net: StudentNet, encoder: PointNetEncoder, spec: HandSpec, data: StudentData,
                 config: StudentConfig, *, epoch: int, val: dict) -> None:
    """Everything `StudentRetargeter` needs: weights, settings, the hand's joints and regions, the rate."""
    objects = sorted({e.object for e in data.episodes if e.split == "train"})
    torch.save({"format": FORMAT, "net": net.state_dict(), "encoder": encoder.state_dict(),
                "settings": config.model_dump(mode="json"), "hand": spec.name, "joints": list(spec.joints),
                "regions": list(spec.region_names), "rate_hz": data.rate_hz, "features": net.embed.in_features,
                "epoch": epoch, "val": val, "objects": objects}, path)


def load_student_file(path: str | Path) -> dict:
    path = Path(path)
    if path.is_dir():
        path = path / "student.pt"
    if not path.is_file():
        raise StudentRunError(f"{path}: no student (train one with `t2r distill`)")
    saved = torch.load(path, map_location="cpu", weights_only=False)
    if not isinstance(saved, dict) or saved.get("format") != FORMAT:
        raise StudentRunError(f"{path}: not a student file (format {saved.get('format') if isinstance(saved, dict) else None!r})")
    return saved
