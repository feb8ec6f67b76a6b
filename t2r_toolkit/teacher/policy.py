"""A trained teacher: its run folder's policy, and closed-loop rollouts in free dynamics.

    teacher = Teacher.load("runs/pick_cube")                 # the latest checkpoint
    rollouts = teacher.rollouts()                            # one per demonstration, from frame 0, object free
    rollouts[0].q_target                                     # (T, A) what the teacher commanded

A rollout runs the deterministic policy (the Gaussian's mean; ``action_noise`` adds exploration noise to the
normalised action for data augmentation) in a `TeacherEnv` with the curriculum off, so the object moves by physics
from start to end, as in the paper's evaluations.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import torch

from t2r_toolkit.errors import T2RError
from t2r_toolkit.hands.spec import HandSpec
from t2r_toolkit.teacher.config import CRITIC_GROUPS, POLICY_GROUPS, CurriculumConfig, TeacherConfig
from t2r_toolkit.teacher.curriculum import GuidedToFree
from t2r_toolkit.teacher.data import DemoReference, TeacherData
from t2r_toolkit.teacher.env import TeacherEnv
from t2r_toolkit.teacher.run import RunFolder


@dataclass(frozen=True, eq=False)
class Rollout:
    """One closed-loop episode over a whole demonstration; T rows (frame 0 is the reset state)."""

    demo: str
    t: np.ndarray
    """(T,) [s]"""
    q_target: np.ndarray
    """(T, A) [rad, m] joint targets sent (hand joints clipped to their limits), then the base."""
    contact: np.ndarray
    """(T, K) bool: c_R"""
    forces: np.ndarray
    """(T, K) [N]"""
    object_pose: np.ndarray
    """(T, 7) simulated object pose."""
    reward: np.ndarray
    """(T,) the step rewards (0 at frame 0)."""
    policy_ms: np.ndarray
    """(T,) [ms] policy inference per step, batch-wide (0 at frame 0)."""


def _hand(name: str) -> HandSpec:
    from t2r_toolkit.plugins import get_plugins

    return get_plugins().hands.get(name)


class Teacher:
    def __init__(self, run: RunFolder, spec: HandSpec, data: TeacherData, config: TeacherConfig, checkpoint: Path):
        self.run, self.spec, self.data, self.config, self.checkpoint = run, spec, data, config, checkpoint
        probe = self.make_env(num_envs=1, data=replace(data, demos=data.demos[:1]))
        self.actor = self._actor(probe)

    @classmethod
    def load(cls, run: str | Path, checkpoint: str | Path | None = None) -> Teacher:
        """The teacher of a run folder at its latest checkpoint (or ``checkpoint``)."""
        folder = RunFolder(run)
        manifest = folder.manifest()
        path = Path(checkpoint) if checkpoint is not None else folder.latest_checkpoint()
        if not path.is_file():
            raise T2RError(f"{path}: no such teacher checkpoint")
        return cls(folder, _hand(manifest["hand"]), folder.data(), folder.config(), path)

    def at(self, checkpoint: str | Path) -> Teacher:
        """The same run's teacher at another checkpoint (its data and settings shared, its actor loaded)."""
        path = Path(checkpoint)
        if not path.is_file():
            raise T2RError(f"{path}: no such teacher checkpoint")
        return Teacher(self.run, self.spec, self.data, self.config, path)

    def _actor(self, env: TeacherEnv):
        from rsl_rl.models import MLPModel

        actor_cfg = dict(self.config.runner_cfg()["actor"])
        actor_cfg.pop("class_name")
        groups = {"actor": list(POLICY_GROUPS), "critic": list(CRITIC_GROUPS)}
        actor = MLPModel(env.get_observations(), groups, "actor", env.num_actions, **actor_cfg)
        state = torch.load(self.checkpoint, map_location="cpu", weights_only=False)
        actor.load_state_dict(state["actor_state_dict"])
        actor.eval()
        return actor

    def make_env(self, num_envs: int | None = None, *, data: TeacherData | None = None, free: bool = True,
                 random_start: bool = False, seed: int = 0) -> TeacherEnv:
        """An env of this teacher (by default: free dynamics from frame 0, as evaluations run)."""
        data = self.data if data is None else data
        cur = GuidedToFree(data.lengths, CurriculumConfig(enabled=False)) if free else None
        return TeacherEnv(self.spec, data, self.config, num_envs=num_envs or len(data.demos), curriculum=cur,
                          random_start=random_start, seed=seed)

    @torch.inference_mode()
    def act(self, obs) -> torch.Tensor:
        """The deterministic action (the policy's mean) for observations of a `TeacherEnv`."""
        return self.actor(obs)

    def rollouts(self, data: TeacherData | None = None, *, count: int = 1, action_noise: float = 0.0,
                 seed: int = 0) -> list[Rollout]:
        """``count`` free-dynamics episodes per demonstration of ``data`` (default: the teacher's own)."""
        data = self.data if data is None else data
        if data.hand != self.data.hand or data.object != self.data.object or data.task != self.data.task:
            raise T2RError(f"this teacher is for {self.data.task}/{self.data.object} on {self.data.hand}, the "
                           f"demonstrations are {data.task}/{data.object} on {data.hand}")
        if abs(data.rate_hz - self.data.rate_hz) > 1e-9:
            raise T2RError(f"this teacher runs at {self.data.rate_hz} Hz, the demonstrations are at {data.rate_hz} Hz")
        D = len(data.demos)
        env = self.make_env(num_envs=D * count, data=data)
        rng = np.random.default_rng(seed)
        N, T = env.num_envs, int(data.lengths.max())
        A, K = env.num_actions, len(data.regions)
        q_tar, contact = np.zeros((N, T, A)), np.zeros((N, T, K), bool)
        forces, pose, reward, ms = np.zeros((N, T, K)), np.zeros((N, T, 7)), np.zeros((N, T)), np.zeros((N, T))
        start = env.current()
        q_tar[:, 0], contact[:, 0], forces[:, 0], pose[:, 0] = start.q_target, start.contact, start.forces, \
            start.object_pose
        obs = env.get_observations()
        rows = np.arange(N)
        for k in range(1, T):
            t0 = time.perf_counter()
            action = self.act(obs)
            ms[:, k] = 1000 * (time.perf_counter() - t0)
            if action_noise > 0:
                action = action + torch.from_numpy(rng.normal(0, action_noise, action.shape).astype(np.float32))
            obs, _, _, _ = env.step(action)
            last = env.last
            live = last.frame == k  # envs whose demonstration is shorter have finished
            r = rows[live]
            q_tar[r, k], contact[r, k], forces[r, k] = last.q_target[live], last.contact[live], last.forces[live]
            pose[r, k], reward[r, k] = last.object_pose[live], last.reward[live]
        out = []
        for i in range(N):
            d: DemoReference = data.demos[env.demo[i]]
            n = d.frames
            out.append(Rollout(d.name, d.t, q_tar[i, :n], contact[i, :n], forces[i, :n], pose[i, :n], reward[i, :n],
                               ms[i, :n]))
        return out
