"""An independent check of the compiled MuJoCo hand: its forward kinematics against Pinocchio's.

Pinocchio reads the hand's model file itself (URDF, or MJCF) and never sees MuJoCo's import:
a mimic coupling lost or inverted, a fused body, a frame put on the wrong link or a site
offset dropped by the import all show up as a keypoint frame that the two disagree on.
Mimic joints are set in Pinocchio from the URDF's ``<mimic>`` tags (read with yourdfpy) and in
MuJoCo from the compiled joint equalities, so the coupling itself is compared too.

Positions are compared in the base body's frame, at random configurations of the actuated
joints within their limits; the tolerance is `FK_TOLERANCE_M`.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field

import mujoco
import numpy as np

from t2r_toolkit.hands.model import HandModel

log = logging.getLogger(__name__)

FK_TOLERANCE_M = 1e-3
"""[m] largest keypoint-frame disagreement between Pinocchio and the compiled MuJoCo model."""


@dataclass
class CrossCheck:
    """Result of `pinocchio_crosscheck`."""

    checked: list[str] = field(default_factory=list)
    """Keypoint frames compared."""
    max_error_m: dict[str, float] = field(default_factory=dict)
    """Keypoint frame -> largest position disagreement [m] over the sampled configurations."""
    skipped: str = ""
    """Why nothing was compared (Pinocchio cannot read the file), else empty."""
    unmatched: list[str] = field(default_factory=list)
    """Keypoint frames Pinocchio has no frame for (not compared)."""

    @property
    def worst(self) -> tuple[str, float]:
        if not self.max_error_m:
            return "", 0.0
        frame = max(self.max_error_m, key=self.max_error_m.__getitem__)
        return frame, self.max_error_m[frame]


def _pinocchio_model(hand: HandModel):
    import pinocchio as pin

    path = hand.spec.model_path
    if path.suffix.lower() == ".urdf":
        return pin.buildModelFromUrdf(str(path))
    return pin.buildModelFromMJCF(str(path))


def _mimic(hand: HandModel) -> dict[str, tuple[str, float, float]]:
    """The model file's own mimic couplings (URDF ``<mimic>``); an MJCF states them as MuJoCo equalities."""
    if hand.spec.model_path.suffix.lower() != ".urdf":
        return {}
    from t2r_toolkit.hands.urdf import mimic_of, read_urdf

    return mimic_of(read_urdf(hand.spec.model_path).robot)


def _mujoco_equalities(model: mujoco.MjModel, data: mujoco.MjData) -> None:
    """Set every joint driven by a joint equality from its leader: q1 = c0 + c1 q2 + c2 q2^2 + ..."""
    for e in range(model.neq):
        if model.eq_type[e] != mujoco.mjtEq.mjEQ_JOINT:
            continue
        j1, j2 = model.eq_obj1id[e], model.eq_obj2id[e]
        c = model.eq_data[e, :5]
        q2 = data.qpos[model.jnt_qposadr[j2]] if j2 >= 0 else 0.0
        data.qpos[model.jnt_qposadr[j1]] = c[0] + c[1] * q2 + c[2] * q2**2 + c[3] * q2**3 + c[4] * q2**4


def pinocchio_crosscheck(hand: HandModel, *, samples: int = 20, seed: int = 0) -> CrossCheck:
    """Keypoint-frame positions (in the base body's frame) of MuJoCo and Pinocchio at random poses."""
    import pinocchio as pin

    out = CrossCheck()
    try:
        pm = _pinocchio_model(hand)
    except Exception as exc:  # Pinocchio's parsers raise plain RuntimeErrors/ValueErrors
        out.skipped = f"Pinocchio cannot read {hand.spec.model_path.name}: {str(exc).splitlines()[0][:200]}"
        return out
    pdata = pm.createData()
    model, data = hand.model, mujoco.MjData(hand.model)
    mimic = _mimic(hand)
    frames: list[tuple[str, int, int]] = []  # (name, keypoint row, pinocchio frame id)
    for row, kp in enumerate(hand.spec.keypoints):
        if pm.existFrame(kp.frame):
            frames.append((kp.frame, row, pm.getFrameId(kp.frame)))
        else:
            out.unmatched.append(kp.frame)
    base = hand.spec.base.body
    if not pm.existFrame(base):
        out.skipped = f"Pinocchio has no frame for the base body {base!r}"
        return out
    base_frame = pm.getFrameId(base)

    rng = np.random.default_rng(seed)
    lo, hi = hand.lower.copy(), hand.upper.copy()
    unlimited = ~model.jnt_limited[hand.joint_ids].astype(bool) | ~np.isfinite(lo) | ~np.isfinite(hi)
    lo[unlimited], hi[unlimited] = -np.pi, np.pi
    names = hand.spec.joints
    errors = np.zeros(len(frames))
    for k in range(samples + 1):
        q = np.clip(np.zeros(hand.dof), lo, hi) if k == 0 else rng.uniform(lo, hi)
        data.qpos[:] = model.qpos0
        hand.set_q(data, q)
        _mujoco_equalities(model, data)
        mujoco.mj_kinematics(model, data)
        values = dict(zip(names, q))
        for joint, (leader, multiplier, offset) in mimic.items():
            values[joint] = multiplier * values.get(leader, 0.0) + offset
        pq = pin.neutral(pm)
        for j in range(1, pm.njoints):
            value = values.get(pm.names[j])
            if value is None:
                continue
            idx, nq = pm.joints[j].idx_q, pm.joints[j].nq
            pq[idx:idx + nq] = [np.cos(value), np.sin(value)] if nq == 2 else [value]
        pin.framesForwardKinematics(pm, pdata, pq)
        T_base = pdata.oMf[base_frame]
        R_mj = data.xmat[hand.base_body_id].reshape(3, 3)
        p_mj = data.xpos[hand.base_body_id]
        positions = hand.keypoint_positions(data)
        for i, (_, row, fid) in enumerate(frames):
            p_pin = T_base.actInv(pdata.oMf[fid]).translation
            p_mujoco = R_mj.T @ (positions[row] - p_mj)
            errors[i] = max(errors[i], float(np.linalg.norm(p_pin - p_mujoco)))
    out.checked = [name for name, _, _ in frames]
    out.max_error_m = {name: float(e) for (name, _, _), e in zip(frames, errors)}
    return out
