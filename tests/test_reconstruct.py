"""Contact reconstruction: a pinch touches the pinching regions only; an open hand away touches nothing."""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np
import pytest

from t2r_toolkit.errors import T2RError
from t2r_toolkit.hands.model import build_hand
from t2r_toolkit.plugins import get_plugins
from t2r_toolkit.sim.reconstruct import Reconstructor

# A LEAP pinch found by search: index and thumb pads 30 mm apart, facing each other.
PINCH = np.array([-0.011, 1.176, 0.528, 0.045, 0, 0, 0, 0, 0, 0, 0, 0, 1.112, 0.721, 0.201, 0.61])
INDEX, THUMB = [0, 1, 2, 3], [12, 13, 14, 15]


@dataclass(frozen=True)
class Ball:
    """The smallest scene a reconstruction needs: one free object (no task metric)."""

    object_body: str = "ball"
    object_joint: str = "ball_free"


def pinch_gap() -> tuple[np.ndarray, float, np.ndarray]:
    """Midpoint between the index and thumb pads at `PINCH`, the gap [m], and a squeezing pose.

    The squeeze moves each pad's closest point 8 mm towards the midpoint (through its finger's Jacobian),
    so both pads press the object held there.
    """
    hand = build_hand(get_plugins().hands.get("leap"))
    model, data = hand.model, mujoco.MjData(hand.model)
    hand.set_q(data, PINCH)
    mujoco.mj_forward(model, data)
    fromto = np.zeros(6)
    gap = mujoco.mj_geomDistance(model, data, model.geom("index_tip_pad").id, model.geom("thumb_tip_pad").id,
                                 0.1, fromto)
    centre = 0.5 * (fromto[:3] + fromto[3:])
    squeeze = PINCH.copy()
    for point, pad, joints in ((fromto[:3], "index_tip_pad", INDEX), (fromto[3:], "thumb_tip_pad", THUMB)):
        jac = np.zeros((3, model.nv))
        mujoco.mj_jac(model, data, jac, None, point, model.geom_bodyid[model.geom(pad).id])
        step = 0.008 * (centre - point) / np.linalg.norm(centre - point)
        squeeze[joints] += np.linalg.pinv(jac[:, hand.dof_adr[joints]]) @ step
    return centre, gap, squeeze


def reconstructor(centre, radius, **kw) -> Reconstructor:
    def build(scene):
        body = scene.worldbody.add_body(name="ball", pos=list(centre))
        body.add_freejoint(name="ball_free")
        body.add_geom(type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[radius, 0, 0], mass=0.05)
        return Ball()
    return Reconstructor(get_plugins().hands.get("leap"), build, track_task=False, **kw)


def run(rec: Reconstructor, q_from, q_to, pose, seconds=1.0, rate=30.0):
    t = np.arange(int(seconds * rate)) / rate
    alpha = np.clip(t / (0.6 * seconds), 0, 1)[:, None]
    q = (1 - alpha) * q_from + alpha * q_to
    return rec.run(t, q, np.zeros((len(t), 6)), np.tile(pose, (len(t), 1)))


def test_a_pinch_touches_thumb_and_index_only():
    centre, gap, squeeze = pinch_gap()
    assert 0.02 < gap < 0.04
    rec = reconstructor(centre, 0.5 * gap)
    out = run(rec, PINCH, squeeze, np.r_[centre, 1, 0, 0, 0])
    regions = list(out.regions)
    touched = {regions[k] for k in np.flatnonzero(out.contact[-1])}
    assert touched == {"thumb_tip", "index_tip"}, out.forces[-1]
    assert np.all(out.forces[-1][[regions.index("thumb_tip"), regions.index("index_tip")]] >= 0.5)
    # tracked: the ball stays where the tracker says
    np.testing.assert_allclose(out.object_pose[-1, :3], centre, atol=1e-9)
    assert out.contact.shape == (30, 8) and out.compute_ms.shape == (30,)


def test_an_open_hand_away_from_the_object_touches_nothing():
    rec = reconstructor([0.3, 0.3, 0.3], 0.03)
    out = run(rec, np.zeros(16), np.zeros(16), np.r_[0.3, 0.3, 0.3, 1, 0, 0, 0])
    assert not out.contact.any() and np.all(out.forces == 0)


def test_the_threshold_is_respected():
    centre, gap, squeeze = pinch_gap()
    light = run(reconstructor(centre, 0.5 * gap), PINCH, squeeze, np.r_[centre, 1, 0, 0, 0])
    forces = light.forces
    assert np.array_equal(light.contact, forces >= 0.5)
    high = run(reconstructor(centre, 0.5 * gap, threshold=float(forces.max()) + 1.0), PINCH, squeeze,
               np.r_[centre, 1, 0, 0, 0])
    assert not high.contact.any() and high.forces.max() > 0.5


def test_free_mode_lets_the_object_fall():
    centre, _, _ = pinch_gap()
    out = run(reconstructor(centre + [0, 0, 0.2], 0.01, mode="free"), np.zeros(16), np.zeros(16),
              np.r_[centre, 1, 0, 0, 0], seconds=0.5)
    assert out.object_pose[-1, 2] < out.object_pose[0, 2] - 0.1  # nothing holds it


def test_guided_mode_holds_the_object_after_guide_after():
    centre, _, _ = pinch_gap()
    pose = np.r_[centre + [0, 0, 0.2], 1, 0, 0, 0]
    out = run(reconstructor(centre + [0, 0, 0.2], 0.01, mode="guided", guide_after=0.2), np.zeros(16),
              np.zeros(16), pose, seconds=0.6)
    t = out.t
    assert out.object_pose[t < 0.2][-1, 2] < pose[2] - 0.01      # fell during the free prefix
    np.testing.assert_allclose(out.object_pose[t > 0.25, :3], np.tile(pose[:3], ((t > 0.25).sum(), 1)), atol=1e-9)


def test_bad_mode_and_missing_poses():
    with pytest.raises(T2RError, match="expected tracked, free or guided"):
        reconstructor([0, 0, 0], 0.01, mode="kinematic")
    with pytest.raises(T2RError, match="needs guide_after"):
        reconstructor([0, 0, 0], 0.01, mode="guided")
    rec = reconstructor([0.3, 0.3, 0.3], 0.01)
    with pytest.raises(T2RError, match="needs object poses"):
        rec.run(np.arange(3) / 30, np.zeros((3, 16)), np.zeros((3, 6)), None)
