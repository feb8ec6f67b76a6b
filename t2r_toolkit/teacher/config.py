"""The teacher's settings: reward scales, observation groups, curriculum, PPO; presets ``paper``, ``cpu``, ``tiny``.

    cfg = preset("cpu", no_tactile=True, iterations=300)    # frozen; `cfg.runner_cfg()` is rsl-rl's dict
    cfg.reward.tactile                                       # 0.0: the ``--no-tactile`` ablation

Every number lives here with the reason for its value. The paper (appendix, PPO table) fixes the PPO settings of
``paper``; it gives no reward weights, so ours are chosen so that a 5 cm position error, a 0.5 rad rotation error
and a contact pattern wrong in every region each cost about 1 per step.
"""

from __future__ import annotations

from typing import Annotated, Literal, get_args

from pydantic import Field, field_validator

from t2r_toolkit.config import StrictModel
from t2r_toolkit.errors import UnknownNameError
from t2r_toolkit.sim.reconstruct import CONTACT_THRESHOLD_N

Positive = Annotated[float, Field(gt=0)]
NonNeg = Annotated[float, Field(ge=0)]
Fraction = Annotated[float, Field(gt=0, le=1)]

POLICY_GROUPS = ("joint_state", "reference", "tactile_preference", "object", "contacts", "phase")
"""Observation groups the actor sees (rsl-rl ``obs_groups["actor"]``)."""
CRITIC_GROUPS = (*POLICY_GROUPS, "privileged")
"""The critic also sees privileged simulator state (region forces, guided flag, curriculum, last residual)."""


class RewardConfig(StrictModel):
    """``r = λ1 r_obj + λ2 r_tac + λ3 r_act`` (paper eq. 6); term names are the logged ``reward/<term>``."""

    object: NonNeg = 1.0
    """λ1: object-motion tracking."""
    tactile: NonNeg = 1.0
    """λ2: tactile preference (0 is the ``--no-tactile`` ablation)."""
    action: NonNeg = 1.0
    """λ3: residual beyond the hand file's penalty-free range."""
    position_weight: Positive = 400.0
    """w_p [1/m^2]: a 5 cm object position error costs 1."""
    rotation_weight: Positive = 4.0
    """w_r [1/rad^2]: a 0.5 rad object rotation error costs 1."""
    position_error_cap: Positive = 0.05
    """[m] the position error saturates here, at the curriculum's tolerance (`CurriculumConfig.position_tolerance`,
    -1 per step): an object further off is out of control either way, and a reset that starts the hand inside
    the object can fling it metres away; unbounded, one such env's squared error outweighs a whole batch.
    Measured on synthetic pick (docs/teacher.md, "the error caps"): at 20 cm (-16 per step) the value loss had a
    median of 1,105 and the checkpoints collapsed between saves; at 5 cm it was 15. Runs written before kept
    their 0.2 (the manifest has every setting)."""
    rotation_error_cap: Positive = 0.52
    """[rad] (30°, the curriculum's rotation tolerance) the same for rotation (-1.08 per step)."""
    transition_weight: NonNeg = 0.5
    """λΔ: weight of the contact-transition term D(Δc_H, Δc_R) against the state term D(c_H, c_R)."""
    contact_threshold: Positive = CONTACT_THRESHOLD_N
    """[N] a robot region is in contact at this net force (the paper's 0.5 N, as `t2r eval`)."""


class ObservationConfig(StrictModel):
    """Named observation groups (see `POLICY_GROUPS`) and their scales."""

    window: Annotated[int, Field(ge=1, le=32)] = 3
    """Frames of reference and tactile preference ahead of the current one that the policy sees."""
    joint_velocity_scale: Positive = 0.05
    """[s/rad] joint velocities of a few rad/s come out O(0.1)."""
    object_velocity_scale: Positive = 1.0
    force_scale: Positive = 0.1
    """[1/N] region forces (critic only), clipped at 10 after scaling."""


class ActionConfig(StrictModel):
    """Residual actions: ``a = scale * a_max * clip(u, -clip, clip)``, ``q_tar = q_ref + a``.

    ``u`` is the policy output (initial std 0.8), ``a_max`` the hand file's residual limits, so ``u = ±1`` is the
    edge of the penalty-free range on every joint, whatever its unit (rad, m)."""

    scale: Positive = 1.0
    clip: Positive = 3.0
    """The residual never exceeds 3 penalty-free ranges: wilder targets only destabilise the contacts."""


class CurriculumConfig(StrictModel):
    """Guided-to-free dynamics (paper stage 3): the object is free up to frame T_f, held on its reference after.

    T_f grows by ``step`` (a fraction of the demonstration) once ``success_rate`` of the last ``window`` free
    segments of that demonstration kept the object within the tolerances, until T_f = T (all free)."""

    enabled: bool = True
    """False is the ``--no-curriculum`` ablation: free dynamics from the first frame."""
    initial: Fraction = 0.1
    """T_f / T at the start of training."""
    step: Fraction = 0.1
    success_rate: Fraction = 0.8
    window: Annotated[int, Field(ge=1)] = 64
    """Free segments per demonstration judged at once (about a few rollouts' worth)."""
    min_free_frames: Annotated[int, Field(ge=1)] = 5
    """A segment shorter than this (an episode that started just before T_f) proves nothing and is not counted."""
    position_tolerance: Positive = 0.05
    """[m] largest object position error of a segment that counts as controlled: the object is still in hand,
    following its reference. Measured on synthetic pick (cube, LEAP): the kinematic reference's one successful
    free lift peaks at 39 mm and 23°, the failed ones drop the cube 0.2 m; a 2 cm / 20° tolerance stopped T_f at
    the lift (49 % of the demonstrations) even for the successful one."""
    rotation_tolerance: Positive = 0.52
    """[rad] (30°) the same for rotation."""
    extra_iterations: Annotated[int, Field(ge=0)] = 0
    """After ``TeacherConfig.iterations``, train on (a checkpoint interval at a time) while some demonstration's
    T_f < T, for at most this many more iterations. 0: stop at ``iterations`` wherever T_f is (a fixed budget, as
    the ablations compare variants); the run's manifest records each demonstration's final T_f / T either way."""
    prefix_starts: Annotated[float, Field(ge=0, le=1)] = 0.5
    """Share of episode starts drawn inside the free prefix (the rest anywhere), while it is shorter than the whole
    trajectory: uniform starts would rarely run through a short prefix, so T_f would hardly ever be judged."""


class WarpConfig(StrictModel):
    """MuJoCo Warp's settings (``EnvConfig.backend = "warp"``)."""

    device: str = "cuda"
    """Warp device: ``cuda`` (the first GPU; an error where there is none), ``cuda:1``, or ``cpu`` (Warp's CPU
    device: minutes of kernel compilation, about 100 physics steps/s; for tests)."""
    nconmax: Annotated[int, Field(ge=1)] = 64
    """Contacts per world (MuJoCo Warp's buffers are fixed; an overflow stops the run, naming this setting)."""
    njmax: Annotated[int, Field(ge=1)] = 256
    """Constraint rows per world."""
    graph: bool = True
    """Replay a control step's physics steps as one captured graph (a CUDA graph; on Warp's CPU device its CPU
    graph, 20x faster there than launching kernel by kernel, bit-identical)."""


class EnvConfig(StrictModel):
    num_envs: Annotated[int, Field(ge=1)] = 200
    rate_hz: Positive = 30.0
    """Control rate [Hz]: the demonstrations are resampled to it (the pose tracker's 30 Hz, as `t2r eval`)."""
    random_start: bool = True
    """Episodes start at a random frame of their demonstration (MTBench-style); False: at frame 0."""
    threads: Annotated[int, Field(ge=0)] = 0
    """`mujoco.batch.Batch` threads; 0 = all CPUs."""
    backend: Literal["mujoco", "warp"] = "mujoco"
    """The physics: C MuJoCo (`mujoco.batch.Batch` on CPU threads) or MuJoCo Warp (GPU worlds; the ``warp``
    extra), behind the same env (`t2r_toolkit.teacher.physics`)."""
    warp: WarpConfig = WarpConfig()
    observations: ObservationConfig = ObservationConfig()
    actions: ActionConfig = ActionConfig()


class PPOConfig(StrictModel):
    """rsl-rl 5.5 `OnPolicyRunner` settings (paper table: Parallel environments ... Entropy coefficient)."""

    num_steps_per_env: Annotated[int, Field(ge=1)] = 512
    num_learning_epochs: Annotated[int, Field(ge=1)] = 5
    num_mini_batches: Annotated[int, Field(ge=1)] = 4
    hidden_dims: tuple[int, ...] = (1024, 1024, 512)
    activation: Literal["elu", "relu", "tanh", "selu", "lrelu"] = "elu"
    learning_rate: Positive = 3e-4
    clip_param: Positive = 0.2
    max_grad_norm: Positive = 1.0
    gamma: Fraction = 0.96
    lam: Fraction = 0.95
    init_std: Positive = 0.8
    desired_kl: Positive = 0.016
    entropy_coef: NonNeg = 0.0
    value_loss_coef: Positive = 1.0
    schedule: Literal["adaptive", "fixed"] = "adaptive"
    obs_normalization: bool = True
    save_interval: Annotated[int, Field(ge=1)] = 50


Reference = Literal["kinematic:contact", "kinematic"]
REFERENCES = get_args(Reference)
"""`TeacherConfig.reference` values: registered retargeter names (`t2r eval --retargeter`)."""
_LEGACY_REFERENCES = {"contact": "kinematic:contact", "hand": "kinematic"}
"""The names run folders written before the one retargeter registry used."""


class TeacherConfig(StrictModel):
    preset: str = "paper"
    reference: Reference = "kinematic:contact"
    """The kinematic reference the residual is added to: ``kinematic:contact`` (object-aware: the fingertips the
    human holds on the object are put on it) or ``kinematic`` (the hand motion alone). Measured on synthetic pick (LEAP, 4 demonstrations, free replay): ``hand`` opens the human's
    pinch by the hand scale and completes 1 of 4 (F1 23 %); ``contact`` completes 3 of 4 (F1 55 %)."""
    env: EnvConfig = EnvConfig()
    reward: RewardConfig = RewardConfig()
    curriculum: CurriculumConfig = CurriculumConfig()
    ppo: PPOConfig = PPOConfig()
    iterations: Annotated[int, Field(ge=1)] = 1500
    seed: int = 0
    device: str = "cpu"
    """Torch device of the policy update (the physics runs on the CPU threads either way)."""

    @field_validator("reference", mode="before")
    @classmethod
    def _legacy_reference(cls, value):
        return _LEGACY_REFERENCES.get(value, value)

    def runner_cfg(self) -> dict:
        """A fresh rsl-rl runner dict (the runner mutates the one it gets)."""
        p = self.ppo
        model = {"class_name": "MLPModel", "hidden_dims": list(p.hidden_dims), "activation": p.activation,
                 "obs_normalization": p.obs_normalization}
        actor = {**model, "distribution_cfg": {"class_name": "GaussianDistribution", "init_std": p.init_std,
                                               "std_type": "scalar"}}
        return {
            "num_steps_per_env": p.num_steps_per_env,
            "save_interval": p.save_interval,
            "obs_groups": {"actor": list(POLICY_GROUPS), "critic": list(CRITIC_GROUPS)},
            "actor": actor,
            "critic": dict(model),
            "algorithm": {"class_name": "PPO", "num_learning_epochs": p.num_learning_epochs,
                          "num_mini_batches": p.num_mini_batches, "clip_param": p.clip_param, "gamma": p.gamma,
                          "lam": p.lam, "learning_rate": p.learning_rate, "schedule": p.schedule,
                          "desired_kl": p.desired_kl, "entropy_coef": p.entropy_coef,
                          "value_loss_coef": p.value_loss_coef, "max_grad_norm": p.max_grad_norm},
            "check_for_nan": True,
            "seed": self.seed,
        }

    def changed(self, **changes) -> TeacherConfig:
        """A validated copy with nested fields replaced: ``cfg.changed(reward={"tactile": 0.0})``."""
        data = self.model_dump()
        for key, value in changes.items():
            data[key] = {**data[key], **value} if isinstance(value, dict) else value
        return TeacherConfig.model_validate(data)


PRESETS: dict[str, TeacherConfig] = {
    # the paper's appendix table; a GPU-scale job (about 190 s per iteration of 200 x 512 steps on 2 CPU cores)
    "paper": TeacherConfig(),
    # learns on a 2-core CPU: few envs, short rollouts, a small net; the physics dominates the wall time.
    # Two PPO settings differ from the paper's, both measured on synthetic pick (benchmarks/teacher_repro.py):
    # - a fixed learning rate: on 512-sample mini-batches the adaptive schedule's KL estimate exceeded 2 x 0.016
    #   on most updates and drove the rate to rsl-rl's 1e-5 floor within 10 iterations, so 200 learned nothing;
    # - init std 0.3: 0.8 of the penalty-free range is 0.2 rad of joint and 1.6 cm of wrist noise every control
    #   step, which shakes every grasp loose before the policy can learn to hold one.
    "cpu": TeacherConfig(
        preset="cpu", iterations=300,
        env=EnvConfig(num_envs=32),
        curriculum=CurriculumConfig(window=16),
        ppo=PPOConfig(num_steps_per_env=64, num_mini_batches=4, hidden_dims=(256, 256, 128), save_interval=25,
                      schedule="fixed", init_std=0.3)),
    # seconds: CI smoke runs of the whole loop, not for learning
    "tiny": TeacherConfig(
        preset="tiny", iterations=2,
        env=EnvConfig(num_envs=4, threads=1),
        curriculum=CurriculumConfig(window=4, min_free_frames=1),
        ppo=PPOConfig(num_steps_per_env=8, num_mini_batches=2, num_learning_epochs=2, hidden_dims=(32, 32),
                      save_interval=1)),
}


def preset(name: str, *, no_tactile: bool = False, no_curriculum: bool = False, iterations: int | None = None,
           seed: int | None = None, reference: str | None = None) -> TeacherConfig:
    """A preset with the ablation switches applied (``--no-tactile``: λ2 = 0; ``--no-curriculum``: all free)."""
    if name not in PRESETS:
        raise UnknownNameError("teacher preset", name, list(PRESETS))
    cfg = PRESETS[name]
    changes: dict = {}
    if no_tactile:
        changes["reward"] = {"tactile": 0.0}
    if no_curriculum:
        changes["curriculum"] = {"enabled": False}
    if iterations is not None:
        changes["iterations"] = iterations
    if seed is not None:
        changes["seed"] = seed
    if reference is not None:
        if reference not in REFERENCES:
            raise UnknownNameError("teacher reference", reference, list(REFERENCES))
        changes["reference"] = reference
    return cfg.changed(**changes) if changes else cfg
