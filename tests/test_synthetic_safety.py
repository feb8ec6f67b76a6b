"""The README quickstart's episode (``t2r collect --hand leap``: the synthetic demonstrator's pick, seed 0, retargeted
with ``kinematic:contact`` and simulated with the tracked object at 60 Hz) ends without a safety stop.

It ended at 25 % completion with LEAP's middle fingertip 5.0-5.5 mm into the table (or a 105 N table contact):
the scaled targets put that fingertip 30 mm below the table top and the links of the fingers curled beside the cube
10-13 mm into it, and the tracked cube, held on its pose, shoved the hand onto the table. The same stages run here
offline on the same demonstration (the live loop's reconstruction equals an offline one on its targets:
``tests/test_collect.py``), which takes seconds instead of the episode's 12 s of real time.
"""

from __future__ import annotations

import mujoco
import numpy as np
import pytest
from conftest import LEAP_TOML

from t2r_toolkit.collect.options import DEFAULT_RATE_HZ
from t2r_toolkit.demo.prepare import prepare
from t2r_toolkit.hands.model import LIMIT_SOLIMP, LIMIT_SOLREF, build_hand
from t2r_toolkit.hands.spec import load_hand_spec
from t2r_toolkit.plugins import get_plugins
from t2r_toolkit.retarget import DEFAULT as DEFAULT_RETARGETER
from t2r_toolkit.retarget.offline import run_retargeter
from t2r_toolkit.retarget.registry import build_retargeter
from t2r_toolkit.sim.objects import scene_builder, task_object_geometry
from t2r_toolkit.sim.reconstruct import Reconstructor
from t2r_toolkit.synth.runner import synthesize


def tracked_run(hand: str, task: str, seed: int, folder):
    """The synthetic demonstration ``task``/``seed`` retargeted with the default retargeter and simulated as the live
    loop does (tracked object, task tracker on): the `Reconstructor`, and an iterator that steps it frame by frame."""
    demo = prepare(synthesize(task, seed=seed, path=folder / f"{task}_{seed}.mcap").path, DEFAULT_RATE_HZ,
                   touch=False)
    build = scene_builder(demo.meta)
    spec = get_plugins().hands.get(hand)
    ref = run_retargeter(build_retargeter(DEFAULT_RETARGETER, spec,
                                          geometry=task_object_geometry(build, demo.meta.object)), demo)
    rec = Reconstructor(spec, build, mode="tracked")  # as `HandSim` in the live loop: task tracker on
    t = demo.t - demo.t[0]

    def frames():
        rec.reset(ref.q[0], ref.q_base[0], demo.object_pose[0])
        for i in range(len(t)):
            rec.step(ref.q[i], ref.q_base[i], float(t[i] - t[i - 1]) if i else rec.model.opt.timestep,
                     demo.object_pose[i])
            yield i

    return rec, frames()


def test_the_quickstart_pick_on_leap_ends_without_a_safety_stop(tmp_path):
    rec, frames = tracked_run("leap", "pick", 0, tmp_path)  # what synthetic:pick streams
    model, data = rec.model, rec.data
    table = model.geom(rec.instance.table.geom).id
    hand = np.array([model.geom(g).name.startswith("robot/") for g in range(model.ngeom)])
    deepest = 0.0
    for _ in frames:
        for c in range(data.ncon):
            g1, g2 = data.contact.geom[c]
            if (g1 == table and hand[g2]) or (g2 == table and hand[g1]):
                deepest = max(deepest, -float(data.contact.dist[c]))
    assert rec.tracker.failed() is None, rec.tracker.failed()
    assert rec.tracker.completion() == 1.0
    assert deepest < 0.002, f"the hand went {deepest * 1000:.1f} mm into the table (the task stops at 5 mm)"


def test_the_fixtures_come_with_the_objects_geometry():
    """The object-aware retargeter gets the scene's fixtures with the object: the pick's table, world frame."""
    from t2r_toolkit.tasks.base import get_task

    task = get_task("pick")
    geometry = task_object_geometry(lambda scene: task.build(scene, seed=0), "cube")
    model = geometry.fixtures().compile()
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    (top,) = [data.geom_xpos[g][2] + model.geom_size[g][2] for g in range(model.ngeom)]
    assert abs(top - task.config.table.top_z) < 1e-9


@pytest.mark.parametrize("task, seed", [("wipe", 0), ("rotate", 1), ("drawer", 1)])
def test_allegro_synthetic_episodes_end_without_a_joint_limit_stop(tmp_path, task, seed):
    """These three ended in safety stops on Allegro: a finger pressing the held object was pushed 0.05-0.10 rad past
    its range by the contact (MuJoCo's default soft limit on a 20-40 g link). With the hand joints' hard limits
    (`LIMIT_SOLREF`) they run to the end inside the task's 0.05 rad tolerance."""
    rec, frames = tracked_run("allegro", task, seed, tmp_path)
    model = rec.model
    joints = [model.joint(f"robot/{name}") for name in get_plugins().hands.get("allegro").joints]
    lo, hi = np.array([model.jnt_range[j.id] for j in joints]).T
    adr = np.array([j.qposadr[0] for j in joints])
    excess = 0.0
    for _ in frames:
        q = rec.data.qpos[adr]
        excess = max(excess, float(np.max(np.maximum(lo - q, q - hi))))
    assert rec.tracker.failed() is None, rec.tracker.failed()
    assert excess < 0.05, f"a joint went {excess:.3f} rad past its range"


def test_hand_joint_limits_are_hard_stops_unless_the_model_sets_its_own(tmp_path):
    leap = get_plugins().hands.get("leap")
    model = build_hand(leap).model
    for name in leap.joints:
        j = model.joint(name)
        assert tuple(model.jnt_solref[j.id]) == LIMIT_SOLREF and tuple(model.jnt_solimp[j.id]) == LIMIT_SOLIMP
    # a finger at its upper limit, its servo at the limit too, pushed on by 0.3 N m (what the held object put on
    # the Allegro finger that stopped): it stays within 5 mrad (MuJoCo's default limit gave 0.10 rad)
    data = mujoco.MjData(model)
    j = model.joint(leap.joints[2])
    (act,) = [a for a in range(model.nu) if model.actuator_trnid[a, 0] == j.id]
    hi = model.jnt_range[j.id][1]
    data.qpos[j.qposadr[0]], data.ctrl[act] = hi, hi
    data.qfrc_applied[j.dofadr[0]] = 0.3
    for _ in range(250):
        mujoco.mj_step(model, data)
    assert data.qpos[j.qposadr[0]] - hi < 0.005
    # a model's own limit softness is kept
    (tmp_path / "leap_right.toml").write_text(LEAP_TOML.read_text())
    xml = (LEAP_TOML.parent / "leap_right.xml").read_text()
    own = xml.replace('<joint type="hinge" ', '<joint type="hinge" solreflimit="0.03 1" ', 1)
    assert own != xml
    (tmp_path / "leap_right.xml").write_text(own)
    model = build_hand(load_hand_spec(tmp_path / "leap_right.toml")).model
    assert all(tuple(model.jnt_solref[model.joint(n).id]) == (0.03, 1.0) for n in leap.joints)
