"""Collision geoms that overlap in the rest pose (the model's design: boxes fitted to neighbouring parts, a palm pad
over the thumb's base) are excluded from contact in the simulation, as the IK ignores them; every other pair
collides. Left in, the dexi-rs LEAP URDF's scaffolded palm pad pressed its thumb with 5 N through every replay.
The excludes are the simulation's only: the IK's model keeps every body pair (MuJoCo excludes whole bodies, and the
IK's avoidance, which ignores the geom pairs that touch at rest, would no longer see the others)."""

from __future__ import annotations

import mujoco
import numpy as np

from t2r_toolkit.hands.model import hand_mjspec
from t2r_toolkit.hands.spec import load_hand_spec

BOX = '<collision><origin xyz="0 0 {z}"/><geometry><box size="0.01 0.01 0.03"/></geometry></collision>'
URDF = f"""<robot name="fold"><link name="palm">
    <collision><origin xyz="0 0 0.025"/><geometry><box size="0.02 0.06 0.05"/></geometry></collision></link>
  <link name="a1">{BOX.format(z=0.01)}</link>
  <link name="a2">{BOX.format(z=-0.01)}</link>
  <link name="b1">{BOX.format(z=0.01)}</link>
  <link name="b2">{BOX.format(z=0.015)}</link>
  <link name="a_tip"/><link name="b_tip"/>
  <joint name="ja1" type="revolute"><parent link="palm"/><child link="a1"/><origin xyz="0 0.02 0.05"/>
    <axis xyz="1 0 0"/><limit lower="-1.6" upper="1.6" effort="1" velocity="1"/></joint>
  <joint name="ja2" type="revolute"><parent link="a1"/><child link="a2"/><origin xyz="0 0 0.02"/>
    <axis xyz="1 0 0"/><limit lower="-1.6" upper="1.6" effort="1" velocity="1"/></joint>
  <joint name="jb1" type="revolute"><parent link="palm"/><child link="b1"/><origin xyz="0 -0.02 0.05"/>
    <axis xyz="1 0 0"/><limit lower="-1.6" upper="1.6" effort="1" velocity="1"/></joint>
  <joint name="jb2" type="revolute"><parent link="b1"/><child link="b2"/><origin xyz="0 0 0.02"/>
    <axis xyz="1 0 0"/><limit lower="-1.6" upper="1.6" effort="1" velocity="1"/></joint>
  <joint name="ta" type="fixed"><parent link="a2"/><child link="a_tip"/><origin xyz="0 0 0.01"/></joint>
  <joint name="tb" type="fixed"><parent link="b2"/><child link="b_tip"/><origin xyz="0 0 0.03"/></joint>
</robot>"""
TOML = """name = "fold"
side = "right"
model = "fold.urdf"
joints = ["ja1", "ja2", "jb1", "jb2"]
[base]
body = "palm"
mount = { pos = [0.0, 0.0, 0.05], rpy = [0.0, 0.0, 0.3] }
[actuators]
kp = 1.0
[[keypoints]]
human = 8
frame = "a_tip"
[[keypoints]]
human = 12
frame = "b_tip"
[tactile_regions.index_tip]
geoms = ["a2"]
human = "T2"
"""


def contacts(model: mujoco.MjModel, q: dict[str, float]) -> set[frozenset[str]]:
    data = mujoco.MjData(model)
    for name, value in q.items():
        data.qpos[model.joint(name).qposadr[0]] = value
    mujoco.mj_forward(model, data)
    return {frozenset(model.body(int(model.geom_bodyid[g])).name for g in data.contact.geom[c]) for c in range(data.ncon)}


def test_only_the_pairs_that_overlap_at_rest_stop_colliding(tmp_path):
    """``a2`` reaches back into the palm at rest (a grandchild: MuJoCo's parent filter does not apply); ``b2`` is
    clear of it at rest and folded into it by the joints."""
    (tmp_path / "fold.urdf").write_text(URDF)
    (tmp_path / "fold.toml").write_text(TOML)
    spec = load_hand_spec(tmp_path / "fold.toml")
    raw = mujoco.MjSpec.from_string(URDF.replace("<robot name=\"fold\">", "<robot name=\"fold\"><mujoco><compiler "
                                                "fusestatic=\"false\"/></mujoco>")).compile()
    assert frozenset(("palm", "a2")) in contacts(raw, {})  # the URDF as MuJoCo imports it: pressed apart at rest
    for base in ("fixed", "floating"):
        model = hand_mjspec(spec, base=base, exclude_rest_overlaps=True).compile()
        assert frozenset(("palm", "a2")) not in contacts(model, {})
        folded = contacts(model, {"jb1": -np.pi / 2, "jb2": -np.pi / 2})  # b2 pointing down into the palm
        assert frozenset(("palm", "b2")) in folded, (base, folded)


def test_the_excludes_reach_the_simulation_not_the_ik(tmp_path):
    """The IK's model (``hand_mjspec``'s default, what `KinematicReference` compiles) keeps the palm-a2 pair, so its
    avoidance still sees a2's other geoms against the palm; the simulated scene (`attach_hand`) excludes it."""
    from t2r_toolkit.reference.ik import KinematicReference
    from t2r_toolkit.reference.options import RetargetOptions
    from t2r_toolkit.sim.scene import attach_hand, new_scene

    (tmp_path / "fold.urdf").write_text(URDF)
    (tmp_path / "fold.toml").write_text(TOML)
    spec = load_hand_spec(tmp_path / "fold.toml")
    ik = KinematicReference(spec, RetargetOptions(wrist="fixed"))
    pairs = {frozenset((ik.model.body(int(a)).name, ik.model.body(int(b)).name))
             for a, b in zip(ik.model.exclude_signature >> 16, ik.model.exclude_signature & 0xFFFF)}
    assert frozenset(("palm", "a2")) not in pairs
    scene = new_scene()
    attach_hand(scene, spec, prefix="r/")
    sim = scene.compile()
    sim_pairs = {frozenset((sim.body(int(a)).name, sim.body(int(b)).name))
                 for a, b in zip(sim.exclude_signature >> 16, sim.exclude_signature & 0xFFFF)}
    assert frozenset(("r/palm", "r/a2")) in sim_pairs
