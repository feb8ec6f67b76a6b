"""Every registered hand compiles, its names resolve, and its region sensors measure contact."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from t2r_toolkit.hands.check import check_hand
from t2r_toolkit.hands.model import BASE_JOINTS, build_hand
from t2r_toolkit.hands.spec import COLLISION_GEOMS, with_collision
from t2r_toolkit.plugins import get_plugins

HANDS = get_plugins().hands.names()


@pytest.mark.parametrize("name", HANDS)
def test_every_registered_hand_compiles_and_resolves(name):
    spec = get_plugins().hands.get(name)
    result = check_hand(spec)
    assert result.ok, [str(p) for p in result.problems]
    hand = build_hand(spec)
    assert hand.dof == len(spec.joints) and hand.model.nu == hand.dof
    assert hand.region_names == list(spec.tactile_regions)
    assert len(hand.keypoint_ids) == len(spec.keypoints) and min(hand.keypoint_ids, default=0) >= 0
    # one contact sensor per region geom
    sensors = [hand.model.sensor(i).name for i in range(hand.model.nsensor)]
    assert sum(len(r.geoms) for r in spec.tactile_regions.values()) == len(sensors)


@pytest.mark.parametrize("collision", COLLISION_GEOMS)
@pytest.mark.parametrize("name", HANDS)
def test_region_sensor_reads_a_press_on_its_geom_only(name, collision):
    """A free box dropped onto each region geom in turn is felt by that region and no other, with the model's
    collision geoms and with fitted capsules (`t2r_toolkit.hands.primitives`)."""
    spec = with_collision(get_plugins().hands.get(name), collision)
    for k, (region, cfg) in enumerate(spec.tactile_regions.items()):
        forces = _press(spec, cfg.geoms[0])
        assert forces[k] > 0.5, (region, forces)
        others = np.delete(forces, k)
        assert np.all(others < 1e-9), (region, forces)


def _press(spec, geom_name: str) -> np.ndarray:
    """Push a small kinematic sphere up to 12 mm into the geom from a side where nothing else is in the way.

    Returns the peak force of each region during the push (a round pad may slip away from the probe).
    """
    from t2r_toolkit.hands.model import HandModel, hand_mjspec

    mj = hand_mjspec(spec, base="floating")  # a welded palm would be static, and static-static pairs never collide
    model0 = mj.compile()
    data0 = mujoco.MjData(model0)
    rest = HandModel(spec, model0).clip(np.zeros(len(spec.joints)))  # q = 0 may be outside a joint's range
    HandModel(spec, model0).set_q(data0, rest)
    mujoco.mj_forward(model0, data0)
    gid = model0.geom(geom_name).id
    centre = data0.geom_xpos[gid].copy()
    axes = data0.geom_xmat[gid].reshape(3, 3).T
    hit = np.zeros(1, np.int32)
    for d in [*axes, *-axes, *np.eye(3), *-np.eye(3)]:
        start = centre + d * 0.08
        dist = mujoco.mj_ray(model0, data0, start, -d, None, 1, -1, hit)
        if dist > 0 and hit[0] == gid:  # the first thing a probe coming along -d meets is this geom
            surface = start - d * dist
            break
    else:
        pytest.fail(f"no free side to press {geom_name!r} from")
    radius, travel, steps = 0.005, 0.012, 500
    start = surface + d * (radius + 0.001)
    body = mj.worldbody.add_body(name="presser", pos=start, mocap=True)
    body.add_geom(type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[radius, 0, 0])
    model = mj.compile()
    data = mujoco.MjData(model)
    hand = HandModel(spec, model)
    hand.set_q(data, rest)
    data.ctrl[hand.actuator_ids[: hand.dof]] = rest
    peak = np.zeros(len(hand.region_names))
    for i in range(steps):  # the fingers' position actuators resist the push
        data.mocap_pos[0] = start - d * travel * min(1.0, 2 * i / steps)
        mujoco.mj_step(model, data)
        peak = np.maximum(peak, hand.region_forces(data))
    return peak


def test_floating_base_moves_the_hand():
    spec = get_plugins().hands.get("leap_right")
    hand = build_hand(spec, base="floating")
    assert hand.floating and hand.model.nu == hand.dof + 6
    names = [hand.model.joint(i).name for i in range(6)]
    assert names == list(BASE_JOINTS)
    data = mujoco.MjData(hand.model)
    target = np.array([0.05, -0.02, 0.10, 0.3, -0.2, 0.5])
    data.ctrl[hand.actuator_ids[hand.dof:]] = target
    for _ in range(1500):
        mujoco.mj_step(hand.model, data)
    np.testing.assert_allclose(data.qpos[hand.base_qpos_adr], target, atol=2e-3)


def test_position_actuators_track_within_limits():
    spec = get_plugins().hands.get("leap_right")
    hand = build_hand(spec)
    data = mujoco.MjData(hand.model)
    rng = np.random.default_rng(3)
    target = rng.uniform(hand.lower, hand.upper)
    data.ctrl[hand.actuator_ids] = target
    for _ in range(2000):
        mujoco.mj_step(hand.model, data)
    q = hand.get_q(data)
    assert np.all(q >= hand.lower - 1e-3) and np.all(q <= hand.upper + 1e-3)
    # self-collisions may stop a finger short; most joints reach their target
    assert np.mean(np.abs(q - target) < 0.05) > 0.8


@pytest.mark.parametrize("collision", COLLISION_GEOMS)
@pytest.mark.parametrize("base", ["fixed", "floating"])
@pytest.mark.parametrize("name", HANDS)
def test_no_self_contact_at_rest(name, base, collision):
    """Overlapping palm and finger-base boxes (or their capsules) must not collide, whether the hand is welded or
    floating."""
    hand = build_hand(with_collision(get_plugins().hands.get(name), collision), base=base)
    data = mujoco.MjData(hand.model)
    hand.set_q(data, hand.clip(np.zeros(hand.dof)))
    mujoco.mj_forward(hand.model, data)
    pairs = [(hand.model.geom(c.geom1).name, hand.model.geom(c.geom2).name) for c in data.contact[:data.ncon]]
    assert pairs == []
    assert np.all(hand.region_forces(data) == 0)


def test_a_fitted_region_geom_still_feels_a_press():
    """A region on geoms the capsule fit replaces (LEAP's index distal bracket plate, its palm pad 3): the sensors
    follow the geoms by name, so the press is felt by that region and no other."""
    spec = get_plugins().hands.get("leap_right")
    regions = {**spec.tactile_regions,
               "index_tip": spec.tactile_regions["index_tip"].model_copy(update={"geoms": ["fingertip_0"]})}
    spec = with_collision(spec.model_copy(update={"tactile_regions": regions}), "capsules")
    model = build_hand(spec).model
    for k, region in enumerate(spec.tactile_regions):
        geom = spec.tactile_regions[region].geoms[0]
        if geom not in ("fingertip_0", "palm_pad_3"):
            continue
        assert model.geom(geom).type[0] == mujoco.mjtGeom.mjGEOM_CAPSULE  # fitted, not the model's box
        forces = _press(spec, geom)
        assert forces[k] > 0.5 and np.all(np.delete(forces, k) < 1e-9), (region, forces)
