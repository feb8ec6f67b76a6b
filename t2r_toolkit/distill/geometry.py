"""The object's geometry feature g^o: a PointNet-style encoder over surface points in the object frame, pretrained
on shapes of varied kind and size.

    encoder, report = pretrain_encoder(seed=0)               # ~1 min on one CPU core
    g = encoder(torch.from_numpy(points)[None])              # (1, 32) from (1, P, 3) [m]

The encoder is a shared per-point MLP (3 -> 64 -> 128 -> 256), a max-pool over the points (order-invariant) and a
linear layer to the feature (Qi et al. 2017, without the input transforms: the object frame is meaningful here,
as the student sees the object's pose in it). Pretraining objective: from one cloud, regress the object's
bounding-box extents along its own axes [cm] and classify its kind (box, cylinder, sphere, capsule, mug, bottle),
over random primitives 1.5-16 cm and the task catalogue's objects scaled 0.6-1.4x, so the feature encodes size
and shape, what decides where fingers can go.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from torch import nn

from t2r_toolkit.errors import T2RError

log = logging.getLogger(__name__)

KINDS = ("box", "cylinder", "sphere", "capsule", "mug", "bottle")
SHIPPED_ENCODER = Path(__file__).resolve().parent / "shipped" / "pointnet.pt"
"""The encoder `t2r distill` starts from (benchmarks/pretrain_pointnet.py wrote it; its report is inside)."""


class PointNetEncoder(nn.Module):
    """(B, P, 3) points [m] in the object frame -> (B, dim) feature."""

    def __init__(self, dim: int = 32):
        super().__init__()
        self.dim = dim
        self.point_mlp = nn.Sequential(nn.Linear(3, 64), nn.ReLU(), nn.Linear(64, 128), nn.ReLU(),
                                       nn.Linear(128, 256))
        self.out = nn.Sequential(nn.ReLU(), nn.Linear(256, dim))

    def forward(self, points: torch.Tensor) -> torch.Tensor:
        # centimetres: the objects span 1-20 cm, so the first layer sees O(1) inputs
        return self.out(self.point_mlp(100.0 * points).max(dim=1).values)


class _PretrainHeads(nn.Module):
    def __init__(self, dim: int):
        super().__init__()
        self.extents = nn.Linear(dim, 3)
        self.kind = nn.Linear(dim, len(KINDS))

    def forward(self, g: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        return self.extents(torch.relu(g)), self.kind(torch.relu(g))


def _random_shape(rng: np.random.Generator):
    """A (trimesh, kind index) of a random primitive or a scaled catalogue object, in its object frame."""
    import trimesh

    from t2r_toolkit.tasks.objects import CATALOGUE, object_mesh, object_pieces

    r = rng.random()
    if r < 0.3:
        mesh, kind = trimesh.creation.box(extents=rng.uniform(0.015, 0.16, 3)), "box"
    elif r < 0.5:
        mesh, kind = trimesh.creation.cylinder(radius=rng.uniform(0.008, 0.06), height=rng.uniform(0.015, 0.2)), \
            "cylinder"
    elif r < 0.6:
        mesh, kind = trimesh.creation.icosphere(subdivisions=2, radius=rng.uniform(0.01, 0.07)), "sphere"
    elif r < 0.7:
        radius = rng.uniform(0.008, 0.04)
        mesh, kind = trimesh.creation.capsule(height=rng.uniform(0.01, 0.14), radius=radius), "capsule"
    else:
        name = rng.choice(sorted(CATALOGUE))
        cfg = CATALOGUE[name]
        scale = rng.uniform(0.6, 1.4)
        dims = tuple(float(d) * scale for d in cfg.dims)
        mesh, kind = object_mesh(object_pieces(cfg.kind, dims)), cfg.kind
    return mesh, KINDS.index(kind)


def shape_dataset(count: int, points: int, *, seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``count`` random shapes: clouds (count, points, 3) [m], extents (count, 3) [m], kinds (count,)."""
    import trimesh

    rng = np.random.default_rng(seed)
    clouds, extents, kinds = np.zeros((count, points, 3), np.float32), np.zeros((count, 3), np.float32), \
        np.zeros(count, np.int64)
    for i in range(count):
        mesh, kinds[i] = _random_shape(rng)
        mesh.apply_translation(-mesh.bounds.mean(axis=0))  # the object frame: the bounding box's centre
        clouds[i] = trimesh.sample.sample_surface(mesh, points, seed=int(rng.integers(1 << 31)))[0]
        extents[i] = mesh.extents
    return clouds, extents, kinds


@dataclass(frozen=True)
class PretrainReport:
    steps: int
    extent_error_mm: float
    """Median absolute extent error on held-out shapes [mm]."""
    kind_accuracy: float
    """Share of held-out shapes whose kind is classified right."""

    def as_dict(self) -> dict:
        return {"steps": self.steps, "extent_error_mm": self.extent_error_mm, "kind_accuracy": self.kind_accuracy}


def pretrain_encoder(*, dim: int = 32, points: int = 256, shapes: int = 3000, steps: int = 2000, batch: int = 64,
                     seed: int = 0, progress=None) -> tuple[PointNetEncoder, PretrainReport]:
    """Train a `PointNetEncoder` on `shape_dataset` (extents + kind); score it on 500 shapes it never saw."""
    torch.manual_seed(seed)
    clouds, extents, kinds = shape_dataset(shapes + 500, points, seed=seed)
    x, e, k = torch.from_numpy(clouds), torch.from_numpy(extents * 100), torch.from_numpy(kinds)  # extents in cm
    encoder, heads = PointNetEncoder(dim), _PretrainHeads(dim)
    params = list(encoder.parameters()) + list(heads.parameters())
    opt = torch.optim.AdamW(params, lr=1e-3)
    gen = torch.Generator().manual_seed(seed)
    for step in range(steps):
        idx = torch.randint(0, shapes, (batch,), generator=gen)
        pred_e, pred_k = heads(encoder(x[idx]))
        loss = nn.functional.smooth_l1_loss(pred_e, e[idx]) + nn.functional.cross_entropy(pred_k, k[idx])
        opt.zero_grad()
        loss.backward()
        opt.step()
        if progress is not None and (step % 50 == 0 or step == steps - 1):
            progress(step + 1, steps)
    encoder.eval()
    with torch.no_grad():
        pred_e, pred_k = heads(encoder(x[shapes:]))
    report = PretrainReport(steps, float(10 * (pred_e - e[shapes:]).abs().median()),
                            float((pred_k.argmax(1) == k[shapes:]).float().mean()))
    log.info("PointNet pretrained: extent error %.1f mm, kind accuracy %.2f", report.extent_error_mm,
             report.kind_accuracy)
    return encoder, report


def load_encoder(path: Path = SHIPPED_ENCODER) -> tuple[PointNetEncoder, dict]:
    """A pretrained encoder file (``{"state", "report"}``) and its pretraining report."""
    if not path.is_file():
        raise T2RError(f"{path}: no pretrained geometry encoder (python benchmarks/pretrain_pointnet.py writes it)")
    saved = torch.load(path, map_location="cpu", weights_only=False)
    encoder = PointNetEncoder(saved["state"]["out.1.weight"].shape[0])
    encoder.load_state_dict(saved["state"])
    encoder.eval()
    return encoder, saved["report"]


def object_points(geometry, count: int, *, seed: int = 0) -> np.ndarray:
    """(count, 3) float32 surface points of an `ObjectGeometry` in its object frame (an error when it has none)."""
    if geometry is None:
        raise T2RError("the student needs the object's geometry: give the task (its object)")
    try:
        return geometry.surface_points(count, seed=seed).astype(np.float32)
    except T2RError as exc:
        raise T2RError(f"{exc}: the student's geometry feature is computed from the object's surface") from None
