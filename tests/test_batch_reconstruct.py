"""Batched contact reconstruction: K demonstrations in one `mujoco.batch.Batch` give, bit for bit, what K serial
`Reconstructor` runs give (forces, contacts, object poses, the task's score), and ``t2r eval --batch`` gives the
serial path's metrics and tables."""

from __future__ import annotations

import json

import numpy as np
import pytest
from conftest import t2r

from t2r_toolkit.demo.metadata import DemoMetadata
from t2r_toolkit.demo.prepare import prepare
from t2r_toolkit.errors import T2RError
from t2r_toolkit.plugins import get_plugins
from t2r_toolkit.retarget.offline import run_retargeter
from t2r_toolkit.retarget.registry import build_retargeter
from t2r_toolkit.sim.batch import BatchReconstructor
from t2r_toolkit.sim.objects import scene_builder
from t2r_toolkit.sim.reconstruct import Reconstructor

DEMOS = (("pick", "cube", 1), ("rotate", None, 1), ("pick", "cube", 2))
"""Two tasks (other scene layouts: two batches), two seeds of one (one batch, per-world models)."""


@pytest.fixture(scope="module")
def demos(tmp_path_factory):
    from t2r_toolkit.synth import synthesize

    folder = tmp_path_factory.mktemp("batch_demos")
    paths = []
    for task, obj, seed in DEMOS:
        path = folder / f"{task}_{seed}.mcap"
        synthesize(task, object=obj, style="pinch" if task == "pick" else None, seed=seed, path=path)
        paths.append(path)
    return paths


@pytest.fixture(scope="module")
def trajectories(demos):
    """Each demonstration's kinematic targets and tracked poses, cut to lengths of their own."""
    spec = get_plugins().hands.get("leap")
    out = []
    for path, keep in zip(demos, (1.0, 0.7, 0.5)):
        demo = prepare(path, 30.0, touch=False)
        ref = run_retargeter(build_retargeter("kinematic", spec), demo)
        T = int(keep * demo.frames)
        out.append((scene_builder(DemoMetadata.of(demo.raw)), demo.t[:T] - demo.t[0], ref.q[:T], ref.q_base[:T],
                    demo.object_pose[:T]))
    return spec, out


@pytest.mark.parametrize("threads", [1, 2])
def test_the_batch_is_serial_reconstructors_bit_for_bit(trajectories, threads):
    spec, worlds = trajectories
    modes, guide_after = ["guided", "free", "free"], [1.0, None, None]
    serial = [Reconstructor(spec, build, mode=mode, guide_after=after).run(t, q, q_base, poses)
              for (build, t, q, q_base, poses), mode, after in zip(worlds, modes, guide_after)]
    batch = BatchReconstructor.of(spec, [w[0] for w in worlds], modes=modes, guide_after=guide_after,
                                  threads=threads)
    assert len(batch.groups) == 2  # the two picks share one batch, each on its own model
    outs = batch.run(*[[w[k] for w in worlds] for k in range(1, 5)])
    assert [len(o.t) for o in outs] == [len(w[1]) for w in worlds] and len({len(w[1]) for w in worlds}) == 3
    assert sum(s.contact.sum() for s in serial) > 20  # the hand touches the objects: forces are compared
    for s, b in zip(serial, outs):
        for name in ("t", "contact", "forces", "object_pose"):
            np.testing.assert_array_equal(getattr(b, name), getattr(s, name), err_msg=name)
        assert (b.completion, b.failure, b.success, b.details, b.mode) == \
               (s.completion, s.failure, s.success, s.details, s.mode)
    # free worlds moved their object by physics, the guided one held it after guide_after
    assert not np.array_equal(outs[1].object_pose[-1], worlds[1][4][-1])
    held = worlds[0][1] > 1.05
    np.testing.assert_allclose(outs[0].object_pose[held, :3], worlds[0][4][held, :3], atol=1e-9)


def test_step_by_step_matches_and_a_reset_starts_over(trajectories):
    """The per-frame `step` (what a closed-loop caller uses) on a subset of worlds, with frames of other lengths in
    one batch (a held world beside a free one), then whole runs twice: the same as serial."""
    spec, worlds = trajectories
    modes = ["tracked", "free", "free"]
    batch = BatchReconstructor.of(spec, [w[0] for w in worlds], modes=modes, track_task=False, threads=2)
    ids, dts = [0, 2], [1 / 30, 1 / 60]  # the two picks: one batch, 17 and 8 substeps a frame
    serial = [Reconstructor(spec, worlds[i][0], mode=modes[i], track_task=False) for i in ids]
    q0 = [worlds[i][2][0] for i in ids]
    qb0 = [worlds[i][3][0] for i in ids]
    p0 = [worlds[i][4][0] for i in ids]
    for rec, q, qb, p in zip(serial, q0, qb0, p0):
        rec.reset(q, qb, p)
    batch.reset(ids, np.array(q0), np.array(qb0), p0)
    for k in range(1, 40):
        q = np.array([worlds[i][2][k] for i in ids])
        qb = np.array([worlds[i][3][k] for i in ids])
        poses = [worlds[i][4][k] for i in ids]
        states = batch.step(ids, q, qb, dts, poses)
        for j, rec in enumerate(serial):
            a = rec.step(q[j], qb[j], dts[j], poses[j])
            np.testing.assert_array_equal(states[j].forces, a.forces)
            np.testing.assert_array_equal(states[j].object_pose, a.object_pose)
            assert states[j].t == a.t
    first = batch.run(*[[w[k] for w in worlds] for k in range(1, 5)])
    again = batch.run(*[[w[k] for w in worlds] for k in range(1, 5)])
    for x, y in zip(first, again):
        np.testing.assert_array_equal(x.forces, y.forces)


def test_bad_batches_are_one_line_errors(trajectories):
    spec, worlds = trajectories
    allegro = get_plugins().hands.get("allegro")
    from t2r_toolkit.sim.handsim import HandObjectScene

    scenes = [HandObjectScene(spec, worlds[0][0]), HandObjectScene(allegro, worlds[0][0])]
    with pytest.raises(T2RError, match="one hand; got 2 .*world 0: 'leap_right', world 1: 'allegro_right'"):
        BatchReconstructor(scenes)
    for bad in (-1, 1.5, "2", True):
        with pytest.raises(T2RError, match=r"threads .*expected an integer >= 0"):
            BatchReconstructor(scenes[:1], threads=bad)
    with pytest.raises(T2RError, match="one mode and one guide_after per world"):
        BatchReconstructor(scenes[:1], modes=["free", "free"])
    with pytest.raises(T2RError, match="guided reconstruction needs guide_after"):
        BatchReconstructor(scenes[:1], modes="guided")


def _without_timings(rows: list[dict]) -> list[dict]:
    return [{k: v for k, v in r.items() if k not in ("retarget_ms", "reconstruct_ms")} for r in rows]


def test_cli_eval_batched_equals_serial(tmp_path, demos):
    args = ["eval", *map(str, demos), "--mode", "free", "--retargeter", "kinematic"]
    serial = t2r(*args, "--batch", "1", "--out", str(tmp_path / "serial"))
    batched = t2r(*args, "--batch", "3", "--threads", "2", "--out", str(tmp_path / "batched"))
    assert serial.code == batched.code == 0, serial.err + batched.err
    one, other = (json.loads((tmp_path / d / "metrics.json").read_text()) for d in ("serial", "batched"))
    assert len(one["rows"]) == 4 and one["rows"][-1]["demo"] == "all"
    assert _without_timings(one["rows"]) == _without_timings(other["rows"])
    assert one["rows"][0]["completion_pct"] is not None  # free mode: the task trackers ran in the batch
    # the tables are the same, bar the timing line
    assert serial.out.splitlines()[:-1] == batched.out.splitlines()[:-1]
    assert all(d.name in batched.err for d in demos)  # a progress bar per demonstration


@pytest.mark.parametrize("option,value,expected", [("--threads", "-1", "greater than or equal to 0"),
                                                   ("--threads", "two", "valid integer"),
                                                   ("--threads", "1.5", "valid integer"),
                                                   ("--batch", "0", "greater than or equal to 1")])
def test_cli_bad_thread_and_batch_counts_exit_2(tmp_path, option, value, expected):
    demo = tmp_path / "demo.mcap"
    demo.write_bytes(b"")
    r = t2r("eval", str(demo), option, value)
    assert r.code == 2 and len(r.err.strip().splitlines()) == 1, r.err
    assert f"'{option}'" in r.err and expected in r.err, r.err


def test_cli_batch_and_ray_are_one_or_the_other(tmp_path):
    demo = tmp_path / "demo.mcap"
    demo.write_bytes(b"")
    r = t2r("eval", str(demo), "--ray", "local", "--threads", "2")
    assert r.code == 2 and "--batch/--threads" in r.err and "--ray" in r.err, r.err
