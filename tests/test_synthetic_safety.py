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

from t2r_toolkit.collect.options import DEFAULT_RATE_HZ
from t2r_toolkit.demo.prepare import prepare
from t2r_toolkit.plugins import get_plugins
from t2r_toolkit.retarget import DEFAULT as DEFAULT_RETARGETER
from t2r_toolkit.retarget.offline import run_retargeter
from t2r_toolkit.retarget.registry import build_retargeter
from t2r_toolkit.sim.objects import scene_builder, task_object_geometry
from t2r_toolkit.sim.reconstruct import Reconstructor
from t2r_toolkit.synth.runner import synthesize


def test_the_quickstart_pick_on_leap_ends_without_a_safety_stop(tmp_path):
    result = synthesize("pick", seed=0, path=tmp_path / "pick.mcap")  # what synthetic:pick streams
    demo = prepare(result.path, DEFAULT_RATE_HZ, touch=False)
    build = scene_builder(demo.meta)
    spec = get_plugins().hands.get("leap")
    retargeter = build_retargeter(DEFAULT_RETARGETER, spec, geometry=task_object_geometry(build, demo.meta.object))
    ref = run_retargeter(retargeter, demo)
    rec = Reconstructor(spec, build, mode="tracked")  # as `HandSim` in the live loop: task tracker on
    model, data = rec.model, rec.data
    table = model.geom(rec.instance.table.geom).id
    hand = np.array([model.geom(g).name.startswith("robot/") for g in range(model.ngeom)])
    t = demo.t - demo.t[0]
    rec.reset(ref.q[0], ref.q_base[0], demo.object_pose[0])
    deepest = 0.0
    for i in range(len(t)):
        rec.step(ref.q[i], ref.q_base[i], float(t[i] - t[i - 1]) if i else model.opt.timestep, demo.object_pose[i])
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
