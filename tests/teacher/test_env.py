"""`TeacherEnv`: rewards against hand-computed states, the guided hold, parity with `Reconstructor`, the frame
buffer, several demonstrations in one batch, and the stops on bad input."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
import torch
from teacher_helpers import FAR, data, leap, push_reference, reference, rest_pose

from t2r_toolkit.sim.reconstruct import Reconstructor
from t2r_toolkit.tasks import get_task
from t2r_toolkit.teacher.config import CRITIC_GROUPS, CurriculumConfig, preset
from t2r_toolkit.teacher.curriculum import GuidedToFree
from t2r_toolkit.teacher.data import TeacherDataError
from t2r_toolkit.teacher.env import TeacherEnv, TeacherNaNError

CFG = preset("tiny")


def free(d):
    return GuidedToFree(d.lengths, CurriculumConfig(enabled=False))


def make(d, n=1, **kw):
    kw.setdefault("random_start", False)
    return TeacherEnv(leap(), d, CFG, num_envs=n, **kw)


def yaw(angle):
    return np.array([np.cos(angle / 2), 0.0, 0.0, np.sin(angle / 2)])


def test_observation_groups_and_the_vecenv_contract():
    env = make(data(), n=3)
    obs = env.get_observations()
    assert list(obs.keys()) == list(CRITIC_GROUPS) and obs.batch_size == torch.Size([3])
    W, A, K = CFG.env.observations.window, 22, 8
    shapes = {"joint_state": 2 * A, "reference": W * A, "tactile_preference": (W + 1) * K, "object": 18,
              "contacts": K, "phase": 1, "privileged": K + 2 + A}
    assert {k: v.shape[1] for k, v in obs.items()} == shapes
    assert env.num_actions == A and env.max_episode_length == 19
    obs, rew, dones, extras = env.step(torch.zeros(3, A))
    assert rew.shape == (3,) and dones.shape == (3,) and extras["time_outs"].shape == (3,)
    assert {"reward/object", "reward/tactile", "reward/action", "reward/total"} <= set(extras["log"])


def test_rewards_against_a_hand_computed_state():
    """Object at rest, its reference 1 cm away and turned 0.2 rad; the human touches with the thumb from frame 1;
    the hand is far away (no robot contact) and one finger residual is 2 ranges out (0.5 rad, limit 0.25)."""
    rest = rest_pose()
    poses = np.tile(rest, (5, 1))
    poses[1:, 0] += 0.01
    poses[1:, 3:] = yaw(0.2)  # the cube rests at yaw 0 (randomize=False)
    human = np.zeros((5, 8), bool)
    human[1:, 0] = True
    env = make(data(reference(T=5, object_pose=poses, human=human)), curriculum=free(data(reference(T=5))))
    u = torch.zeros(1, 22)
    u[0, 0] = 2.0
    _, rew, _, extras = env.step(u)
    assert not env.last.contact.any() and not env.last.guided.any()
    expected = {"object": -(400 * 0.01**2 + 4 * 0.2**2),          # -0.2, from the physics state
                "tactile": -(1 / 8) - 0.5 * (1 / 8),               # c_H = thumb, c_R = none; Δc_H = thumb
                "action": -(0.5 - 0.25) ** 2}
    for term, value in expected.items():
        assert extras["log"][f"reward/{term}"] == pytest.approx(value, abs=2e-3 if term == "object" else 1e-9)
    assert float(rew[0]) == pytest.approx(sum(expected.values()), abs=2e-3)
    # the hand joint got q_ref + 0.5 rad, the others their reference
    assert env.last.q_target[0, 0] == pytest.approx(0.5) and np.all(env.last.q_target[0, 1:16] == 0)


def test_guided_frames_hold_the_object_on_its_reference():
    """The reference floats the cube 10 cm above the table and slides it: free frames let it fall, frames after
    T_f hold it exactly (pose and zero velocity), as `Reconstructor`'s guided mode does."""
    T = 30
    poses = np.tile(rest_pose(), (T, 1))
    poses[:, 2] += 0.10
    poses[:, 0] += 0.002 * np.arange(T)
    d = data(reference(T=T, object_pose=poses))
    cur = GuidedToFree(d.lengths, CurriculumConfig(initial=0.3))
    T_f = int(cur.free_until[0])
    assert T_f == 9
    env = make(d, curriculum=cur)
    for k in range(1, T - 1):
        env.step(torch.zeros(1, 22))
        pose, guided = env.last.object_pose[0], bool(env.last.guided[0])
        assert guided == (k > T_f)
        if guided:
            np.testing.assert_allclose(pose, poses[k], atol=1e-12)
            assert np.all(env._qvel[0, env.scene.object_vadr] == 0.0)
        elif k == T_f:
            assert pose[2] < poses[k, 2] - 0.02  # fell freely for 0.3 s
    assert env.curriculum.free_until[0] == T_f  # one env, window 4: no advance


def test_a_zero_residual_free_rollout_is_the_reconstructor_in_free_mode():
    """The open hand pushes the cube: the env with zero actions and `Reconstructor(mode="free")` on the reference
    agree exactly (contacts every frame, the whole final state)."""
    ref = push_reference()
    d = data(ref)
    env = make(d, curriculum=free(d))
    contacts = [env._c_r[0].copy()]
    for _ in range(1, ref.frames - 1):
        env.step(torch.zeros(1, 22))
        contacts.append(env.last.contact[0].copy())
    n = ref.frames - 1
    rec = Reconstructor(leap(), lambda s: get_task("pick").build(s, object="cube", seed=0, randomize=False),
                        mode="free", track_task=False)
    out = rec.run(ref.t[:n], ref.q_ref[:n], ref.q_base_ref[:n], ref.object_pose[:n])
    assert out.contact.any(axis=0).sum() >= 2  # palm regions touched
    np.testing.assert_array_equal(np.array(contacts), out.contact)
    np.testing.assert_array_equal(env._qpos[0], rec.data.qpos)
    assert env._pose[0, 0] > ref.object_pose[0, 0] + 0.02  # the cube was pushed


def test_assigning_the_frame_buffer_moves_envs_onto_their_reference():
    T = 20
    poses = np.tile(rest_pose(), (T, 1))
    poses[:, 1] += 0.001 * np.arange(T)  # a reference sliding along y, so every frame's pose differs
    q_base = np.tile(FAR, (T, 1))
    q_base[:, 2] += 0.005 * np.arange(T)
    d = data(reference(T=T, q_base=q_base, object_pose=poses))
    env = make(d, n=3, curriculum=free(d))
    env.episode_length_buf = torch.tensor([5, 18, 40])  # rsl-rl's init_at_random_ep_len; 40 is past the end
    assert env.episode_length_buf.tolist() == [5, 18, 18]
    obs = env.get_observations()
    np.testing.assert_allclose(obs["phase"][:, 0].numpy(), [5 / 19, 18 / 19, 18 / 19], rtol=1e-6)
    np.testing.assert_allclose(env._pose[:, 1], poses[[5, 18, 18], 1], atol=2e-4)
    np.testing.assert_allclose(env._qpos[:, env._q_adr[18]], q_base[[5, 18, 18], 2], atol=2e-3)  # base z
    _, _, dones, extras = env.step(torch.zeros(3, 22))
    assert dones.tolist() == [0, 1, 1] and extras["time_outs"].tolist() == [False, True, True]
    assert env.episode_length_buf.tolist() == [6, 0, 0]  # timed-out envs restart (random_start=False: frame 0)


def test_several_demonstrations_share_one_batch_each_env_on_its_own_scene():
    refs = [reference(f"seed{s}", T=10, seed=s, randomize=True) for s in (3, 4)]
    env = make(data(*refs), n=4, random_start=True, seed=1)
    assert env.demo.tolist() == [0, 1, 0, 1]
    # each env's cube rests where its own demonstration's scene put it
    starts = np.array([rest_pose(3, True), rest_pose(4, True)])
    assert np.linalg.norm(starts[0, :2] - starts[1, :2]) > 1e-3
    env.episode_length_buf = torch.zeros(4, dtype=torch.long) + 1
    np.testing.assert_allclose(env._pose[:, :2], starts[env.demo, :2], atol=1e-3)
    assert env.physics.batch.models is not None and len(env.physics.batch.models) == 4


def test_a_non_finite_action_or_observation_stops_naming_the_env_and_step():
    env = make(data(), n=3)
    env.step(torch.zeros(3, 22))
    bad = torch.zeros(3, 22)
    bad[2, 4] = float("nan")
    with pytest.raises(TeacherNaNError, match=r"action is not finite in env 2 \(demo 'ref', frame 1\) at step 1"):
        env.step(bad)
    env._ref_q[0, 3, 7] = np.inf  # garbage in the reference window of frames 2..4
    with pytest.raises(TeacherNaNError, match=r"observation group 'reference' is not finite in env 0 "
                                              r"\(demo .ref., frame 2\) at step 1 "
                                              r"\(and 2 more envs\)"):
        env.step(torch.zeros(3, 22))


def test_bad_teacher_data_is_refused_before_training():
    spec = leap()
    ref = reference(T=6)
    q = ref.q_ref.copy()
    q[4, 13] = 3.0
    with pytest.raises(TeacherDataError, match=r"leaves the joint limits at frame 4: joint '13' = 3.0000, range "
                                               r"\[-0.4700, 2.4430\]"):
        make(data(replace(ref, q_ref=q)))
    with pytest.raises(TeacherDataError, match="made for hand 'allegro_right', not 'leap_right'"):
        replace(data(ref), hand="allegro_right").check(spec)
    with pytest.raises(TeacherDataError, match="aligned to regions"):
        replace(data(ref), regions=("a",) * 8).check(spec)
    pose = ref.object_pose.copy()
    pose[2, 0] = np.nan
    with pytest.raises(TeacherDataError, match="object_pose is not finite at frame 2"):
        data(replace(ref, object_pose=pose)).check(spec)
    with pytest.raises(TeacherDataError, match=r"q_base_ref has shape \(6, 5\), expected \(6, 6\)"):
        data(replace(ref, q_base_ref=ref.q_base_ref[:, :5])).check(spec)
    with pytest.raises(TeacherDataError, match="settings ask for 50.0 Hz"):
        TeacherEnv(spec, data(ref), CFG.changed(env={"rate_hz": 50.0}))


def test_random_starts_cover_the_free_prefix_while_the_curriculum_runs():
    d = data(reference(T=40))
    cfg = CFG.changed(curriculum={"initial": 0.25, "prefix_starts": 1.0, "min_free_frames": 3})
    env = TeacherEnv(leap(), d, cfg, num_envs=32, seed=0)
    starts = env.episode_length_buf.numpy()
    T_f = int(env.curriculum.free_until[0])
    assert T_f == 10 and starts.max() <= T_f - 3 and len(set(starts.tolist())) > 4
    env = TeacherEnv(leap(), d, cfg.changed(curriculum={"prefix_starts": 0.0}), num_envs=32, seed=0)
    assert env.episode_length_buf.numpy().max() > T_f  # anywhere in the demonstration


def test_a_drawer_is_held_on_its_reference_opening_along_its_slide():
    """A slide-jointed object (the drawer): its pose follows the joint axis, a guided frame sets the opening that
    puts the body where the reference says (projected on the axis), as `Reconstructor._hold` does."""
    import mujoco

    from t2r_toolkit.sim.scene import new_scene

    scene = new_scene()
    inst = get_task("drawer").build(scene, seed=0, randomize=False)
    model = scene.compile()
    md = mujoco.MjData(model)
    mujoco.mj_forward(model, md)
    rest = np.r_[md.xpos[model.body(inst.object_body).id], md.xquat[model.body(inst.object_body).id]]
    axis = md.xaxis[model.joint(inst.object_joint).id]
    T = 12
    poses = np.tile(rest, (T, 1))
    poses[:, :3] += np.arange(T)[:, None] * 0.005 * axis + [0, 0.003, 0]  # opening 5 mm per frame, off-axis noise
    ref = reference("drawer", T=T, object_pose=poses)
    d = replace(data(ref), task="drawer", object="bar")
    cur = GuidedToFree(d.lengths, CurriculumConfig(initial=0.1))
    env = TeacherEnv(leap(), d, CFG, num_envs=1, random_start=False, curriculum=cur)
    for k in range(1, T - 1):
        env.step(torch.zeros(1, 22))
        if env.last.guided[0]:
            np.testing.assert_allclose(env.last.object_pose[0, :3], rest[:3] + k * 0.005 * axis, atol=1e-9)
            assert env._qpos[0, env.scene.object_qadr[0]] == pytest.approx(k * 0.005)
