"""Every registered task builds, compiles and rests stably with every robot hand floating above it; randomisation
is deterministic per seed; object meshes agree with the simulated geometry; the CLI lists the tasks."""

from __future__ import annotations

import json

import mujoco
import numpy as np
import pytest
from conftest import REPO, make_plugin_dist, t2r

from t2r_toolkit.errors import ConfigError, UnknownNameError
from t2r_toolkit.hands.model import HandModel
from t2r_toolkit.plugins import get_plugins
from t2r_toolkit.sim.scene import attach_hand, new_scene
from t2r_toolkit.tasks import TASK_PREFIX, get_task

TASKS = get_plugins()["tasks"].names()
TASK_OBJECTS = [(t, o) for t in TASKS for o in get_task(t).objects]
HANDS = [h for h in ("leap_right", "allegro_right") if h in get_plugins().hands]
PAPER_TASKS = ["drawer", "pick", "rotate", "wipe"]


def test_the_papers_four_tasks_are_registered_by_the_builtin_plugin():
    entries = {e.name: e for e in get_plugins()["tasks"]}
    assert set(PAPER_TASKS) <= set(entries)
    assert all(entries[n].plugin == "builtin.tasks" for n in PAPER_TASKS)


@pytest.mark.parametrize(("task_name", "obj"), TASK_OBJECTS)
def test_every_task_object_builds_compiles_and_rests(task_name, obj):
    scene = new_scene()
    inst = get_task(task_name).build(scene, object=obj, seed=7)
    model = scene.compile()
    data = mujoco.MjData(model)
    body = model.body(inst.object_body).id
    assert np.allclose(model.body_subtreemass[body], inst.object.mass)
    tracker = inst.tracker(model, hands=())
    mujoco.mj_forward(model, data)
    start = data.xpos[body].copy()
    for _ in range(250):
        mujoco.mj_step(model, data)
    tracker.update(model, data, data.time)
    assert np.abs(data.xpos[body] - start).max() < 1e-3, "the object should rest where it was put"
    assert tracker.failed() is None and tracker.completion() == 0.0
    names = [model.body(i).name for i in range(1, model.nbody)] + [model.geom(i).name for i in range(model.ngeom)]
    assert all(n.startswith(TASK_PREFIX) for n in names), "a task names everything task/..."


@pytest.mark.parametrize("hand", HANDS)
@pytest.mark.parametrize("task_name", TASKS)
def test_task_with_a_floating_robot_hand_is_stable_for_1s(task_name, hand):
    spec = get_plugins().hands.get(hand)
    scene = new_scene()
    inst = get_task(task_name).build(scene, object=None, seed=1)
    attach_hand(scene, spec, prefix="hand/", pos=inst.hand_start_pos_world, touch=inst.object_body)
    model = scene.compile()
    data = mujoco.MjData(model)
    hand_model = HandModel(spec, model, prefix="hand/")
    rest = hand_model.clip(np.zeros(hand_model.dof))
    hand_model.set_q(data, rest)
    data.ctrl[hand_model.actuator_ids[: hand_model.dof]] = rest
    tracker = inst.tracker(model, hands=("hand/",))
    assert len(tracker.hand_joints) >= hand_model.dof + 6
    mujoco.mj_forward(model, data)
    body = model.body(inst.object_body).id
    obj0, root0 = data.xpos[body].copy(), data.xpos[hand_model.base_body_id].copy()
    hand_contacts = 0
    for _ in range(int(1.0 / model.opt.timestep)):
        mujoco.mj_step(model, data)
        tracker.update(model, data, data.time)
        g = data.contact.geom[: data.ncon]
        hand_contacts += int(tracker.hand_geom_mask[g].any())
    assert hand_contacts == 0, "the hand should touch nothing from its start pose"
    assert np.abs(hand_model.region_forces(data)).max() == 0.0
    assert np.abs(data.xpos[body] - obj0).max() < 1e-3
    assert np.abs(data.xpos[hand_model.base_body_id] - root0).max() < 0.01, "the base holds the hand in place"
    assert np.isfinite(data.qpos).all() and np.abs(data.qvel).max() < 0.1
    assert tracker.failed() is None and tracker.completion() == 0.0


@pytest.mark.parametrize("task_name", TASKS)
def test_randomisation_is_deterministic_per_seed_and_varies_across_seeds(task_name):
    task = get_task(task_name)

    def build(seed, randomize=True):
        scene = new_scene()
        inst = task.build(scene, seed=seed, randomize=randomize)
        return inst, scene.compile()

    (a, ma), (b, mb), (c, _) = build(3), build(3), build(4)
    assert a == b and np.array_equal(ma.geom_size, mb.geom_size) and np.array_equal(ma.body_pos, mb.body_pos)
    assert np.array_equal(ma.body_mass, mb.body_mass) and np.array_equal(ma.dof_damping, mb.dof_damping)
    assert (a.object, a.goal) != (c.object, c.goal)
    many = [build(s)[0].object for s in range(5)]
    assert len({o.pose_world for o in many}) == 5 and len({o.mass for o in many}) == 5
    nominal = [build(s, randomize=False)[0] for s in (0, 9)]
    assert (nominal[0].object, nominal[0].goal) == (nominal[1].object, nominal[1].goal)


@pytest.mark.parametrize(("task_name", "obj"), TASK_OBJECTS)
def test_object_mesh_matches_the_simulated_object(task_name, obj):
    """The mesh, posed at the object's initial pose, sits on the table and fills the compiled geoms' boxes."""
    scene = new_scene()
    inst = get_task(task_name).build(scene, object=obj, seed=2)
    model = scene.compile()
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    mesh = inst.object_mesh()
    assert mesh.vertices.shape[1] == 3 and len(mesh.faces) > 0
    pose = np.array(inst.object.pose_world)
    R = np.zeros(9)
    mujoco.mju_quat2Mat(R, pose[3:])
    world = mesh.vertices @ R.reshape(3, 3).T + pose[:3]
    body = model.body(inst.object_body).id
    geoms = np.flatnonzero(model.geom_bodyid == body)
    lo, hi = _geom_aabb(model, data, geoms)
    assert np.allclose(world.min(0), lo, atol=1e-4) and np.allclose(world.max(0), hi, atol=1e-4)
    if inst.task != "drawer":
        assert world[:, 2].min() == pytest.approx(inst.table.top_z, abs=1e-3)


def _geom_aabb(model, data, geoms):
    """World bounding box of the geoms as MuJoCo has them (its sizes, poses and recentred mesh vertices)."""
    import trimesh

    pts = []
    for g in geoms:
        size, kind = model.geom_size[g], model.geom_type[g]
        if kind == mujoco.mjtGeom.mjGEOM_MESH:
            m = model.geom_dataid[g]
            local = model.mesh_vert[model.mesh_vertadr[m]:model.mesh_vertadr[m] + model.mesh_vertnum[m]]
        elif kind == mujoco.mjtGeom.mjGEOM_BOX:
            local = trimesh.creation.box(extents=2 * size).vertices
        elif kind == mujoco.mjtGeom.mjGEOM_CYLINDER:
            local = trimesh.creation.cylinder(radius=size[0], height=2 * size[1], sections=32).vertices
        elif kind == mujoco.mjtGeom.mjGEOM_SPHERE:
            local = trimesh.creation.icosphere(subdivisions=3, radius=size[0]).vertices
        else:
            local = trimesh.creation.capsule(height=2 * size[1], radius=size[0], count=[24, 24]).vertices
        pts.append(local @ data.geom_xmat[g].reshape(3, 3).T + data.geom_xpos[g])
    pts = np.concatenate(pts)
    return pts.min(0), pts.max(0)


def test_unknown_object_lists_the_valid_ones():
    with pytest.raises(UnknownNameError, match="no object of task 'pick' named 'teapot'; registered: bottle, cube"):
        get_task("pick").build(new_scene(), object="teapot", seed=0)


def test_config_changes_are_validated():
    task = get_task("rotate").configured(goal_angle=np.pi / 2)
    assert task.config.goal_angle == np.pi / 2 and get_task("rotate").config.goal_angle == np.pi
    with pytest.raises(ConfigError, match="task rotate: axis_frame: "):
        get_task("rotate").configured(axis_frame="camera")
    with pytest.raises(ConfigError, match="task pick: size_scale: "):
        get_task("pick").configured(size_scale=(1.2, 0.8))
    with pytest.raises(ConfigError, match="task pick: tagret_radius: Extra inputs are not permitted"):
        get_task("pick").configured(tagret_radius=0.1)


def test_cli_tasks_list_json():
    result = t2r("tasks", "list", "--json", only_builtins=True)
    assert result.code == 0, result.err
    rows = {r["name"]: r for r in json.loads(result.out)}
    assert sorted(rows) == PAPER_TASKS
    assert rows["pick"]["objects"] == ["cube", "cylinder", "sphere", "mug", "bottle", "large_cube"]
    assert rows["wipe"]["objects"] == ["eraser"] and rows["drawer"]["objects"] == ["bar", "knob"]
    assert rows["pick"]["metric"] == "stages reach, pick, move, place, 25% each, in order"
    assert {r["plugin"] for r in rows.values()} == {"builtin.tasks"}


def test_cli_tasks_show_and_unknown_task():
    result = t2r("tasks", "show", "drawer", only_builtins=True)
    assert result.code == 0, result.err
    lines = result.out.splitlines()
    assert lines[0] == "drawer: Drawer opening: grasp the handle and pull the drawer open."
    assert any(line.split() == ["bar", "bar", "0.007", "0.120", "0.035", "-", "1"] for line in lines)
    assert "  slide_damping = [1, 4]" in lines and "  max_contact_force = 60" in lines
    bad = t2r("tasks", "show", "drawr", only_builtins=True)
    assert bad.code == 2
    assert bad.err == "error: no task named 'drawr'; registered: drawer, pick, rotate, wipe; did you mean 'drawer'?\n"


def _doc_plugin_example() -> str:
    text = (REPO / "docs" / "tasks.md").read_text()
    block = text.split("<!-- plugin-example -->\n```python\n", 1)[1]
    return block.split("```", 1)[0]


def test_the_documented_task_plugin_registers_and_scores(plugin_path):
    """The plugin example of docs/tasks.md, installed as a distribution: listed by the CLI, and its metric works."""
    make_plugin_dist(plugin_path, "t2r-push", "push", "t2r_push", _doc_plugin_example())
    result = t2r("tasks", "list", "--json")
    assert result.code == 0, result.err
    rows = {r["name"]: r for r in json.loads(result.out)}
    assert rows["push"]["plugin"] == "push" and rows["push"]["objects"] == ["cube"]
    assert set(PAPER_TASKS) <= set(rows)

    import t2r_push

    scene = new_scene()
    inst = t2r_push.PushTask().build(scene, seed=0)
    model = scene.compile()
    data = mujoco.MjData(model)
    tracker = inst.tracker(model, hands=())
    pose = np.array(inst.object.pose_world)
    pose[1] += 0.075
    inst.set_object_pose(model, data, pose)
    mujoco.mj_forward(model, data)
    tracker.update(model, data, 0.0)
    assert tracker.completion() == pytest.approx(0.5) and tracker.stage == "pushing"


def test_cli_tasks_list_exact_output_is_the_documented_one():
    result = t2r("tasks", "list", only_builtins=True)
    assert result.code == 0, result.err
    doc = (REPO / "docs" / "tasks.md").read_text().split("$ t2r tasks list\n", 1)[1].split("$ ", 1)[0]
    assert result.out == doc
