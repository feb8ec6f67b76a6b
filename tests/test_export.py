"""`t2r export lerobot`: two synthetic demonstrations exported and read back with pyarrow and PyAV; appending;
bad inputs; the renderer's cameras against their pinhole projection."""

from __future__ import annotations

import ctypes.util
import json
import sys
from pathlib import Path

import mujoco
import numpy as np
import pyarrow.parquet as pq
import pytest
from conftest import run_t2r
from pydantic import ValidationError

from t2r_toolkit.errors import T2RError
from t2r_toolkit.export import ExportOptions, export_lerobot
from t2r_toolkit.export.dataset import DatasetError, episode_rows, read_info, read_tasks
from t2r_toolkit.export.features import FeatureMismatch, robot_features
from t2r_toolkit.export.stats import STATS, ImageStats, pool_image_stats, vector_stats
from t2r_toolkit.hands.model import build_hand
from t2r_toolkit.plugins import get_plugins
from t2r_toolkit.synth import synthesize
from t2r_toolkit.tasks.base import get_task
from t2r_toolkit.tasks.camera import Camera

FRONT = "observation.images.front"


@pytest.fixture(scope="module")
def demos(tmp_path_factory) -> list[Path]:
    folder = tmp_path_factory.mktemp("demos")
    out = []
    for task, seed in (("pick", 1), ("rotate", 2)):
        path = folder / f"{task}_{seed}.mcap"
        synthesize(task, object="cube", seed=seed, speed="fast", path=path)
        out.append(path)
    return out


@pytest.fixture(scope="module")
def spec():
    return get_plugins().hands.get("leap")


@pytest.fixture(scope="module")
def dataset(demos, spec, tmp_path_factory) -> Path:
    """The two demonstrations exported with video, through the CLI."""
    pytest.importorskip("av", reason="video export needs PyAV: pip install 't2r-toolkit[export]'")
    root = tmp_path_factory.mktemp("export") / "pick_rotate"
    res = run_t2r("export", "lerobot", *map(str, demos), "--hand", "leap", "--out", str(root))
    assert res.code == 0, res.err
    assert res.out.startswith(f"{root}: 2 episodes, ")
    return root


def _column(root: Path, key: str) -> np.ndarray:
    tables = [pq.read_table(p, columns=[key]) for p in sorted(root.glob("data/chunk-*/file-*.parquet"))]
    return np.concatenate([np.asarray(t[key].to_pylist()) for t in tables])


def test_dataset_reads_back_with_pyarrow(dataset, demos, spec):
    info = read_info(dataset)
    assert info["codebase_version"] == "v3.0" and info["fps"] == 30 and info["robot_type"] == "leap_right"
    rows = episode_rows(dataset)
    assert [r["episode_index"] for r in rows] == [0, 1] == [r["episode_index"] for r in rows]
    lengths = [r["length"] for r in rows]
    assert info["total_episodes"] == 2 and info["total_frames"] == sum(lengths) > 300
    table = pq.read_table(dataset / "data/chunk-000/file-000.parquet")
    assert table.num_rows == sum(lengths)
    features = info["features"]
    assert features == {**robot_features(spec, [_front()], human_touch=True), FRONT: features[FRONT]}
    for key, f in features.items():
        if f["dtype"] == "video":
            continue
        column = table[key]
        assert (column.type.list_size if f["shape"] != [1] else 1) == f["shape"][0], key
        assert len(f["names"] or [None]) == f["shape"][0], key
    dof, K = spec.dof, len(spec.tactile_regions)
    assert features["observation.state"]["shape"] == [dof + 7] == features["action"]["shape"]
    assert features["observation.tactile"]["shape"] == [2 * K]
    # bookkeeping: a global index, per-episode frame indices and timestamps on the 30 Hz clock
    assert table["index"].to_pylist() == list(range(sum(lengths)))
    frame = np.asarray(table["frame_index"].to_pylist())
    assert np.array_equal(frame, np.concatenate([np.arange(n) for n in lengths]))
    assert np.allclose(table["timestamp"].to_numpy(), frame / 30.0, atol=1e-6)
    assert [(r["dataset_from_index"], r["dataset_to_index"]) for r in rows] == [(0, lengths[0]),
                                                                                 (lengths[0], sum(lengths))]
    # the task text of each episode, from the task plugin
    tasks = read_tasks(dataset)
    assert tasks == {get_task("pick").instruction("cube"): 0, get_task("rotate").instruction("cube"): 1}
    assert [r["tasks"] for r in rows] == [[get_task("pick").instruction("cube")],
                                          [get_task("rotate").instruction("cube")]]
    assert np.array_equal(np.asarray(table["task_index"].to_pylist()), np.repeat([0, 1], lengths))
    assert [r["t2r/source"] for r in rows] == [p.name for p in demos]


def test_frames_are_what_the_robot_did(dataset, spec):
    state, action = _column(dataset, "observation.state"), _column(dataset, "action")
    tactile = _column(dataset, "observation.tactile")
    K, dof = len(spec.tactile_regions), spec.dof
    forces, contact = tactile[:, :K], tactile[:, K:]
    assert np.array_equal(contact, (forces >= 0.5).astype(np.float32))  # the reconstruction's threshold
    assert contact.any() and (forces >= 0).all()
    hand = build_hand(spec)
    lower, upper = hand.lower, hand.upper
    assert (action[:, :dof] >= lower - 1e-5).all() and (action[:, :dof] <= upper + 1e-5).all()
    for poses in (state[:, dof + 3:], action[:, dof + 3:], _column(dataset, "observation.environment_state")[:, 3:]):
        assert np.allclose(np.linalg.norm(poses, axis=1), 1.0, atol=1e-5)
    # tracked mode: the simulated object is the tracked object of the recording
    env, tracked = _column(dataset, "observation.environment_state"), _column(dataset, "provenance.human.object_pose")
    assert np.allclose(env[:, :3], tracked[:, :3], atol=1e-5)
    # the hand follows its targets one step behind: the state at k + 1 is nearer to the target sent at k
    # than the state at k was
    gap_before = np.abs(state[1:, :dof] - action[:-1, :dof]).mean()
    gap_after = np.abs(state[:-1, :dof] - action[:-1, :dof]).mean()
    assert gap_before < gap_after
    assert _column(dataset, "provenance.human.touch").dtype == bool


def test_stats_match_the_data(dataset):
    stats = json.loads((dataset / "meta/stats.json").read_text())
    info = read_info(dataset)
    assert set(stats) == set(info["features"])
    for key in ("observation.state", "observation.tactile", "action", "index"):
        values = _column(dataset, key).reshape(info["total_frames"], -1).astype(float)
        s = stats[key]
        assert set(s) == set(STATS)
        assert s["count"] == [info["total_frames"]]
        assert np.allclose(s["min"], values.min(0)) and np.allclose(s["max"], values.max(0))
        assert np.allclose(s["mean"], values.mean(0), atol=1e-5) and np.allclose(s["std"], values.std(0), atol=1e-5)
        assert np.allclose(s["q50"], np.quantile(values, 0.5, axis=0), atol=1e-6)
        assert (np.asarray(s["q01"]) <= np.asarray(s["q99"])).all()
    image = {k: np.asarray(v) for k, v in stats[FRONT].items()}
    assert all(v.shape == (3, 1, 1) for k, v in image.items() if k != "count")
    assert image["count"].tolist() == [info["total_frames"]]
    assert (0 <= image["min"]).all() and (image["max"] <= 1).all() and (image["std"] > 0).all()
    # each episode's own stats, in its row
    rows = episode_rows(dataset)
    assert [r["stats/action/count"] for r in rows] == [[r["length"]] for r in rows]


def test_videos_decode_to_the_frames(dataset):
    av = pytest.importorskip("av")
    info = read_info(dataset)
    video = info["features"][FRONT]["info"]
    assert video["video.codec"] in ("av1", "h264") and video["video.fps"] == 30
    for row in episode_rows(dataset):
        path = dataset / info["video_path"].format(video_key=FRONT, chunk_index=row[f"videos/{FRONT}/chunk_index"],
                                                   file_index=row[f"videos/{FRONT}/file_index"])
        with av.open(str(path)) as container:
            stream = container.streams.video[0]
            size, time_base = (stream.width, stream.height), stream.time_base
            frames = list(container.decode(video=0))
        assert len(frames) == row["length"]
        assert size == (320, 240)
        t = np.array([float(f.pts * time_base) for f in frames])
        assert np.allclose(t, np.arange(row["length"]) / 30.0, atol=1e-3)
        assert row[f"videos/{FRONT}/to_timestamp"] == pytest.approx(row["length"] / 30.0)
        first, middle = frames[0].to_ndarray(format="rgb24"), frames[len(frames) // 2].to_ndarray(format="rgb24")
        assert first.std() > 10 and np.abs(first.astype(int) - middle).mean() > 1  # a scene, and it moves


def test_append_with_matching_features_only(demos, spec, tmp_path):
    root = tmp_path / "ds"
    options = ExportOptions(video=False)
    first = export_lerobot(demos[:1], spec, root, options)
    assert (first.episodes, first.total_episodes) == (1, 1)
    info_before = (root / "meta/info.json").read_bytes()
    # an existing dataset without --append; other features (a video feature the dataset has not): nothing changes
    with pytest.raises(DatasetError, match=f"^{root}: a dataset is already there; pass --append to add episodes to "
                                           "it, or choose another --out$"):
        export_lerobot(demos[1:], spec, root, options)
    with pytest.raises(FeatureMismatch) as raised:
        export_lerobot(demos[1:], spec, root, ExportOptions(append=True))
    assert str(raised.value) == (f"{demos[1]}: its episode's features differ from those of the dataset in {root}: "
                                 "adds observation.images.front")
    assert (root / "meta/info.json").read_bytes() == info_before
    assert sorted(p.relative_to(root).as_posix() for p in root.rglob("*") if p.is_file()) == [
        "data/chunk-000/file-000.parquet", "meta/episodes/chunk-000/file-000.parquet", "meta/info.json",
        "meta/stats.json", "meta/tasks.parquet"]
    # the same features: appended as the next files, indices continuing
    second = export_lerobot(demos[1:], spec, root, ExportOptions(video=False, append=True))
    assert (second.episodes, second.total_episodes) == (1, 2)
    info = read_info(root)
    rows = episode_rows(root)
    assert [(r["episode_index"], r["data/file_index"], r["meta/episodes/file_index"]) for r in rows] == [
        (0, 0, 0), (1, 1, 1)]
    assert rows[1]["dataset_from_index"] == rows[0]["length"]
    assert np.array_equal(_column(root, "index"), np.arange(info["total_frames"]))
    assert json.loads((root / "meta/stats.json").read_text())["action"]["count"] == [info["total_frames"]]
    assert len(read_tasks(root)) == 2
    # appending the same demonstration again reuses its task
    export_lerobot(demos[1:], spec, root, ExportOptions(video=False, append=True))
    assert len(read_tasks(root)) == 2 and read_info(root)["total_episodes"] == 3


def test_bad_inputs_give_one_line(demos, dataset, spec, tmp_path):
    out = tmp_path / "none"
    cases = [
        (["missing.mcap", "--out", str(out)], "error: missing.mcap: no such demonstration file"),
        ([str(demos[0]), "--retargeter", "wobbly", "--out", str(out)],
         "error: no retargeter named 'wobbly'; registered: kinematic, kinematic:contact, student, student:RUN, teacher:RUN"),
        ([str(demos[0]), "--out", str(dataset)],
         f"error: {dataset}: a dataset is already there; pass --append to add episodes to it, or choose another --out"),
    ]
    for args, line in cases:
        res = run_t2r("export", "lerobot", *args, "--hand", "leap", only_builtins=True)
        assert res.code == 2 and res.err.strip().splitlines() == [line]
    assert not out.exists()
    (tmp_path / "notes").mkdir()
    (tmp_path / "notes" / "a.txt").write_text("mine")
    with pytest.raises(DatasetError, match="notes: not empty and not a LeRobot dataset \\(no meta/info.json\\); "
                                           "choose another --out"):
        export_lerobot(demos[:1], spec, tmp_path / "notes", ExportOptions(video=False))
    with pytest.raises(ValidationError, match="mode"):
        ExportOptions(mode="floating")


def test_no_headless_gl_is_one_line(demos, tmp_path):
    env = {"MUJOCO_GL": "egl", "__EGL_VENDOR_LIBRARY_FILENAMES": str(tmp_path / "no_vendor.json")}
    res = run_t2r("export", "lerobot", str(demos[0]), "--hand", "leap", "--out", str(tmp_path / "ds"), env=env)
    assert res.code == 2
    (line,) = res.err.strip().splitlines()
    assert line.startswith("error: no headless OpenGL to render robot frames (egl: ")
    assert line.endswith("apt-get install -y libegl1 libosmesa6), or export without video (--no-video)")
    assert not (tmp_path / "ds").exists()


@pytest.mark.skipif(ctypes.util.find_library("OSMesa") is None,
                    reason="OSMesa is not installed (apt-get install -y libosmesa6)")
def test_falls_back_to_osmesa_when_egl_fails(demos, tmp_path):
    env = {"MUJOCO_GL": "", "__EGL_VENDOR_LIBRARY_FILENAMES": str(tmp_path / "no_vendor.json")}
    res = run_t2r("-v", "export", "lerobot", str(demos[0]), "--hand", "leap", "--out", str(tmp_path / "ds"),
                  "--fps", "10", "--width", "96", env=env)  # few, small frames: software OpenGL is slow
    assert res.code == 0, res.err
    assert "rendering with osmesa" in res.err
    assert read_info(tmp_path / "ds")["total_episodes"] == 1


def test_no_pyav_names_the_pip_command(monkeypatch):
    from t2r_toolkit.export.video import VideoError, encoder_name

    monkeypatch.setitem(sys.modules, "av", None)
    with pytest.raises(VideoError, match=r"writing videos needs PyAV: pip install 't2r-toolkit\[export\]'"):
        encoder_name()


def test_rendered_cameras_match_their_projection():
    """Spheres at known points land where the pinhole model of an off-centre, non-square camera puts them."""
    from t2r_toolkit.export.render import FrameRenderer, with_cameras

    T = np.eye(4)
    T[:3, :3] = Camera.look_at("x", (-0.6, 0.2, 0.5), (0.0, 0.0, 0.0)).T_world_cam[:3, :3]
    T[:3, 3] = (-0.6, 0.2, 0.5)
    cam = Camera("test", T, 320, 240, fx=300.0, fy=280.0, cx=190.0, cy=100.0)
    points = np.array([[0.0, 0.0, 0.0], [0.1, -0.15, 0.05], [-0.1, 0.12, -0.05]])

    def build(scene):
        for p in points:
            scene.worldbody.add_geom(type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[0.004, 0, 0], pos=p.tolist(),
                                     rgba=[1, 0, 0, 1])

    spec = mujoco.MjSpec()
    with_cameras(build, [cam])(spec)
    model = spec.compile()
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    with FrameRenderer(model, [cam]) as renderer:
        rgb = renderer.render(data)["test"]
    assert rgb.shape == (240, 320, 3)
    expected, depth = cam.project(points)
    assert (depth > 0).all()
    red = (rgb[..., 0] > 120) & (rgb[..., 1] < 60)
    for u, v in expected:
        near = np.argwhere(red[int(v) - 6:int(v) + 7, int(u) - 6:int(u) + 7])
        assert len(near), (u, v)
        centroid = near.mean(axis=0)[::-1] + [int(u) - 6, int(v) - 6]
        assert np.abs(centroid - [u, v]).max() < 0.75


def test_default_camera_looks_at_the_object():
    task = get_task("pick")
    instance = task.build(mujoco.MjSpec(), object="cube", seed=3)
    (cam,) = task.cameras(instance)
    uv, depth = cam.project(np.array([instance.object.pose_world[:3]]))
    assert cam.name == "front" and (cam.width, cam.height) == (320, 240) and depth[0] > 0.3
    assert abs(uv[0, 0] - 160) < 5 and 120 < uv[0, 1] < 200  # centred, below the middle (it looks above it)
    small = cam.resized(160)
    assert (small.width, small.height) == (160, 120)
    assert np.allclose(small.project(np.array([instance.object.pose_world[:3]]))[0], (uv + 0.5) / 2 - 0.5)


def test_image_stats_pool_exactly():
    rng = np.random.default_rng(0)
    episodes = [rng.integers(0, 256, (n, 8, 8, 3), dtype=np.uint8) for n in (3, 5)]
    parts = []
    for frames in episodes:
        s = ImageStats(stride=1)
        for f in frames:
            s.add(f)
        parts.append(s.stats())
    pooled = pool_image_stats(parts)
    pixels = np.concatenate([e.reshape(-1, 3) for e in episodes]) / 255.0
    direct = vector_stats(pixels)
    for key in ("min", "max", "mean", "std"):
        assert np.allclose(pooled[key].ravel(), direct[key]), key
    assert pooled["count"].tolist() == [8]


def _front() -> Camera:
    return Camera("front", np.eye(4), 320, 240, 1.0, 1.0, 0.0, 0.0)


def test_the_recordings_camera_is_used_when_it_has_one():
    from t2r_toolkit.demo.metadata import DemoMetadata
    from t2r_toolkit.export.episode import ExportError, episode_cameras
    from t2r_toolkit.sim.objects import scene_builder

    T = Camera.look_at("x", (-0.5, 0.3, 0.5), (0.0, 0.0, 0.05)).T_world_cam
    intrinsics = {"width": 640, "height": 360, "fx": 500.0, "fy": 500.0, "cx": 321.0, "cy": 181.0}
    meta = DemoMetadata(source="rec.mcap", task="pick", object="cube", seed=1,
                        extra={"T_world_cam": T.tolist(), "camera_intrinsics": intrinsics})
    (cam,) = episode_cameras(meta, scene_builder(meta), 320)
    assert (cam.name, cam.width, cam.height) == ("camera", 320, 180)
    assert np.allclose([cam.fx, cam.fy, cam.cx, cam.cy], [250.0, 250.0, 160.25, 90.25])
    assert np.allclose(cam.T_world_cam, T)
    # without intrinsics: the task's camera
    plain = DemoMetadata(source="rec.mcap", task="pick", object="cube", seed=1, extra={"T_world_cam": T.tolist()})
    assert episode_cameras(plain, scene_builder(plain), 320)[0].name == "front"
    bad = DemoMetadata(source="rec.mcap", task="pick", seed=1,
                       extra={"T_world_cam": T.tolist(), "camera_intrinsics": {"width": 640}})
    with pytest.raises(ExportError, match="^rec.mcap: metadata camera_intrinsics / T_world_cam: expected"):
        episode_cameras(bad, scene_builder(bad), 320)


def test_a_failing_demonstration_loses_only_itself(demos, spec, tmp_path):
    from t2r_toolkit.demo.format import DemoWriter
    from t2r_toolkit.demo.reader import read_demo

    broken = tmp_path / "no_task.mcap"  # a recording whose metadata cannot rebuild its scene
    demo = read_demo(demos[0])
    with DemoWriter(broken, metadata={k: v for k, v in demo.metadata.items() if k != "task"}) as out:
        for topic in demo.topics:
            stream = demo[topic]
            for k in range(len(stream)):
                out.write(topic, stream.data[k], t_device=stream.t_device[k], t_host=stream.t_host[k])
    root = tmp_path / "ds"
    with pytest.raises(T2RError, match=f"no_task.mcap: metadata lacks task.*\\(the 1 episode exported before it is "
                                       f"kept in {root}\\)$"):
        export_lerobot([demos[0], broken], spec, root, ExportOptions(video=False))
    assert read_info(root)["total_episodes"] == 1
    assert not list(root.rglob("*.partial"))
