"""The student's settings: its data (teacher rollouts with paired noise), its network, its training; presets
``paper``, ``cpu``, ``tiny``.

    cfg = student_preset("cpu", seed=1, geometry=False)     # frozen; the ``w/o geometry`` ablation

The paper (appendix, "Unified retargeter training hyperparameters") fixes H = 16, a 32-D geometry feature, 4 layers
and 8 heads, tactile dropout 0.25, AdamW, batch 128 and lr 3e-4, and the data: joint noise N(0, 0.1^2) applied
identically to the student's reference input and to the teacher's target, 30 teacher trajectories per task,
augmented to 400 rollouts. Every other number is ours; its docstring says why.
"""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import Field

from t2r_toolkit.config import StrictModel
from t2r_toolkit.errors import UnknownNameError

Positive = Annotated[float, Field(gt=0)]
Fraction = Annotated[float, Field(ge=0, le=1)]


class DataConfig(StrictModel):
    """How the teachers' rollouts become (input, target) pairs."""

    rollouts_per_demo: Annotated[int, Field(ge=1)] = 20
    """Noisy re-rolls of each training demonstration (the paper's 400 rollouts over four tasks; the LEAP fleet
    has 20 training demonstrations, so 20 each is 400)."""
    held_out_rollouts_per_demo: Annotated[int, Field(ge=1)] = 4
    """The same for the validation split (the held-out demonstrations): early stopping only."""
    noise_std: Annotated[float, Field(ge=0)] = 0.1
    """[rad] σ of the paired joint noise (paper: N(0, 0.1^2)). Drawn per rollout and joint and held over the
    rollout (a calibration-like offset of the human's retargeted pose), clipped to the joint limits: the same
    offset goes into the teacher's reference (so its targets carry it) and into the student's input."""
    noise_walk_std: Annotated[float, Field(ge=0)] = 0.01
    """[rad] per-frame σ of a slow random walk added on top of the offset (drift within a rollout), so the student
    cannot learn a constant per-rollout difference."""
    max_object_error_m: Positive = 0.05
    """[m] a rollout whose simulated object is further than this from the demonstration on average (over the
    rollout) is dropped: the curriculum's position tolerance, beyond which the teacher has lost the object."""
    points: Annotated[int, Field(ge=16)] = 256
    """Points sampled on the object's surface (object frame) for the geometry feature."""


class ModelConfig(StrictModel):
    """The causal Transformer and its inputs (`t2r_toolkit.distill.model.StudentNet`)."""

    history: Annotated[int, Field(ge=1)] = 16
    """H: frames of causal history at the control rate (paper: 16 at 30 Hz, 0.53 s)."""
    width: Annotated[int, Field(ge=8)] = 64
    """d_model. 64 rather than 128: at batch 1 on one CPU thread 64 is what meets the 0.5 ms budget
    (benchmarks/bench_student.py measures both)."""
    layers: Annotated[int, Field(ge=1)] = 4
    heads: Annotated[int, Field(ge=1)] = 8
    feedforward: Annotated[int, Field(ge=8)] = 128
    dropout: Fraction = 0.1
    """Inside the Transformer (the tactile dropout below is a separate, input-level mask): a few demonstrations per
    object over-fit quickly (validation loss 7x the training loss after 3 epochs without it)."""
    geometry_dim: Annotated[int, Field(ge=1)] = 32
    """The PointNet feature g^o (paper: 32)."""
    geometry: bool = True
    """False: the ``w/o geometry`` ablation (the feature is zeros at train and run time)."""
    contact_head: bool = True
    """False: the ``w/o contact aux.`` ablation (no BCE term; `StudentRetargeter` predicts no contacts)."""
    finetune_geometry: bool = False
    """Train the pretrained PointNet with the student (True) or keep it frozen (False: the feature of each
    object is computed once)."""


class TrainConfig(StrictModel):
    """The distillation loss and optimiser: ``MSE(q) + contact_weight * BCE(c_R)`` (paper eq. 8)."""

    contact_weight: Annotated[float, Field(ge=0)] = 0.5
    """λ_c (the paper gives none). The MSE is on normalised residuals (about 1 per dimension at the start), the
    BCE about 0.7 at chance: 0.5 weighs the two alike."""
    tactile_dropout: Fraction = 0.25
    """Probability that a training window's whole c_H input is masked (paper: 0.25), so the student also runs
    without a glove (`Observation.touch` None)."""
    batch_size: Annotated[int, Field(ge=1)] = 128
    learning_rate: Positive = 3e-4
    weight_decay: Annotated[float, Field(ge=0)] = 0.01
    """AdamW's (torch's default)."""
    max_epochs: Annotated[int, Field(ge=1)] = 40
    steps_per_epoch: Annotated[int, Field(ge=1)] = 400
    """Windows are drawn at random (any end frame of any rollout); an epoch is this many batches, then validation."""
    patience: Annotated[int, Field(ge=1)] = 6
    """Early stopping: epochs without a better validation loss."""
    grad_clip: Positive = 1.0


class StudentConfig(StrictModel):
    preset: str = "paper"
    data: DataConfig = DataConfig()
    model: ModelConfig = ModelConfig()
    train: TrainConfig = TrainConfig()
    seed: int = 0
    pretrain: Literal["shipped", "primitives"] = "shipped"
    """The PointNet: ``shipped`` (pretrained once on primitives and the task objects, in the package) or
    ``primitives`` (pretrain a new one in the run, `t2r_toolkit.distill.geometry.pretrain_encoder`)."""

    def changed(self, **changes) -> StudentConfig:
        """A validated copy with nested fields replaced: ``cfg.changed(model={"geometry": False})``."""
        data = self.model_dump()
        for key, value in changes.items():
            data[key] = {**data[key], **value} if isinstance(value, dict) else value
        return StudentConfig.model_validate(data)


PRESETS: dict[str, StudentConfig] = {
    # the paper's table with our width; hours on a CPU
    "paper": StudentConfig(),
    # 10-20 minutes on a 2-core CPU (0.18 s per batch of 128 x 16 frames): short epochs, the same network
    "cpu": StudentConfig(preset="cpu", train=TrainConfig(max_epochs=40, steps_per_epoch=100, patience=5)),
    # seconds: tests and smoke runs, not for learning
    "tiny": StudentConfig(preset="tiny", data=DataConfig(rollouts_per_demo=2, held_out_rollouts_per_demo=1, points=64,
                                                           max_object_error_m=10.0),
                          model=ModelConfig(history=4, width=16, layers=1, heads=2, feedforward=16),
                          train=TrainConfig(batch_size=16, max_epochs=2, steps_per_epoch=3, patience=1)),
}


def student_preset(name: str, *, seed: int | None = None, geometry: bool = True, contact_head: bool = True,
                   finetune_geometry: bool | None = None) -> StudentConfig:
    """A preset with the ablation switches applied (``geometry=False``: no g^o; ``contact_head=False``: no BCE)."""
    if name not in PRESETS:
        raise UnknownNameError("student preset", name, list(PRESETS))
    changes: dict = {"model": {"geometry": geometry, "contact_head": contact_head}}
    if finetune_geometry is not None:
        changes["model"]["finetune_geometry"] = finetune_geometry
    if seed is not None:
        changes["seed"] = seed
    return PRESETS[name].changed(**changes)
