"""The simulated human hand in a scene: attach it, bind it, drive it, read its keypoints and operator frame.

    scene = new_scene()
    hand = attach_human_hand(scene, HumanHandParams.from_seed(3), side="left", pos=(0, 0, 0.3))
    model = scene.compile()
    hand = hand.bind(model)                   # names -> MuJoCo indices
    data = mujoco.MjData(model)
    hand.set_targets(data, q, base=hand.base_q(T_world_wrist))
    keypoints_operator(model, data)           # (21, 3) [m] in the operator frame

The operator frame (`operator_frame_from_keypoints`): origin at the wrist (kp 0), z towards the middle MCP
(kp 9), x out of the palm, y towards the thumb for a right hand and towards the little finger for a left hand.
The model itself is built in `t2r_toolkit.synth.human.model`.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import mujoco
import numpy as np

from t2r_toolkit.errors import T2RError
from t2r_toolkit.hands.model import BASE_JOINTS
from t2r_toolkit.sim.scene import new_scene
from t2r_toolkit.synth.human.glove import FINGERS, Glove, TaxelPlace, load_glove, place_taxels
from t2r_toolkit.synth.human.model import (
    _FLEXION,
    JOINT_NAMES,
    KEYPOINT_SITES,
    SEGMENTS,
    THUMB_SEGMENTS,
    Side,
    human_hand_mjspec,
    joint_table,
)
from t2r_toolkit.synth.human.params import HumanHandParams

__all__ = ["JOINT_NAMES", "KEYPOINT_SITES", "HumanHand", "attach_human_hand", "build_human_hand",
           "human_hand_mjspec", "human_operator_frame", "keypoints_operator", "operator_frame_from_keypoints"]


# -- attaching into a scene and binding to the compiled model ------------------------------------------
def attach_human_hand(
    scene: mujoco.MjSpec,
    params: HumanHandParams | None = None,
    *,
    side: Side = "right",
    prefix: str = "human/",
    pos=(0.0, 0.0, 0.0),
    quat=(1.0, 0.0, 0.0, 0.0),
    glove: Glove | None = None,
) -> HumanHand:
    """Attach a human hand into ``scene`` under ``prefix``; at zero base joints its wrist (operator) frame sits
    at ``pos`` with orientation ``quat`` (wxyz) in the world. Returns the unbound `HumanHand`: call
    ``hand.bind(scene.compile())`` (or `HumanHand.bind` on any model compiled from the scene)."""
    params = HumanHandParams() if params is None else params
    glove = load_glove() if glove is None else glove
    hand = human_hand_mjspec(params, side=side, glove=glove)
    hand.option.integrator = scene.option.integrator  # the scene's physics wins; no attach conflict
    frame = scene.worldbody.add_frame(pos=list(pos), quat=list(quat))
    scene.attach(hand, prefix=prefix, frame=frame)
    q = np.asarray(quat, float)
    T = np.eye(4)
    T[:3, :3] = _quat_to_mat(q / np.linalg.norm(q))
    T[:3, 3] = pos
    joints = joint_table(params)
    return HumanHand(
        prefix=prefix, side=side, params=params,
        joint_names=tuple(j[0] for j in joints),
        lower=np.array([j[3][0] for j in joints]), upper=np.array([j[3][1] for j in joints]),
        taxels=tuple(place_taxels(params, glove.sides[side], glove)),
        bend_slots=np.asarray(glove.sides[side].bend).copy(),
        T_world_mount=T,
    )


def _quat_to_mat(q: np.ndarray) -> np.ndarray:
    R = np.zeros(9)
    mujoco.mju_quat2Mat(R, np.asarray(q, float))
    return R.reshape(3, 3)


@dataclass(frozen=True, eq=False)
class _Indices:
    model: mujoco.MjModel
    joint_ids: np.ndarray
    qpos_adr: np.ndarray
    dof_adr: np.ndarray
    actuator_ids: np.ndarray
    base_qpos_adr: np.ndarray
    base_actuator_ids: np.ndarray
    palm_body_id: int
    body_ids: np.ndarray
    geom_ids: np.ndarray
    keypoint_site_ids: np.ndarray
    taxel_site_ids: np.ndarray
    taxel_body_ids: np.ndarray


@dataclass(frozen=True, eq=False)
class HumanHand:
    """A human hand in a scene: its names, limits and glove slots, and once `bind` ed, its MuJoCo indices.

    Joint vectors ``q (20,)`` [rad] are in `joint_names` order; `actuator_ids` are the 20 joint actuators then
    the 6 base actuators (as for robot `HandModel`). Taxel arrays are in `taxels` order: fingers thumb..little
    (row-major, tip row first), then the palm rows.
    """

    prefix: str
    side: Side
    params: HumanHandParams
    joint_names: tuple[str, ...]
    lower: np.ndarray
    upper: np.ndarray
    taxels: tuple[TaxelPlace, ...]
    bend_slots: np.ndarray
    """(5,) 1-based slots of the bend sensors, thumb..little."""
    T_world_mount: np.ndarray
    """(4, 4) pose of the wrist frame at zero base joints (the attach frame)."""
    _ix: _Indices | None = field(default=None, repr=False)

    # -- binding -------------------------------------------------------------------------------------
    def bind(self, model: mujoco.MjModel) -> HumanHand:
        """This hand with its names resolved in ``model`` (compiled from the scene it was attached to)."""
        p = self.prefix

        def ids(kind, names, what):
            out = np.array([mujoco.mj_name2id(model, kind, p + n) for n in names], np.intp)
            if (out < 0).any():
                missing = [p + n for n, i in zip(names, out) if i < 0]
                raise T2RError(f"{what} {', '.join(missing[:3])} of the human hand are not in the model; "
                               f"was it attached with prefix {p!r}?")
            return out

        J = mujoco.mjtObj
        joint_ids = ids(J.mjOBJ_JOINT, self.joint_names, "joint(s)")
        base_ids = ids(J.mjOBJ_JOINT, BASE_JOINTS, "joint(s)")
        bodies = ["palm", *(f"thumb_{s}" for s in THUMB_SEGMENTS),
                  *(f"{f}_{s}" for f in FINGERS[1:] for s in SEGMENTS)]
        body_ids = ids(J.mjOBJ_BODY, bodies, "body(ies)")
        geom_ids = np.flatnonzero(np.isin(model.geom_bodyid, body_ids))
        ix = _Indices(
            model=model, joint_ids=joint_ids, qpos_adr=model.jnt_qposadr[joint_ids].copy(),
            dof_adr=model.jnt_dofadr[joint_ids].copy(),
            actuator_ids=ids(J.mjOBJ_ACTUATOR, [f"act_{n}" for n in (*self.joint_names, *BASE_JOINTS)], "actuator(s)"),
            base_qpos_adr=model.jnt_qposadr[base_ids].copy(),
            base_actuator_ids=ids(J.mjOBJ_ACTUATOR, [f"act_{n}" for n in BASE_JOINTS], "actuator(s)"),
            palm_body_id=int(body_ids[0]), body_ids=body_ids, geom_ids=geom_ids,
            keypoint_site_ids=ids(J.mjOBJ_SITE, KEYPOINT_SITES, "site(s)"),
            taxel_site_ids=ids(J.mjOBJ_SITE, [t.site for t in self.taxels], "taxel site(s)"),
            taxel_body_ids=ids(J.mjOBJ_BODY, [t.body for t in self.taxels], "body(ies)"),
        )
        return replace(self, _ix=ix)

    @property
    def bound(self) -> bool:
        return self._ix is not None

    def _i(self) -> _Indices:
        if self._ix is None:
            raise T2RError("the human hand is not bound to a compiled model yet: hand = hand.bind(model)")
        return self._ix

    model = property(lambda self: self._i().model)
    joint_ids = property(lambda self: self._i().joint_ids)
    qpos_adr = property(lambda self: self._i().qpos_adr)
    dof_adr = property(lambda self: self._i().dof_adr)
    actuator_ids = property(lambda self: self._i().actuator_ids)
    base_qpos_adr = property(lambda self: self._i().base_qpos_adr)
    base_actuator_ids = property(lambda self: self._i().base_actuator_ids)
    palm_body_id = property(lambda self: self._i().palm_body_id)
    body_ids = property(lambda self: self._i().body_ids)
    """(16,) the hand's bodies: palm, thumb metacarpal..distal, then index..little proximal..distal."""
    geom_ids = property(lambda self: self._i().geom_ids)
    keypoint_site_ids = property(lambda self: self._i().keypoint_site_ids)
    """(21,) site ids of kp_00..kp_20."""
    taxel_site_ids = property(lambda self: self._i().taxel_site_ids)
    taxel_body_ids = property(lambda self: self._i().taxel_body_ids)

    @property
    def dof(self) -> int:
        return len(self.joint_names)

    @property
    def taxel_slots(self) -> np.ndarray:
        """(N,) 1-based glove slot of every taxel site."""
        return np.array([t.slot for t in self.taxels], np.intp)

    # -- state and control ---------------------------------------------------------------------------
    def set_q(self, data: mujoco.MjData, q: np.ndarray) -> None:
        """Write joint angles ``q (20,)`` [rad] into ``data.qpos`` (DIPs as given: pass `coupled` q)."""
        data.qpos[self.qpos_adr] = q

    def get_q(self, data: mujoco.MjData) -> np.ndarray:
        return data.qpos[self.qpos_adr].copy()

    def coupled(self, q: np.ndarray) -> np.ndarray:
        """``q`` with every DIP set to ``dip_pip_ratio`` * its PIP (unchanged when the DIPs are independent)."""
        q = np.array(q, float)
        ratio = self.params.dip_pip_ratio
        if ratio is not None:
            names = self.joint_names
            for f in FINGERS[1:]:
                q[..., names.index(f"{f}_dip")] = ratio * q[..., names.index(f"{f}_pip")]
        return q

    def clip(self, q: np.ndarray) -> np.ndarray:
        return np.clip(q, self.lower, self.upper)

    def set_targets(self, data: mujoco.MjData, q: np.ndarray | None = None, *, base: np.ndarray | None = None) -> None:
        """Actuator targets: joints ``q (20,)`` [rad] (clipped, DIPs coupled) and/or base joints ``(6,)``."""
        if q is not None:
            data.ctrl[self.actuator_ids[: self.dof]] = self.clip(self.coupled(q))
        if base is not None:
            data.ctrl[self.base_actuator_ids] = base

    def base_q(self, T_world_wrist: np.ndarray) -> np.ndarray:
        """Base joint values ``(6,)`` [m, rad] that put the wrist frame at ``T_world_wrist (4, 4)``:
        slides along the mount frame's axes, then hinges x, y, z (intrinsic XYZ)."""
        T = np.linalg.inv(self.T_world_mount) @ np.asarray(T_world_wrist, float)
        R = T[:3, :3]
        # R = Rx(a) Ry(b) Rz(c)
        b = np.arcsin(np.clip(R[0, 2], -1.0, 1.0))
        a = np.arctan2(-R[1, 2], R[2, 2])
        c = np.arctan2(-R[0, 1], R[0, 0])
        return np.array([*T[:3, 3], a, b, c])

    def set_base(self, data: mujoco.MjData, T_world_wrist: np.ndarray) -> None:
        """Teleport the wrist to ``T_world_wrist`` and hold it there (qpos and the base actuator targets)."""
        q = self.base_q(T_world_wrist)
        data.qpos[self.base_qpos_adr] = q
        data.ctrl[self.base_actuator_ids] = q

    def flexion(self, data: mujoco.MjData) -> np.ndarray:
        """(5,) summed flexion [rad] of each finger's bend-sensor joints, thumb..little."""
        return _FLEXION @ data.qpos[self.qpos_adr]

    # -- keypoints ----------------------------------------------------------------------------------
    def keypoints_world(self, data: mujoco.MjData) -> np.ndarray:
        """(21, 3) [m] keypoint positions in the world (after mj_kinematics / mj_step)."""
        return data.site_xpos[self.keypoint_site_ids].copy()

    def operator_frame(self, data: mujoco.MjData) -> np.ndarray:
        """T_world_wrist (4, 4): the operator frame from the keypoints (see `operator_frame_from_keypoints`)."""
        return operator_frame_from_keypoints(self.keypoints_world(data), self.side)

    def keypoints_operator(self, data: mujoco.MjData) -> np.ndarray:
        """(21, 3) [m] keypoints in the operator frame."""
        return to_frame(self.operator_frame(data), self.keypoints_world(data))

    def __repr__(self) -> str:
        return (f"HumanHand(side={self.side!r}, prefix={self.prefix!r}, scale={self.params.scale:.3f}, "
                f"dof={self.dof}, taxels={len(self.taxels)}, bound={self.bound})")


def operator_frame_from_keypoints(keypoints_world: np.ndarray, side: Side) -> np.ndarray:
    """T_world_wrist (4, 4) from 21 keypoints (world) [m]: origin at kp 0, z towards kp 9 (middle MCP), y along
    the knuckle line (kp 17 -> kp 5, little to index) for a right hand and the reverse for a left hand,
    orthogonalised to z; x = y x z, which points out of the palm for both sides."""
    kp = np.asarray(keypoints_world, float)
    z = kp[9] - kp[0]
    z /= np.linalg.norm(z)
    y = kp[5] - kp[17] if side == "right" else kp[17] - kp[5]
    y -= z * (y @ z)
    y /= np.linalg.norm(y)
    T = np.eye(4)
    T[:3, :3] = np.column_stack([np.cross(y, z), y, z])
    T[:3, 3] = kp[0]
    return T


def to_frame(T_world_frame: np.ndarray, points_world: np.ndarray) -> np.ndarray:
    """Points ``(N, 3)`` from the world into the frame ``T_world_frame``."""
    R, p = T_world_frame[:3, :3], T_world_frame[:3, 3]
    return (np.asarray(points_world) - p) @ R


def _find(model: mujoco.MjModel, prefix: str) -> tuple[np.ndarray, Side]:
    ids = np.array([mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, prefix + n) for n in KEYPOINT_SITES])
    tid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_TEXT, prefix + "side")
    if (ids < 0).any() or tid < 0:
        raise T2RError(f"no human hand with prefix {prefix!r} in the model (sites {prefix}kp_00.."
                       f"{prefix}kp_20 and text {prefix}side)")
    adr, size = model.text_adr[tid], model.text_size[tid]
    side = bytes(model.text_data[adr: adr + size]).split(b"\0")[0].decode()
    return ids, side


def human_operator_frame(model: mujoco.MjModel, data: mujoco.MjData, *, prefix: str = "human/") -> np.ndarray:
    """T_world_wrist (4, 4) of the human hand attached under ``prefix``: origin at kp_00, z towards kp_09,
    x out of the palm, y towards the thumb (right hand) or the little finger (left hand)."""
    ids, side = _find(model, prefix)
    return operator_frame_from_keypoints(data.site_xpos[ids], side)


def keypoints_operator(model: mujoco.MjModel, data: mujoco.MjData, *, prefix: str = "human/") -> np.ndarray:
    """(21, 3) [m] the hand's keypoints (MANO order) in its operator frame."""
    ids, side = _find(model, prefix)
    kp = data.site_xpos[ids]
    return to_frame(operator_frame_from_keypoints(kp, side), kp)


def build_human_hand(params: HumanHandParams | None = None, *, side: Side = "right",
                     prefix: str = "human/", pos=(0.0, 0.0, 0.0), quat=(1.0, 0.0, 0.0, 0.0),
                     scene: mujoco.MjSpec | None = None) -> tuple[mujoco.MjModel, HumanHand]:
    """A hand alone in a `new_scene()` (or in ``scene``), compiled and bound: ``(model, hand)``."""
    scene = new_scene() if scene is None else scene
    hand = attach_human_hand(scene, params, side=side, prefix=prefix, pos=pos, quat=quat)
    model = scene.compile()
    return model, hand.bind(model)


def random_motion(seed: int, frames: int, *, side: str = "right", frames_per_pose: int = 30) -> np.ndarray:
    """(frames, 21, 3) [m] operator-frame keypoints of a seeded human hand moving smoothly (cosine blends of
    ``frames_per_pose`` frames) through random joint configurations: human-like input for retargeting tests and
    benchmarks."""
    from t2r_toolkit.synth.human.params import HumanHandParams

    model, hand = build_human_hand(HumanHandParams.from_seed(seed), side=side)
    data = mujoco.MjData(model)
    rng = np.random.default_rng(seed)
    key = [hand.coupled(rng.uniform(hand.lower, hand.upper)) for _ in range(frames // frames_per_pose + 2)]
    out = []
    for k in range(frames):
        i, a = divmod(k, frames_per_pose)
        w = 0.5 - 0.5 * np.cos(np.pi * a / frames_per_pose)
        hand.set_q(data, hand.clip((1 - w) * key[i] + w * key[i + 1]))
        mujoco.mj_kinematics(model, data)
        out.append(hand.keypoints_operator(data))
    return np.array(out)
