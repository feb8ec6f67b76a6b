"""The teacher's batched MuJoCo environment: rsl-rl 5.5's `VecEnv` on `mujoco.batch.Batch` (C MuJoCo, CPU threads) or
MuJoCo Warp's worlds (``EnvConfig.backend = "warp"``, GPUs), behind `t2r_toolkit.teacher.physics`.

    env = TeacherEnv(spec, data, preset("cpu"))        # N envs, each assigned one demonstration (env i -> i % D)
    obs = env.get_observations()                       # TensorDict of the named groups (see `config.POLICY_GROUPS`)
    obs, rew, dones, extras = env.step(actions)        # actions (N, A): normalised residuals

One control step of env i at frame p of its demonstration d (A = hand joints + 6 base joints):

1. the residual ``a = scale * a_max * clip(u, -c, c)`` on the reference's next frame: ``q_tar = q_ref[p+1] + a``
   (hand joints clipped to their limits, as `Reconstructor` does), written to the position actuators;
2. ``round(1 / (rate * timestep))`` physics steps; the object moves by physics if ``p + 1 <= T_f`` (the curriculum's
   free prefix), else it is held on its reference ``x_ref[p+1]`` before every physics step and after the last one,
   with zero velocity (`Reconstructor`'s guided hold);
3. rewards against frame p+1 (`t2r_toolkit.teacher.rewards`), contacts from the region sensors at 0.5 N;
4. the frame advances; at the demonstration's last frame the episode times out and the env restarts at a random
   frame (or frame 0) of the same demonstration, placed on the reference (hand at ``q_ref``, object at ``x_ref``).

The frame *is* ``episode_length_buf``: assigning it (rsl-rl's ``learn(init_at_random_ep_len=True)`` does) moves
every env whose value changed onto the reference at that frame, so episodes always index their reference from it.
A reset runs one physics step towards the frame's targets, as `Reconstructor.run` does for its first frame, so a
zero-residual rollout from frame 0 is exactly `Reconstructor` in free mode (the kinematic baseline).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np
import torch
from rsl_rl.env import VecEnv
from tensordict import TensorDict

from t2r_toolkit.errors import T2RError
from t2r_toolkit.geometry import quat_error_rotvec
from t2r_toolkit.hands.model import BASE_JOINTS
from t2r_toolkit.hands.spec import HandSpec
from t2r_toolkit.sim.handsim import HandObjectScene
from t2r_toolkit.teacher.config import TeacherConfig
from t2r_toolkit.teacher.curriculum import GuidedToFree
from t2r_toolkit.teacher.data import TeacherData, TeacherDataError
from t2r_toolkit.teacher.physics import make_physics
from t2r_toolkit.teacher.rewards import TERMS, residual_limits, reward_terms

log = logging.getLogger(__name__)


class TeacherNaNError(T2RError):
    """A non-finite observation, reward or action, or a simulation MuJoCo had to reset: training stops."""


@dataclass(frozen=True)
class StepRecord:
    """What the last `TeacherEnv.step` did, per env, before any reset (for rollouts and the distillation export)."""

    demo: np.ndarray
    """(N,) demonstration index."""
    frame: np.ndarray
    """(N,) the frame the step went to."""
    q_target: np.ndarray
    """(N, A) q_tar = q_ref + a sent to the actuators (hand joints clipped), then the base."""
    contact: np.ndarray
    """(N, K) bool: c_R after the step."""
    forces: np.ndarray
    """(N, K) [N]"""
    object_pose: np.ndarray
    """(N, 7) after the step."""
    guided: np.ndarray
    """(N,) bool: the object was held on its reference."""
    reward: np.ndarray
    terms: dict


def demo_scenes(spec: HandSpec, data: TeacherData) -> list[HandObjectScene]:
    """One hand + task scene per demonstration (its task, object and seed). All must share one MjData layout (same
    object, same hand) to be stepped in one batch."""
    from t2r_toolkit.tasks import get_task

    task = get_task(data.task)
    scenes = [HandObjectScene(spec, lambda scene, d=d: task.build(scene, object=data.object, seed=d.seed,
                                                                 randomize=d.randomize)) for d in data.demos]
    for d, scene in zip(data.demos[1:], scenes[1:]):
        diff = scenes[0].same_layout(scene)
        if diff:
            raise TeacherDataError(f"{d.name}: its scene differs in structure from {data.demos[0].name}'s "
                                   f"({', '.join(diff)}): one teacher per object")
    return scenes


class TeacherEnv(VecEnv):
    """N environments of one hand, one object and its demonstrations (see the module docstring)."""

    def __init__(self, spec: HandSpec, data: TeacherData, config: TeacherConfig, *, num_envs: int | None = None,
                 curriculum: GuidedToFree | None = None, random_start: bool | None = None, device: str = "cpu",
                 seed: int | None = None):
        data.check(spec)
        ecfg = config.env
        if abs(ecfg.rate_hz - data.rate_hz) > 1e-9:
            raise TeacherDataError(f"the teacher data is at {data.rate_hz} Hz, the settings ask for {ecfg.rate_hz} Hz: "
                                   "rebuild the data at the control rate")
        self.spec, self.data, self.config = spec, data, config
        self.cfg = config.model_dump()
        self.device = device
        self.num_envs = N = int(num_envs or ecfg.num_envs)
        self.random_start = ecfg.random_start if random_start is None else random_start
        self.rng = np.random.default_rng(config.seed if seed is None else seed)
        D = len(data.demos)

        self.scenes = scenes = demo_scenes(spec, data)
        self.scene = scene = scenes[0]
        self.models = [sc.model for sc in scenes]
        model = self.model = scene.model
        self.hand = scene.hand
        self.dof = dof = spec.dof
        self.num_actions = A = dof + len(BASE_JOINTS)
        self.substeps = scene.substeps(data.rate_hz)
        self.dt = self.substeps * model.opt.timestep
        self._q_adr, self._v_adr = scene.q_adr, scene.v_adr
        self.a_max = residual_limits(spec)
        self._action_scale = ecfg.actions.scale * self.a_max
        self._free_object = scene.object_free

        # references, padded to the longest demonstration by repeating its last frame
        self.lengths = data.lengths
        T = int(self.lengths.max())
        K = len(spec.region_names)
        self._ref_q = np.zeros((D, T, A))
        self._ref_pose = np.zeros((D, T, 7))
        self._ref_obj_q = np.zeros((D, T, len(scene.object_qadr)))
        self._c_h = np.zeros((D, T, K))
        self._slide = np.stack([sc.slide for sc in scenes])  # (D, 11) per demo (`HandObjectScene.slide`)
        for i, d in enumerate(data.demos):
            pad = lambda x: np.concatenate([x, np.repeat(x[-1:], T - len(x), axis=0)])
            self._ref_q[i] = pad(d.q_full)
            self._ref_pose[i] = pad(d.object_pose)
            self._c_h[i] = pad(d.human_contact.astype(float))
            self._ref_obj_q[i] = scene.object_q(self._ref_pose[i], self._slide[i])

        self.curriculum = curriculum if curriculum is not None else GuidedToFree(self.lengths, config.curriculum)
        self.max_episode_length = int(T - 1)

        # the physics: one simulation per env, each on its demonstration's scene (`physics`: C MuJoCo or Warp)
        self.demo = np.arange(N) % D
        self.physics = make_physics(ecfg.backend, [self.models[d] for d in self.demo], scene.object_qadr,
                                    scene.object_vadr, threads=ecfg.threads, warp=ecfg.warp)
        self._qpos, self._qvel = self.physics.qpos, self.physics.qvel
        self._ctrl, self._sensordata = self.physics.ctrl, self.physics.sensordata
        self._threshold = config.reward.contact_threshold
        W = config.env.observations.window
        self._offsets = np.arange(1, W + 1)

        self._phase = np.zeros(N, np.int64)
        self._phase_t = torch.from_numpy(self._phase)
        self._c_r = np.zeros((N, K), bool)
        self._forces = np.zeros((N, K))
        self._pose = np.zeros((N, 7))
        self._u = np.zeros((N, A))
        self._err_pos = np.zeros(N)
        self._err_rot = np.zeros(N)
        self._free_frames = np.zeros(N, int)
        self._warn_seen = np.zeros(N, np.int64)
        self.steps = 0
        """Control steps taken by the whole batch since construction (errors name the step by this 0-based count)."""
        self.last: StepRecord | None = None
        self._reset(np.arange(N), self._start_frames(np.arange(N)))

    # -- rsl-rl VecEnv ------------------------------------------------------------------------------------
    @property
    def episode_length_buf(self) -> torch.Tensor:
        """(N,) long: each env's current frame of its demonstration (shares memory with the env's state)."""
        return self._phase_t

    @episode_length_buf.setter
    def episode_length_buf(self, value) -> None:
        frames = torch.as_tensor(value).detach().cpu().numpy().astype(np.int64).reshape(self.num_envs)
        frames = np.clip(frames, 0, self.lengths[self.demo] - 2)
        moved = np.flatnonzero(frames != self._phase)
        if len(moved):
            self._reset(moved, frames[moved])

    def get_observations(self) -> TensorDict:
        return self._observations()

    def step(self, actions: torch.Tensor):
        u = actions.detach().to("cpu", torch.float64).numpy().reshape(self.num_envs, self.num_actions)
        self._check_finite("the policy's action", u)
        clip = self.config.env.actions.clip
        u = np.clip(u, -clip, clip)
        a = self._action_scale * u
        d, p = self.demo, self._phase
        nxt = p + 1
        target = self.scene.set_targets(self._ctrl, self._ref_q[d, nxt] + a)
        guided = self.curriculum.guided(d, nxt)
        self._simulate(guided, self._ref_obj_q[d, nxt])
        self._check_stable()
        self._read_state()
        ref = self._ref_pose[d, nxt]
        terms = reward_terms(self.config.reward, pos=self._pose[:, :3], quat=self._pose[:, 3:], ref_pos=ref[:, :3],
                             ref_quat=ref[:, 3:], c_h=self._c_h[d, nxt], c_r=self._c_r, c_h_prev=self._c_h[d, p],
                             c_r_prev=self._c_r_prev, a=a, a_max=self.a_max)
        self._check_finite("the reward", terms.total[:, None])
        self.last = StepRecord(d.copy(), nxt.copy(), target, self._c_r.copy(), self._forces.copy(), self._pose.copy(),
                               guided, terms.total, terms.weighted)
        self._curriculum_step(guided, nxt, terms)
        self._phase[:] = nxt
        self._u = u
        dones = nxt >= self.lengths[d] - 1
        done_ids = np.flatnonzero(dones)
        if len(done_ids):
            self._reset(done_ids, self._start_frames(done_ids))
        obs = self._observations()
        dones_t = torch.from_numpy(dones).to(self.device)
        extras = {"time_outs": dones_t.clone(), "log": self._log(terms, guided)}
        rew = torch.from_numpy(terms.total.astype(np.float32)).to(self.device)
        self.steps += 1
        return obs, rew, dones_t.long(), extras

    def current(self) -> StepRecord:
        """Every env's state now (after a reset: frame p placed on its reference), as a `StepRecord` whose target is
        the clipped reference at p and whose reward is zero."""
        d, p = self.demo, self._phase
        zero = np.zeros(self.num_envs)
        return StepRecord(d.copy(), p.copy(), self.scene.clip(self._ref_q[d, p]), self._c_r.copy(), self._forces.copy(),
                          self._pose.copy(), self.curriculum.guided(d, p), zero, {name: zero for name in TERMS})

    # -- physics ---------------------------------------------------------------------------------------------
    def _simulate(self, guided: np.ndarray, hold: np.ndarray) -> None:
        """One control step: free envs by physics; guided envs with the object held on ``hold`` (N, nq_obj)."""
        self.physics.simulate(guided, hold, self.substeps)

    def _reset(self, ids: np.ndarray, frames: np.ndarray) -> None:
        """Place envs ``ids`` on their reference at ``frames``, then one physics step towards it (`Reconstructor`)."""
        b = self.physics
        d = self.demo[ids]
        b.reset(ids)
        self._warn_seen[ids] = self._warning_counts()[ids]
        rows = ids[:, None]
        self.scene.place_hand(self._qpos, self._ctrl, self._ref_q[d, frames], rows)
        held = self._ref_obj_q[d, frames]
        self.scene.hold(self._qpos, self._qvel, held, rows)
        b.forward(ids)
        guided = self.curriculum.guided(d, frames)
        mask = np.zeros(self.num_envs, bool)
        mask[ids] = True
        if guided.any():
            self._qpos[ids[guided][:, None], self.scene.object_qadr] = held[guided]
        b.step(mask, 1)
        if guided.any():
            self.scene.hold(self._qpos, self._qvel, held[guided], ids[guided][:, None])
        self._check_stable()
        self._phase[ids] = frames
        forces = self.scene.region_forces(self._sensordata[ids])
        self._forces[ids] = forces
        self._c_r[ids] = forces >= self._threshold
        self._pose[ids] = self._object_pose(ids)
        self._u[ids] = 0.0
        self._err_pos[ids] = 0.0
        self._err_rot[ids] = 0.0
        self._free_frames[ids] = 0

    def _start_frames(self, ids: np.ndarray) -> np.ndarray:
        """Frame 0, or MTBench-style random frames; a share of them inside the curriculum's free prefix."""
        if not self.random_start:
            return np.zeros(len(ids), np.int64)
        d = self.demo[ids]
        frames = self.rng.integers(0, self.lengths[d] - 1)
        cfg = self.config.curriculum
        prefix_end = np.maximum(self.curriculum.free_until[d] - cfg.min_free_frames, 0) + 1
        running = self.curriculum.free_until[d] < self.lengths[d] - 1
        in_prefix = (self.rng.random(len(ids)) < cfg.prefix_starts) & running
        return np.where(in_prefix, self.rng.integers(0, prefix_end), frames).astype(np.int64)

    def _object_pose(self, ids=slice(None)) -> np.ndarray:
        return self.scene.object_pose(self._qpos[ids], self._slide[self.demo[ids]])

    def _read_state(self) -> None:
        self._c_r_prev = self._c_r.copy()
        self._forces = self.scene.region_forces(self._sensordata)
        self._c_r = self._forces >= self._threshold
        self._pose = self._object_pose()

    def _object_velocity(self) -> np.ndarray:
        return self.scene.object_velocity(self._qvel, self._slide[self.demo])

    # -- observations ------------------------------------------------------------------------------------------
    def _observations(self) -> TensorDict:
        ocfg = self.config.env.observations
        d, p = self.demo, self._phase
        last = self.lengths[d] - 1
        q = self._qpos[:, self._q_adr]
        qd = self._qvel[:, self._v_adr]
        idx = np.minimum(p[:, None] + self._offsets[None, :], last[:, None])
        ref_now = self._ref_pose[d, p]
        pos, quat = self._pose[:, :3], self._pose[:, 3:]
        nxt = np.minimum(p + 1, last)
        groups = {
            "joint_state": np.concatenate([q, ocfg.joint_velocity_scale * qd], axis=1),
            "reference": (self._ref_q[d[:, None], idx] - q[:, None, :]).reshape(self.num_envs, -1),
            "tactile_preference": np.concatenate([self._c_h[d, p][:, None], self._c_h[d[:, None], idx]],
                                                 axis=1).reshape(self.num_envs, -1),
            "object": np.concatenate([pos - ref_now[:, :3], quat_error_rotvec(quat, ref_now[:, 3:]),
                                      pos - q[:, self.dof:self.dof + 3], self._ref_pose[d, nxt, :3] - pos,
                                      ocfg.object_velocity_scale * self._object_velocity()], axis=1),
            "contacts": self._c_r.astype(float),
            "phase": (p / last)[:, None],
            "privileged": np.concatenate([np.clip(ocfg.force_scale * self._forces, 0.0, 10.0),
                                          self.curriculum.guided(d, nxt)[:, None].astype(float),
                                          self.curriculum.fraction[d][:, None], self._u], axis=1),
        }
        for name, value in groups.items():
            self._check_finite(f"observation group {name!r}", value)
        return TensorDict({k: torch.from_numpy(v.astype(np.float32)).to(self.device) for k, v in groups.items()},
                          batch_size=[self.num_envs], device=self.device)

    # -- bookkeeping -------------------------------------------------------------------------------------------
    def _curriculum_step(self, guided: np.ndarray, nxt: np.ndarray, terms) -> None:
        free = ~guided
        self._err_pos = np.where(free, np.maximum(self._err_pos, terms.position_error), self._err_pos)
        self._err_rot = np.where(free, np.maximum(self._err_rot, terms.rotation_error), self._err_rot)
        self._free_frames += free
        d = self.demo
        end = free & (nxt >= np.minimum(self.curriculum.free_until[d], self.lengths[d] - 1))
        counted = end & (self._free_frames >= self.config.curriculum.min_free_frames)
        if counted.any():
            ccfg = self.config.curriculum
            ok = (self._err_pos <= ccfg.position_tolerance) & (self._err_rot <= ccfg.rotation_tolerance)
            for demo in self.curriculum.record(d[counted], ok[counted]):
                log.info("curriculum: %s is free up to frame %d of %d", self.data.demos[demo].name,
                         self.curriculum.free_until[demo], self.lengths[demo] - 1)
        self._err_pos[end] = 0.0
        self._err_rot[end] = 0.0
        self._free_frames[end] = 0

    def _log(self, terms, guided: np.ndarray) -> dict[str, float]:
        out = {f"reward/{name}": float(terms.weighted[name].mean()) for name in TERMS}
        out["reward/total"] = float(terms.total.mean())
        free = ~guided
        if free.any():
            out["metrics/position_error_mm"] = 1000 * float(terms.position_error[free].mean())
            out["metrics/rotation_error_deg"] = float(np.degrees(terms.rotation_error[free].mean()))
        out["metrics/contact_mismatch"] = float(terms.contact_mismatch.mean())
        out["curriculum/free_fraction"] = float(self.curriculum.fraction.mean())
        out["curriculum/guided_envs"] = float(guided.mean())
        return out

    def _where(self, i: int) -> str:
        d = self.demo[i]
        return f"env {i} (demo {self.data.demos[d].name!r}, frame {self._phase[i]}) at step {self.steps}"

    def _check_finite(self, what: str, value: np.ndarray) -> None:
        bad = ~np.isfinite(value).reshape(len(value), -1).all(axis=1)
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            more = f" (and {int(bad.sum()) - 1} more envs)" if bad.sum() > 1 else ""
            raise TeacherNaNError(f"{what} is not finite in {self._where(i)}{more}")

    def _warning_counts(self) -> np.ndarray:
        return self.physics.unstable()

    def _check_stable(self) -> None:
        """MuJoCo resets a simulation whose state blew up (and counts a warning): that is garbage, stop."""
        counts = self._warning_counts()
        grew = counts > self._warn_seen
        if grew.any():
            i = int(np.flatnonzero(grew)[0])
            raise TeacherNaNError(f"the simulation became unstable (NaN/Inf in the state; MuJoCo reset it) in "
                                  f"{self._where(i)}")
        self._warn_seen = counts

    # -- checkpoints -------------------------------------------------------------------------------------------
    def state_dict(self) -> dict:
        """What a checkpoint needs besides the networks: the curriculum and the step counter."""
        return {"curriculum": self.curriculum.state_dict(), "steps": int(self.steps),
                "demos": [d.name for d in self.data.demos]}

    def load_state_dict(self, state: dict) -> None:
        if state.get("demos") != [d.name for d in self.data.demos]:
            raise T2RError(f"environment state is for demonstrations {state.get('demos')}, this env has "
                           f"{[d.name for d in self.data.demos]}")
        self.curriculum.load_state_dict(state["curriculum"])
        self.steps = int(state["steps"])
        ids = np.arange(self.num_envs)
        self._reset(ids, self._start_frames(ids))
