"""The teacher env on MuJoCo Warp (``env.backend = "warp"``) against the C MuJoCo env, on Warp's CPU device with 4
worlds: the same observations, rewards and contacts step by step, within the tolerances below; the bad-install
and no-GPU errors; the captured graph against plain launches. The parity tests are marked slow (Warp compiles its
kernels for minutes on a CPU: ``pytest -m slow``; the default run deselects them)."""

from __future__ import annotations

import importlib.util
import logging
import time

import numpy as np
import pytest
import torch
from conftest import t2r
from teacher_helpers import data, leap, push_reference, reference

from t2r_toolkit.teacher.config import preset
from t2r_toolkit.teacher.env import TeacherEnv

log = logging.getLogger(__name__)
HAVE_WARP = all(importlib.util.find_spec(n) is not None for n in ("warp", "mujoco_warp"))
needs_warp = pytest.mark.skipif(not HAVE_WARP, reason="the warp extra is not installed (pip install "
                                                      "'t2r-toolkit[warp]')")
CFG = preset("tiny")
STEPS = 26
PUSH, STILL = [0, 2], [1, 3]
"""Env i runs demonstration i % 2: the open hand pushing the cube, and a still hand far from it."""

# Tolerances, C MuJoCo (float64) against MuJoCo Warp (float32), measured on this scene (docs/scale.md):
STILL_TOL = 1e-4
"""Worlds without hand contact (the cube resting on the table, or held): every observation and reward."""
Q_MEAN_TOL, Q_MAX_TOL, POS_TOL = 0.01, 0.25, 3e-3
"""[rad], [rad], [m]: the pushing worlds' hand joints (mean and largest difference) and object position. One
joint is the exception to the mean: the LEAP thumb's joint 12, squeezed while the palm presses the held cube at
about 1 kN, ends up to 0.17 rad apart (the other 21 joints: 0.004 rad on average)."""
FORCE_MEAN_RTOL = {"free": 0.6, "guided": 0.05}
"""Each pushing world's mean summed region force over the steps [N], relative difference. Free, the forces are
stick-slip noise in both engines (a cube pushed along the table: 0.3-2.6 N from step to step; MuJoCo Warp's box-box
collision finds other contact points than C's), so only the mean is compared; held, they agree within a few %."""
CONTACT_AGREE = 0.85
"""Share of the pushing worlds' (step, region) contact flags both engines agree on."""


def _envs(curriculum: bool):
    """Two demonstrations in one batch: the open hand pushing the cube (default scene), and a still hand far from
    the cube of a randomised scene (other sizes and poses: per-world model fields on Warp). Envs 2 and 3 start at
    frame 8, placed there by assigning the frame buffer (the masked reset). Without the curriculum the object is
    free throughout; with it, it is held on its reference after the first frames."""
    from t2r_toolkit.teacher.config import CurriculumConfig
    from t2r_toolkit.teacher.curriculum import GuidedToFree

    d = data(push_reference(), reference("still", T=30, seed=1, randomize=True))
    out = {}
    for backend in ("mujoco", "warp"):
        cfg = CFG.changed(env={"backend": backend, "warp": {"device": "cpu"}})
        free = None if curriculum else GuidedToFree(d.lengths, CurriculumConfig(enabled=False))
        env = TeacherEnv(leap(), d, cfg, num_envs=4, random_start=False, curriculum=free)
        env.episode_length_buf = torch.tensor([0, 0, 8, 8])
        out[backend] = env
    return out["mujoco"], out["warp"]


def _rollout(c, w) -> dict:
    """STEPS zero-residual steps of both; the largest differences, and the pushing worlds' contacts and forces."""
    worst = {"still": 0.0, "q_max": 0.0, "q_mean": 0.0, "pos": 0.0}
    flags, agree, force_c, force_w = 0, 0, np.zeros(2), np.zeros(2)
    zero = torch.zeros(4, c.num_actions)
    for _ in range(STEPS):
        oc, rc, _, _ = c.step(zero)
        ow, rw, _, _ = w.step(zero)
        np.testing.assert_array_equal(c.last.guided, w.last.guided)
        np.testing.assert_array_equal(c.last.frame, w.last.frame)
        for key in oc.keys():  # noqa: SIM118 - a TensorDict iterates over its batch, not its keys
            worst["still"] = max(worst["still"], float((oc[key][STILL] - ow[key][STILL]).abs().max()))
        worst["still"] = max(worst["still"], float((rc[STILL] - rw[STILL]).abs().max()))
        A = c.num_actions
        dq = (oc["joint_state"][PUSH, :A] - ow["joint_state"][PUSH, :A]).abs()
        worst["q_max"], worst["q_mean"] = max(worst["q_max"], float(dq.max())), max(worst["q_mean"], float(dq.mean()))
        worst["pos"] = max(worst["pos"], float(np.abs(c.last.object_pose[PUSH, :3] - w.last.object_pose[PUSH, :3]).max()))
        agree += int((c.last.contact[PUSH] == w.last.contact[PUSH]).sum())
        flags += c.last.contact[PUSH].size
        force_c += c.last.forces[PUSH].sum(axis=1)
        force_w += w.last.forces[PUSH].sum(axis=1)
    return {**worst, "agree": agree / flags, "force_c": force_c / STEPS, "force_w": force_w / STEPS}


@pytest.mark.slow
@needs_warp
def test_warp_env_matches_the_c_env_on_warps_cpu_device():
    start = time.perf_counter()
    results = {}
    for curriculum in (False, True):
        c, w = _envs(curriculum)
        assert w.physics.varying  # the randomised scene's sizes and poses are per-world fields
        name = "guided" if curriculum else "free"
        r = results[name] = _rollout(c, w)
        assert r["still"] <= STILL_TOL, r
        assert r["q_mean"] <= Q_MEAN_TOL and r["q_max"] <= Q_MAX_TOL and r["pos"] <= POS_TOL, r
        assert r["agree"] >= CONTACT_AGREE, r
        assert (r["force_c"] > 0.2).all(), r  # the push touched: forces were compared, not zeros
        assert np.all(np.abs(r["force_w"] - r["force_c"]) <= FORCE_MEAN_RTOL[name] * r["force_c"]), r
    log.warning("MuJoCo Warp (CPU device) vs C MuJoCo, 4 worlds x %d steps, %.0f s with compilation: %s", STEPS,
                time.perf_counter() - start, results)


@pytest.mark.slow
@needs_warp
def test_a_control_step_replayed_as_a_graph_is_the_step_launched_kernel_by_kernel():
    """The captured graph (what a GPU runs; Warp captures on its CPU device too) against plain launches: the same
    state, bit for bit, through resets, holds and contacts."""
    d = data(push_reference(), reference("still", T=30, seed=1, randomize=True))
    envs = []
    for graph in (True, False):
        cfg = CFG.changed(env={"backend": "warp", "warp": {"device": "cpu", "graph": graph}})
        env = TeacherEnv(leap(), d, cfg, num_envs=4, random_start=False)
        env.episode_length_buf = torch.tensor([0, 0, 20, 20])
        envs.append(env)
    zero = torch.zeros(4, envs[0].num_actions)
    touched = 0.0
    for _ in range(16):  # envs 2 and 3 reach their last frame and restart: a masked reset between graph launches
        for env in envs:
            env.step(zero)
        np.testing.assert_array_equal(envs[0].physics.qpos, envs[1].physics.qpos)
        np.testing.assert_array_equal(envs[0].physics.sensordata, envs[1].physics.sensordata)
        touched = max(touched, float(envs[0].last.forces.sum()))
    assert touched > 1.0  # the push pressed the cube: contacts went through both paths


def test_without_mujoco_warp_teach_backend_warp_is_a_one_line_error(monkeypatch, tmp_path):
    import t2r_toolkit.teacher.physics_warp as pw

    real = importlib.util.find_spec  # neither installed, as on a machine without the warp extra (CI)
    monkeypatch.setattr(pw.importlib.util, "find_spec", lambda name, *a: None if name in ("warp", "mujoco_warp") else
                        real(name, *a))
    r = t2r("teach", "--hand", "leap", "--task", "pick", "--demos", str(tmp_path), "--out", str(tmp_path / "run"),
            "--backend", "warp")
    assert r.code == 2 and r.err.strip().splitlines()[-1] == (
        "error: --backend warp needs MuJoCo Warp (warp, mujoco_warp not installed): pip install 't2r-toolkit[warp]' "
        "(mujoco-warp and warp-lang)"), r.err


@needs_warp
def test_teach_backend_warp_without_a_cuda_device_says_so(tmp_path):
    import warp

    warp.config.log_level = warp.LOG_WARNING
    warp.init()
    if warp.get_cuda_device_count() > 0:
        pytest.skip("a CUDA device is here")
    r = t2r("teach", "--hand", "leap", "--task", "pick", "--demos", str(tmp_path), "--out", str(tmp_path / "run"),
            "--backend", "warp")
    assert r.code == 2 and "error: --backend warp: Warp finds no CUDA device" in r.err, r.err
    assert not (tmp_path / "run").exists()


def test_a_fleet_run_on_warp_asks_its_ray_task_for_a_gpu():
    from t2r_toolkit.teacher.fleet import FleetRun

    run = FleetRun(hand="leap", task="pick", object="cube", demos="d", held_out="h", out="runs/a", preset="cpu", backend="warp")
    assert run.config().env.backend == "warp"
    assert run.resources() == {"num_cpus": 1.0, "num_gpus": 1.0}
    assert FleetRun(hand="leap", task="pick", object="cube", demos="d", held_out="h", out="runs/a", preset="cpu").resources() == \
        {"num_cpus": 1.0, "num_gpus": 0.0}
