"""The teacher's batched MuJoCo environment: rsl-rl 5.5's `VecEnv` on `mujoco.batch.Batch`.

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

import mujoco
import mujoco.batch
import numpy as np
import torch
from rsl_rl.env import VecEnv
from tensordict import TensorDict

from t2r_toolkit.errors import T2RError
from t2r_toolkit.geometry import quat_error_rotvec
from t2r_toolkit.hands.model import BASE_JOINTS, HandModel
from t2r_toolkit.hands.spec import HandSpec
from t2r_toolkit.sim.reconstruct import ROBOT_PREFIX
from t2r_toolkit.sim.scene import attach_hand, new_scene
from t2r_toolkit.teacher.config import TeacherConfig
from t2r_toolkit.teacher.curriculum import GuidedToFree
from t2r_toolkit.teacher.data import TeacherData, TeacherDataError
from t2r_toolkit.teacher.rewards import TERMS, residual_limits, reward_terms

log = logging.getLogger(__name__)

_UNSTABLE = [int(w) for w in (mujoco.mjtWarning.mjWARN_BADQPOS, mujoco.mjtWarning.mjWARN_BADQVEL,
                              mujoco.mjtWarning.mjWARN_BADQACC)]
_LAYOUT = ("nq", "nv", "nu", "na", "nbody", "njnt", "ngeom", "nsensordata", "neq", "nmocap")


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


def scene_models(spec: HandSpec, data: TeacherData) -> tuple[list[mujoco.MjModel], list]:
    """One compiled scene per demonstration (its task, object and seed; the hand at the origin), with the
    `TaskInstance` it built. All must share one MjData layout (same object, same hand)."""
    from t2r_toolkit.tasks import get_task

    task = get_task(data.task)
    models, instances = [], []
    for d in data.demos:
        scene = new_scene()
        inst = task.build(scene, object=data.object, seed=d.seed, randomize=d.randomize)
        attach_hand(scene, spec, prefix=ROBOT_PREFIX, touch=inst.object_body)
        models.append(scene.compile())
        instances.append(inst)
    first = models[0]
    for d, m in zip(data.demos[1:], models[1:]):
        diff = [f"{k} {getattr(m, k)} vs {getattr(first, k)}" for k in _LAYOUT if getattr(m, k) != getattr(first, k)]
        if diff:
            raise TeacherDataError(f"{d.name}: its scene differs in structure from {data.demos[0].name}'s "
                                   f"({', '.join(diff)}): one teacher per object")
    return models, instances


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

        models, instances = scene_models(spec, data)
        self.models, self.instances = models, instances
        model = self.model = models[0]
        self.hand = HandModel(spec, model, prefix=ROBOT_PREFIX)
        self.dof = dof = spec.dof
        self.num_actions = A = dof + len(BASE_JOINTS)
        self.substeps = max(1, round(1.0 / (data.rate_hz * model.opt.timestep)))
        self.dt = self.substeps * model.opt.timestep

        base_ids = [model.joint(ROBOT_PREFIX + n).id for n in BASE_JOINTS]
        self._q_adr = np.r_[self.hand.qpos_adr, model.jnt_qposadr[base_ids]].astype(int)
        self._v_adr = np.r_[self.hand.dof_adr, model.jnt_dofadr[base_ids]].astype(int)
        self._act = self.hand.actuator_ids.astype(int)
        self._lower = np.r_[self.hand.lower, np.full(6, -np.inf)]
        self._upper = np.r_[self.hand.upper, np.full(6, np.inf)]
        self.a_max = residual_limits(spec)
        self._action_scale = ecfg.actions.scale * self.a_max

        # the object: a free joint (pose = its qpos) or a slide (drawer: pose moves along the joint axis)
        joint = model.joint(instances[0].object_joint)
        self._free_object = int(model.jnt_type[joint.id]) == int(mujoco.mjtJoint.mjJNT_FREE)
        if not self._free_object and int(model.jnt_type[joint.id]) != int(mujoco.mjtJoint.mjJNT_SLIDE):
            raise T2RError(f"task {data.task!r}: the object joint must be free or a slide")
        qa, va = int(joint.qposadr[0]), int(joint.dofadr[0])
        self._obj_q = np.arange(qa, qa + (7 if self._free_object else 1))
        self._obj_v = np.arange(va, va + (6 if self._free_object else 1))

        # references, padded to the longest demonstration by repeating its last frame
        self.lengths = data.lengths
        T = int(self.lengths.max())
        K = len(spec.region_names)
        self._ref_q = np.zeros((D, T, A))
        self._ref_pose = np.zeros((D, T, 7))
        self._ref_obj_q = np.zeros((D, T, len(self._obj_q)))
        self._c_h = np.zeros((D, T, K))
        self._slide = np.zeros((D, 3, 3))  # per demo: body position at q0, joint axis, (q0, 0, 0)
        self._slide_quat = np.zeros((D, 4))
        for i, (d, m, inst) in enumerate(zip(data.demos, models, instances)):
            pad = lambda x: np.concatenate([x, np.repeat(x[-1:], T - len(x), axis=0)])
            self._ref_q[i] = pad(d.q_full)
            self._ref_pose[i] = pad(d.object_pose)
            self._c_h[i] = pad(d.human_contact.astype(float))
            if self._free_object:
                self._ref_obj_q[i] = self._ref_pose[i]
                self._ref_obj_q[i, :, 3:] /= np.linalg.norm(self._ref_obj_q[i, :, 3:], axis=1, keepdims=True)
            else:
                md = mujoco.MjData(m)
                mujoco.mj_forward(m, md)
                body = m.body(inst.object_body).id
                axis = md.xaxis[joint.id].copy()
                self._slide[i] = [md.xpos[body], axis, [md.qpos[qa], 0, 0]]
                self._slide_quat[i] = md.xquat[body]
                self._ref_obj_q[i, :, 0] = md.qpos[qa] + (self._ref_pose[i, :, :3] - md.xpos[body]) @ axis

        self.curriculum = curriculum if curriculum is not None else GuidedToFree(self.lengths, config.curriculum)
        self.max_episode_length = int(T - 1)

        # the batch: one simulation per env, each on its demonstration's scene
        self.demo = np.arange(N) % D
        self.batch = mujoco.batch.Batch(model, N, nthread=ecfg.threads)
        if D > 1:
            self.batch.set_models([models[d] for d in self.demo])
        self._qpos = self.batch.bind("qpos")
        self._qvel = self.batch.bind("qvel")
        self._ctrl = self.batch.bind("ctrl")
        self._sensordata = self.batch.bind("sensordata")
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
        target = np.clip(self._ref_q[d, nxt] + a, self._lower, self._upper)
        self._ctrl[:, self._act] = target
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

    # -- physics ---------------------------------------------------------------------------------------------
    def _simulate(self, guided: np.ndarray, hold: np.ndarray) -> None:
        """One control step: free envs by physics; guided envs with the object held on ``hold`` (N, nq_obj)."""
        b, k = self.batch, self.substeps
        if not guided.any():
            b.step(nstep=k)
            return
        if not guided.all():
            b.step(ids=~guided, nstep=k)
        g = np.flatnonzero(guided)
        rows, held = g[:, None], hold[g]
        for _ in range(k):
            self._qpos[rows, self._obj_q] = held
            self._qvel[rows, self._obj_v] = 0.0
            b.step(ids=guided, nstep=1)
        self._qpos[rows, self._obj_q] = held
        self._qvel[rows, self._obj_v] = 0.0

    def _reset(self, ids: np.ndarray, frames: np.ndarray) -> None:
        """Place envs ``ids`` on their reference at ``frames``, then one physics step towards it (`Reconstructor`)."""
        b = self.batch
        d = self.demo[ids]
        b.reset(ids, stage=int(mujoco.mjtStage.mjSTAGE_NONE))
        self._warn_seen[ids] = self._warning_counts()[ids]
        q = np.clip(self._ref_q[d, frames], self._lower, self._upper)
        rows = ids[:, None]
        self._qpos[rows, self._q_adr] = q
        self._ctrl[rows, self._act] = q
        held = self._ref_obj_q[d, frames]
        self._qpos[rows, self._obj_q] = held
        self._qvel[rows, self._obj_v] = 0.0
        b.forward(ids)
        guided = self.curriculum.guided(d, frames)
        mask = np.zeros(self.num_envs, bool)
        mask[ids] = True
        if guided.any():
            self._qpos[ids[guided][:, None], self._obj_q] = held[guided]
        b.step(ids=mask, nstep=1)
        if guided.any():
            self._qpos[ids[guided][:, None], self._obj_q] = held[guided]
            self._qvel[ids[guided][:, None], self._obj_v] = 0.0
        self._check_stable()
        self._phase[ids] = frames
        forces = self.hand.region_forces(self._sensordata[ids])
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
        q = self._qpos[ids][:, self._obj_q]
        if self._free_object:
            return q.copy()
        d = self.demo[ids]
        x0, axis, q0 = self._slide[d, 0], self._slide[d, 1], self._slide[d, 2, 0]
        return np.concatenate([x0 + axis * (q[:, 0] - q0)[:, None], self._slide_quat[d]], axis=1)

    def _read_state(self) -> None:
        self._c_r_prev = self._c_r.copy()
        self._forces = self.hand.region_forces(self._sensordata)
        self._c_r = self._forces >= self._threshold
        self._pose = self._object_pose()

    def _object_velocity(self) -> np.ndarray:
        v = self._qvel[:, self._obj_v]
        if self._free_object:
            return v.copy()
        return np.concatenate([self._slide[self.demo, 1] * v, np.zeros((self.num_envs, 3))], axis=1)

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
        return self.batch.warning[:, _UNSTABLE, 1].sum(axis=1).astype(np.int64)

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
