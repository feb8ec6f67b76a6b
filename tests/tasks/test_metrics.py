"""Each completion metric and failure rule against hand-built trials: object states are set kinematically
(`mj_forward`, no stepping), and a "probe hand" (one sphere on three slide joints, prefix ``probe/``) stands in
for a hand where a stage needs one."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from t2r_toolkit.errors import T2RError
from t2r_toolkit.sim.scene import new_scene
from t2r_toolkit.tasks import get_task

PROBE_R = 0.01  # [m]
FAR = (0.0, 0.35, 0.5)  # [m] a probe position away from everything


class Trial:
    """A task scene with a probe hand, driven by setting states and calling `mj_forward`."""

    def __init__(self, task_name: str, *, object: str | None = None, task=None, probe: bool = True):
        scene = new_scene()
        self.task = task if task is not None else get_task(task_name)
        self.inst = self.task.build(scene, object=object, seed=0, randomize=False)
        if probe:
            body = scene.worldbody.add_body(name="probe/base")
            for name, axis in zip("xyz", np.eye(3)):
                body.add_joint(name=f"probe/{name}", type=mujoco.mjtJoint.mjJNT_SLIDE, axis=axis, range=[-1, 1])
            body.add_geom(name="probe/tip", type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[PROBE_R, 0, 0])
        self.model = scene.compile()
        self.data = mujoco.MjData(self.model)
        self.tracker = self.inst.tracker(self.model, hands=("probe/",) if probe else ())
        self.t = 0.0
        self.obj = self.model.body(self.inst.object_body).id
        if probe:
            self.probe_adr = self.model.joint("probe/x").qposadr[0]
            self.probe(FAR)

    @property
    def pose0(self) -> np.ndarray:
        return np.array(self.inst.object.pose_world)

    def probe(self, pos) -> None:
        self.data.qpos[self.probe_adr:self.probe_adr + 3] = pos

    def set(self, pos=None, quat=None, *, probe=None, press: float = 0.0, qvel=None) -> None:
        """Put the object (and the probe) somewhere, then update the tracker once."""
        pose = self.pose0.copy()
        if pos is not None:
            pose[:3] = pos
        if quat is not None:
            pose[3:] = quat
        self.inst.set_object_pose(self.model, self.data, pose, qvel=qvel)
        if probe is not None:
            self.probe(probe)
        self.data.xfrc_applied[:] = 0
        self.data.xfrc_applied[self.obj, 2] = -press  # [N] a hand pressing down
        self.update()

    def update(self) -> None:
        mujoco.mj_forward(self.model, self.data)
        self.t += 0.02
        self.tracker.update(self.model, self.data, self.t)


def yaw(deg: float) -> np.ndarray:
    a = math.radians(deg)
    return np.array([math.cos(a / 2), 0, 0, math.sin(a / 2)])


def axis_angle(axis, deg: float) -> np.ndarray:
    a = math.radians(deg)
    return np.array([math.cos(a / 2), *(np.sin(a / 2) * np.asarray(axis, float))])


def beside(pos, half_x: float) -> np.ndarray:
    """A probe position touching the object's -x side."""
    return np.asarray(pos, float) - [half_x + PROBE_R - 0.001, 0, 0]


# -- pick ------------------------------------------------------------------------------------------------------
def test_pick_stages_in_order_score_25_percent_each():
    tr = Trial("pick")  # the 6 cm cube, nominal pose
    p0, half = tr.pose0[:3], 0.03
    goal = tr.inst.goal
    target = np.array([*goal.target_pos_world[:2], p0[2]])
    tr.set(p0)
    assert (tr.tracker.completion(), tr.tracker.stage) == (0.0, "start")
    tr.set(p0, probe=beside(p0, half))  # reach
    assert (tr.tracker.completion(), tr.tracker.stage) == (0.25, "reach")
    up = p0 + [0, 0, 0.08]
    tr.set(up, probe=beside(up, half))  # lifted, not yet above the target: the paper's 50 %
    assert (tr.tracker.completion(), tr.tracker.stage) == (0.5, "pick")
    assert tr.tracker.failed() is None and not tr.tracker.success()
    over = target + [0.03, 0, 0.08]  # 3 cm from the target centre, in the air
    tr.set(over, probe=beside(over, half))
    assert (tr.tracker.completion(), tr.tracker.stage) == (0.75, "move")
    on = target + [0.03, 0, -0.0005]
    tr.set(on, probe=beside(on, half))  # resting in the target but still held: not placed
    assert tr.tracker.completion() == 0.75
    tr.set(on, probe=FAR)  # released
    assert (tr.tracker.completion(), tr.tracker.stage) == (1.0, "place")
    assert tr.tracker.success() and tr.tracker.failed() is None


def test_pick_lifted_but_not_placed_is_50_percent():
    tr = Trial("pick", object="cylinder")
    p0 = tr.pose0[:3]
    tr.set(p0, probe=beside(p0, 0.03))
    for dz in np.linspace(0, 0.1, 6):
        tr.set(p0 + [0, 0, dz], probe=beside(p0 + [0, 0, dz], 0.03))
    assert tr.tracker.completion() == 0.5


def test_pick_stages_do_not_count_out_of_order():
    tr = Trial("pick")
    p0 = tr.pose0[:3]
    target = np.array([*tr.inst.goal.target_pos_world[:2], p0[2] - 0.0005])
    tr.set(p0 + [0, 0, 0.1])  # lifted with no hand near it: no reach, so no pick either
    tr.set(target + [0, 0, 0.1])  # above the target
    tr.set(target)  # resting in the target, released
    assert tr.tracker.completion() == 0.0
    tr.set(target, probe=beside(target, 0.03))  # reaching now counts, the rest stays unachieved
    tr.set(target, probe=FAR)
    assert tr.tracker.completion() == 0.25


def test_pick_drop_outside_target_fails_and_freezes_the_score():
    tr = Trial("pick")
    p0 = tr.pose0[:3]
    up = p0 + [0, 0, 0.08]
    tr.set(p0, probe=beside(p0, 0.03))
    tr.set(up, probe=beside(up, 0.03))
    assert tr.tracker.completion() == 0.5
    tr.set(p0 + [0.05, 0, -0.0005], probe=FAR)  # back on the table, no hand, away from the target
    assert "dropped" in tr.tracker.failed()
    target = np.array([*tr.inst.goal.target_pos_world[:2], p0[2] - 0.0005])
    tr.set(target + [0, 0, 0.1])
    tr.set(target)
    assert tr.tracker.completion() == 0.5 and not tr.tracker.success()


def test_object_falling_off_the_table_fails():
    tr = Trial("pick", object="sphere")
    tr.set([0.7, 0.0, -0.3])
    assert tr.tracker.failed().startswith("object dropped: it fell off the table")


# -- rotate ----------------------------------------------------------------------------------------------------
def _rotate_trial(**changes) -> Trial:
    task = get_task("rotate").configured(**changes) if changes else None
    return Trial("rotate", task=task, probe=False)


def test_rotate_90_degrees_held_is_50_percent():
    tr = _rotate_trial()
    up = tr.pose0[:3] + [0, 0, 0.05]
    for deg in np.arange(0, 91, 5):
        tr.set(up, yaw(deg))
    assert tr.tracker.completion() == pytest.approx(0.5, abs=1e-9)
    assert tr.tracker.stage == "held" and tr.tracker.failed() is None


def test_rotate_accumulates_unwrapped_angle_not_the_final_orientation():
    tr = _rotate_trial()
    up = tr.pose0[:3] + [0, 0, 0.05]
    for deg in np.arange(0, 271, 10):  # ends at 270 deg, which as an orientation is -90 deg
        tr.set(up, yaw(deg))
    assert tr.tracker.details()["angle_rad"] == pytest.approx(1.5 * math.pi)
    assert tr.tracker.completion() == 1.0 and tr.tracker.stage == "done"
    tr.set(tr.pose0[:3] - [0, 0, 0.0005], yaw(270))  # put down after the goal: no drop, success
    assert tr.tracker.success()


def test_rotate_back_and_forth_scores_the_peak():
    tr = _rotate_trial()
    up = tr.pose0[:3] + [0, 0, 0.05]
    for deg in [*range(0, 61, 5), *range(60, -1, -5)]:
        tr.set(up, yaw(deg))
    assert tr.tracker.details()["angle_rad"] == pytest.approx(0.0, abs=1e-9)
    assert tr.tracker.completion() == pytest.approx(1 / 3)


def test_rotation_on_the_table_does_not_count():
    tr = _rotate_trial()
    for deg in np.arange(0, 181, 10):
        tr.set(tr.pose0[:3], yaw(deg))
    assert tr.tracker.completion() == 0.0 and tr.tracker.stage == "on_table"


def test_rotate_drop_before_goal_fails():
    tr = _rotate_trial()
    up = tr.pose0[:3] + [0, 0, 0.05]
    for deg in range(0, 91, 10):
        tr.set(up, yaw(deg))
    tr.set(tr.pose0[:3] - [0, 0, 0.0005], yaw(90))
    assert "dropped" in tr.tracker.failed() and tr.tracker.completion() == pytest.approx(0.5)


def test_rotate_about_the_object_axis():
    """A capsule lies with its long axis (object z) along world -y; only turns about that axis count."""
    tr = Trial("rotate", object="capsule", task=get_task("rotate").configured(axis_frame="object"), probe=False)
    q0 = tr.pose0[3:]
    up = tr.pose0[:3] + [0, 0, 0.05]

    def turned(axis_world, deg):
        out = np.zeros(4)
        mujoco.mju_mulQuat(out, axis_angle(axis_world, deg), q0)
        return out

    for deg in range(0, 91, 5):
        tr.set(up, turned([0, 0, 1], deg))  # about world z, across the capsule: ignored
    assert tr.tracker.completion() == pytest.approx(0.0, abs=1e-9)
    tr2 = Trial("rotate", object="capsule", task=get_task("rotate").configured(axis_frame="object"), probe=False)
    for deg in range(0, 91, 5):
        tr2.set(up, turned([0, -1, 0], deg))  # about its long axis
    assert tr2.tracker.completion() == pytest.approx(0.5)


# -- wipe ------------------------------------------------------------------------------------------------------
def _eraser_z(tr: Trial) -> float:
    return tr.inst.goal.board_top_z + tr.inst.object.size[2] / 2 - 0.0005  # 0.5 mm into the board


def test_wipe_half_the_marked_area_is_50_percent():
    tr = Trial("wipe", probe=False)
    goal = tr.inst.goal
    (mx, my), (sx, sy) = goal.mark_center_world, goal.mark_size
    ex, ey = tr.inst.object.size[:2]
    assert ex < sx and ey < sy  # the eraser is smaller than the mark: it has to be swept
    x = mx - ex / 2 - 0.001  # the eraser's +x edge 1 mm short of the mark's centre line
    for y in np.linspace(my - sy / 2, my + sy / 2, 7):
        for dx in np.linspace(-(sx - ex) / 2, 0, 3):
            tr.set([x + dx, y, _eraser_z(tr)], [1, 0, 0, 0], press=5.0)
    assert tr.tracker.completion() == pytest.approx(0.5)
    assert tr.tracker.details()["erased_area_m2"] == pytest.approx(0.5 * sx * sy)
    assert tr.tracker.erased[:, : goal.grid_shape[1] // 2].all() and not tr.tracker.erased[:, goal.grid_shape[1] // 2:].any()


def test_wipe_needs_pressure_and_a_flat_face():
    tr = Trial("wipe", probe=False)
    (mx, my) = tr.inst.goal.mark_center_world
    tr.set([mx, my, _eraser_z(tr)], [1, 0, 0, 0], press=0.0)  # resting by its own weight (0.5 N)
    assert tr.tracker.completion() == 0.0 and tr.tracker.stage == "idle"
    # on an edge, tilted 30 deg, pressed: its bottom face does not lie on the board
    tilt = axis_angle([1, 0, 0], 30)
    hy, hz = np.asarray(tr.inst.object.size[1:]) / 2
    z_edge = tr.inst.goal.board_top_z + hy * math.sin(math.radians(30)) + hz * math.cos(math.radians(30)) - 0.0005
    tr.set([mx, my, z_edge], tilt, press=5.0)
    assert tr.tracker.force > 1.0 and tr.tracker.completion() == 0.0
    tr.set([mx, my, _eraser_z(tr)], [1, 0, 0, 0], press=5.0)
    assert tr.tracker.completion() > 0.3 and tr.tracker.stage == "wiping"


def test_wipe_every_cell_is_success():
    tr = Trial("wipe", probe=False)
    (mx, my), (sx, sy) = tr.inst.goal.mark_center_world, tr.inst.goal.mark_size
    for x in np.linspace(mx - sx / 2, mx + sx / 2, 5):
        for y in np.linspace(my - sy / 2, my + sy / 2, 5):
            tr.set([x, y, _eraser_z(tr)], yaw(90 if x > mx else 0), press=5.0)
    assert tr.tracker.completion() == 1.0 and tr.tracker.success()


# -- drawer ----------------------------------------------------------------------------------------------------
def _open(tr: Trial, d: float) -> None:
    tr.data.qpos[tr.model.joint(tr.inst.object_joint).qposadr[0]] = d
    tr.update()


def test_drawer_half_the_goal_displacement_is_50_percent():
    tr = Trial("drawer", probe=False)
    goal = tr.inst.goal.goal_displacement
    _open(tr, goal / 2)
    assert tr.tracker.completion() == pytest.approx(0.5) and tr.tracker.stage == "opening"
    _open(tr, goal * 1.5)
    assert tr.tracker.completion() == 1.0 and tr.tracker.success()
    _open(tr, goal / 4)  # pushed back in: the score follows the drawer
    assert tr.tracker.completion() == pytest.approx(0.25) and tr.tracker.details()["peak_displacement_m"] == goal * 1.5


def test_drawer_opens_when_its_handle_is_pulled():
    """Dynamics: 8 N along -x on the drawer opens it against damping and friction; the handle moves with it."""
    tr = Trial("drawer", object="knob", probe=False)
    drawer = tr.model.body(tr.inst.object_body).id
    handle0 = np.array(tr.inst.object.pose_world[:3])
    mujoco.mj_forward(tr.model, tr.data)
    assert np.allclose(tr.data.xpos[drawer], handle0, atol=1e-9)
    tr.data.xfrc_applied[drawer, 0] = -8.0
    for _ in range(500):  # 1 s
        mujoco.mj_step(tr.model, tr.data)
        tr.tracker.update(tr.model, tr.data, tr.data.time)
    assert tr.tracker.completion() > 0.5 and tr.tracker.failed() is None
    assert tr.data.xpos[drawer, 0] < handle0[0] - 0.05 and abs(tr.data.xpos[drawer, 1] - handle0[1]) < 1e-6


# -- the shared safety checks ----------------------------------------------------------------------------------
def test_hand_pushing_into_the_table_is_a_safety_stop():
    tr = Trial("pick")
    tr.set(probe=(0.2, 0.2, PROBE_R - 0.002))  # 2 mm in: allowed
    assert tr.tracker.failed() is None
    tr.set(probe=(0.2, 0.2, PROBE_R - 0.008))  # 8 mm in: the limit is 5 mm
    assert "'probe/tip' penetrates 'task/table'" in tr.tracker.failed() or \
        "'task/table' penetrates 'probe/tip'" in tr.tracker.failed()


def test_contact_force_above_the_limit_is_a_safety_stop():
    task = get_task("pick").configured(limits={"max_contact_force": 2.0})
    tr = Trial("pick", task=task)
    p0 = tr.pose0[:3]
    tr.set(p0, probe=beside(p0, 0.03))
    assert tr.tracker.failed() is None  # a light touch
    tr.data.xfrc_applied[tr.model.body("probe/base").id, 0] = 20.0  # [N] the hand shoves the cube sideways
    tr.update()
    assert "contact force" in tr.tracker.failed() and "'probe/tip'" in tr.tracker.failed()


def test_a_tracked_object_is_not_checked_for_forces_or_falls():
    """With the object put on a tracked pose every step, the forces on it and its height are the tracker's, not
    physics': only the hand's own checks (here: pushing into the table) still stop the trial."""
    task = get_task("pick").configured(limits={"max_contact_force": 2.0})
    tr = Trial("pick", task=task)
    tr.tracker = tr.inst.tracker(tr.model, hands=("probe/",), object_tracked=True)
    p0 = tr.pose0[:3]
    tr.set(p0, probe=beside(p0, 0.03))
    tr.data.xfrc_applied[tr.model.body("probe/base").id, 0] = 20.0
    tr.update()
    assert tr.tracker.failed() is None  # the shove that stops an untracked trial above
    tr.set((p0[0], p0[1], -1.0))  # a tracker pose below the floor
    assert tr.tracker.failed() is None
    tr.set(p0, probe=(0.2, 0.2, PROBE_R - 0.008))
    assert "penetrates" in tr.tracker.failed()


def test_hand_joint_outside_its_range_is_a_safety_stop():
    tr = Trial("pick")
    tr.set(probe=(0.2, 0.2, 1.003))  # 3 mm past the +1 m limit: within the 5 mm tolerance
    assert tr.tracker.failed() is None
    tr.set(probe=(0.2, 0.2, 1.02))
    assert tr.tracker.failed().startswith("safety stop: joint 'probe/z' at +1.020 m")


def test_hand_checks_follow_the_given_prefixes():
    tr = Trial("pick")
    others = tr.inst.tracker(tr.model, hands=None)  # every non-task body is a hand: the probe is one
    assert others.hand_geoms.tolist() == [tr.model.geom("probe/tip").id]
    nobody = tr.inst.tracker(tr.model, hands=())
    tr.data.qpos[tr.probe_adr + 2] = PROBE_R - 0.008
    mujoco.mj_forward(tr.model, tr.data)
    nobody.update(tr.model, tr.data, 0.0)
    assert nobody.failed() is None  # no hands named, no hand checks
    with pytest.raises(T2RError, match="no body named 'leap/'... in the model; prefixes in the scene: probe/"):
        tr.inst.tracker(tr.model, hands=("leap/",))
