"""Frame processors: the classical one's stages against hand-made frames; `t2r export lerobot` processing a
synthetic recording's camera (the person's hand gone, the robot's in); a plugin's processor through the hook."""

from __future__ import annotations

import textwrap
from pathlib import Path

import numpy as np
import pytest
from conftest import make_plugin_dist, skin_mask, t2r

from t2r_toolkit.export.processing import CameraFrame, StagedProcessor, build_processor
from t2r_toolkit.tasks.camera import Camera

cv2 = pytest.importorskip("cv2", reason="the classical processor needs OpenCV: pip install 't2r-toolkit[camera]'")
av = pytest.importorskip("av", reason="the export tests decode the videos they write")

CAMERA_KEY = "observation.images.camera"


def _flat_hand(camera: Camera) -> np.ndarray:
    """(21, 3) [m] MANO keypoints of an open hand 0.4 m in front of ``camera``, fingers up in the image."""
    kp = np.zeros((21, 3))
    for f, x in enumerate((-0.045, -0.02, 0.0, 0.02, 0.04)):
        for j in range(4):
            kp[1 + 4 * f + j] = [x * (1 + 0.2 * j), -0.02 - 0.022 * (j + 1) - (0.02 if f else 0.0), 0.0]
    kp[:, 1] += 0.06
    cam = kp + [0.0, 0.0, 0.4]
    return cam @ camera.T_world_cam[:3, :3].T + camera.T_world_cam[:3, 3]


def _frame(camera: Camera, keypoints: np.ndarray, robot_box=(10, 20, 60, 80)) -> CameraFrame:
    """A grey background with the hand painted in skin colour (thinner than the processor's mask) and a rendered
    robot that is a blue box."""
    from t2r_toolkit.export.classical import hand_mask

    image = np.full((camera.height, camera.width, 3), (120, 125, 130), np.uint8)
    image[hand_mask(camera, keypoints, finger_radius_m=0.007, margin_px=0)] = (220, 175, 150)
    robot = np.zeros_like(image)
    robot[...] = (20, 40, 200)
    mask = np.zeros(image.shape[:2], bool)
    v0, u0, v1, u1 = robot_box
    mask[v0:v1, u0:u1] = True
    return CameraFrame(index=0, t=0.0, image=image, robot=robot, robot_mask=mask, camera=camera,
                       keypoints_world=keypoints, object_pose=np.r_[0, 0, 0, 1, 0, 0, 0.0])


def test_the_classical_stages():
    camera = Camera.look_at("camera", (0.0, -0.5, 0.3), (0.0, 0.0, 0.1), width=160, height=120)
    keypoints = _flat_hand(camera)
    frame = _frame(camera, keypoints)
    processor = build_processor("classical")
    assert isinstance(processor, StagedProcessor)
    mask = processor.segment(frame)
    painted = np.any(frame.image != (120, 125, 130), axis=-1)
    assert painted.sum() > 300 and mask[painted].all()  # the model's mask covers the whole hand
    assert mask.sum() < 3 * painted.sum()  # ... and not much more
    background = processor.inpaint(frame, mask)
    error = np.abs(background.astype(int) - (120, 125, 130))
    assert error.max() <= 8 and error[mask].mean() < 3.0  # the hand (~100 away) is gone, the grey filled in
    assert np.array_equal(background[~mask], frame.image[~mask])  # nothing else touched
    (out,) = processor.process(frame)
    inner = np.zeros_like(frame.robot_mask)
    inner[15:55, 25:75] = True  # 5 px from the feathered edge (a Gaussian of 1 px reaches 4 px)
    assert np.array_equal(out[inner], frame.robot[inner])
    outside = ~frame.robot_mask & ~mask
    assert np.array_equal(out[outside], frame.image[outside])


def test_a_hand_behind_the_camera_masks_nothing():
    camera = Camera.look_at("camera", (0.0, -0.5, 0.3), (0.0, 0.0, 0.1), width=160, height=120)
    behind = 2 * camera.T_world_cam[:3, 3] - _flat_hand(camera)  # mirrored through the camera centre
    assert not build_processor("classical").segment(_frame(camera, behind)).any()


def _video_frames(root: Path, key: str) -> list[np.ndarray]:
    (path,) = sorted(root.glob(f"videos/{key}/chunk-*/file-*.mp4"))
    with av.open(str(path)) as container:
        return [f.to_ndarray(format="rgb24") for f in container.decode(video=0)]


@pytest.fixture(scope="module")
def processed(camera_demo, tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("processed") / "ds"
    res = t2r("export", "lerobot", str(camera_demo), "--hand", "leap", "--out", str(root))
    assert res.code == 0, res.err
    return root


def test_the_export_replaces_the_human_hand_by_the_robots(processed, camera_demo):
    from t2r_toolkit.demo.images import camera_images
    from t2r_toolkit.demo.prepare import prepare
    from t2r_toolkit.export.dataset import read_info

    info = read_info(processed)
    assert info["features"][CAMERA_KEY]["shape"] == [240, 320, 3]
    assert not any(k.startswith("observation.images.front") for k in info["features"])
    frames = _video_frames(processed, CAMERA_KEY)
    prepared = prepare(camera_demo, 30.0, touch=False)
    cam = camera_images(prepared.raw)["camera"]
    nearest = cam.nearest(prepared.t)
    assert len(frames) == prepared.frames
    before = kept = 0
    for k in range(0, len(frames), 10):
        skin = skin_mask(cam.rgb(int(nearest[k])))
        before += skin.sum()
        kept += (skin & skin_mask(frames[k])).sum()
    assert before > 5000 and kept < 0.05 * before, (before, kept)  # the person's hand's pixels show no skin now
    # ... and the robot hand is there: dark grey pixels the recording never has
    dark = [((f.max(axis=-1) < 90) & (f.min(axis=-1) > 15)).sum() for f in frames[::10]]
    assert min(dark[3:]) > 300


def test_a_plugins_processor_is_used_through_the_hook(camera_demo, plugin_path, tmp_path):
    make_plugin_dist(plugin_path, "t2r-negative", "negative", "t2r_negative", textwrap.dedent("""
        from t2r_toolkit import hookimpl
        from t2r_toolkit.export.processing import FrameProcessor

        class Negative(FrameProcessor):
            '''Holds every frame back until the end, as a video inpainter would, then returns their negatives.'''
            def __init__(self):
                self.held = []
            def process(self, frame):
                self.held.append(255 - frame.image)
                return []
            def finish(self):
                out, self.held = self.held, []
                return out

        @hookimpl
        def t2r_frame_processors(register):
            register("negative", Negative)
    """))
    res = t2r("plugins")
    assert "frame_processors" in res.out
    root = tmp_path / "ds"
    res = t2r("export", "lerobot", str(camera_demo), "--hand", "leap", "--out", str(root), "--processor", "negative")
    assert res.code == 0, res.err
    from t2r_toolkit.demo.images import camera_images
    from t2r_toolkit.demo.prepare import prepare

    prepared = prepare(camera_demo, 30.0, touch=False)
    cam = camera_images(prepared.raw)["camera"]
    k = prepared.frames // 2
    frame = _video_frames(root, CAMERA_KEY)[k]
    want = 255 - cam.rgb(int(cam.nearest(prepared.t)[k])).astype(int)
    assert np.abs(frame.astype(int) - want).mean() < 6  # the negative, through a lossy codec


def test_an_unknown_processor_is_one_line(camera_demo, tmp_path):
    res = t2r("export", "lerobot", str(camera_demo), "--hand", "leap", "--out", str(tmp_path / "ds"),
              "--processor", "sam")
    assert res.code == 2 and res.err == "error: no frame processor named 'sam'; registered: classical\n"
    assert not (tmp_path / "ds").exists()
