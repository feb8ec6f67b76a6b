"""``camera:`` sources: a real folder of image files recorded with ``t2r sensors record`` into Foxglove's image
schemas and read back; bad options; the synthetic demonstrator's camera against its own hand's keypoints."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from conftest import skin_mask, t2r

from t2r_toolkit.demo.images import camera_images
from t2r_toolkit.demo.reader import read_demo
from t2r_toolkit.sensors.base import SensorError, open_driver

cv2 = pytest.importorskip("cv2", reason="camera devices need OpenCV: pip install 't2r-toolkit[camera]'")
pytest.importorskip("foxglove", reason="camera images are written with foxglove-sdk")

K = {"fx": 400.0, "fy": 410.0, "cx": 79.5, "cy": 59.5}


def _images(n: int = 5, size=(160, 120)) -> list[np.ndarray]:
    """Distinct RGB test pictures: a moving disc and a bar on a gradient."""
    w, h = size
    out = []
    for k in range(n):
        img = np.zeros((h, w, 3), np.uint8)
        img[..., 0] = np.linspace(0, 255, w, dtype=np.uint8)[None]
        cv2.circle(img, (20 + 25 * k, h // 2), 12, (255, 255, 0), -1)
        cv2.rectangle(img, (5, 5 + 10 * k), (40, 12 + 10 * k), (0, 80, 255), -1)
        out.append(img)
    return out


@pytest.fixture
def folder(tmp_path) -> tuple[Path, list[np.ndarray]]:
    images = _images()
    root = tmp_path / "rgb"
    root.mkdir()
    for k, img in enumerate(images):  # numeric stems in value order: 2 sorts before 10
        cv2.imwrite(str(root / f"{2 * k + (8 if k else 0)}.png"), img[..., ::-1])
    (root / "5.jpg").write_bytes(b"not an image")  # counted and skipped
    (root / "notes.txt").write_text("ignored")
    return root, images


def test_a_folder_records_into_foxgloves_schemas(folder, tmp_path):
    from mcap.reader import make_reader

    root, images = folder
    out = tmp_path / "cam.mcap"
    uri = f"camera:{root}?rate=15&start=2.0&fx={K['fx']}&fy={K['fy']}&cx={K['cx']}&cy={K['cy']}"
    res = t2r("sensors", "record", uri, "--out", str(out), "--quiet")
    assert res.code == 0, res.err
    demo = read_demo(out)
    (cam,) = camera_images(demo).values()
    assert (cam.name, cam.width, cam.height, len(cam)) == ("camera", 160, 120, 5)
    assert cam.intrinsics == (K["fx"], K["fy"], K["cx"], K["cy"])
    for k, img in enumerate(images):
        assert np.array_equal(cam.rgb(k), img)  # PNG, passed on unchanged
    # the image of frame id N (its file's stem) at start + N / rate on the device clock; the garbage file is none
    assert np.allclose(cam.stream.t_device, 2.0 + np.array([0, 10, 12, 14, 16]) / 15)
    stats = demo.metadata["driver_stats"][uri.split("?")[0]]
    assert stats["frames"] == 5 and stats["corrupt"] == 1 and stats["errors"] == {"not a JPEG or PNG image": 1}
    # what any MCAP reader sees: Foxglove's schemas, protobuf messages that decode
    from mcap_protobuf.decoder import DecoderFactory

    with open(out, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        decoded = {}
        for schema, channel, _, msg in reader.iter_decoded_messages():
            decoded.setdefault(channel.topic, (schema.name, msg))
    assert decoded["/camera/camera/image"][0] == "foxglove.CompressedImage"
    assert decoded["/camera/camera/image"][1].format == "png"
    name, calib = decoded["/camera/camera/calibration"]
    assert name == "foxglove.CameraCalibration" and (calib.width, calib.height) == (160, 120)
    assert list(calib.K) == [K["fx"], 0, K["cx"], 0, K["fy"], K["cy"], 0, 0, 1]


def test_jpeg_files_are_passed_on_as_they_are(tmp_path):
    root = tmp_path / "jpg"
    root.mkdir()
    img = _images(1)[0]
    cv2.imwrite(str(root / "000.jpg"), img[..., ::-1], [cv2.IMWRITE_JPEG_QUALITY, 70])
    (tmp_path / "K.txt").write_text("300 0 80\n0 300 60\n0 0 1\n")
    with open_driver(f"camera:{root}?name=wrist&calibration={tmp_path / 'K.txt'}") as cam:
        frame = cam.read()
    assert frame.data == (root / "000.jpg").read_bytes() and frame.format == "jpeg"
    assert (frame.camera, frame.width, frame.height, frame.intrinsics) == ("wrist", 160, 120, (300, 300, 80, 60))
    assert math.isclose(frame.t_device, 0.0)


@pytest.mark.parametrize("query, message", [
    ("fx=400&fy=400", "intrinsics need all of fx fy cx cy [px]; missing cx, cy"),
    ("fx=400&fy=400&cx=1&cy=1&calibration=x.json", "give fx fy cx cy or calibration=FILE, not both"),
    ("fx=-1&fy=400&cx=1&cy=1", "intrinsics fx=-1.0 fy=400.0 cx=1.0 cy=1.0: focal lengths must be > 0 px"),
    ("format=bmp", "format 'bmp': expected jpeg or png"),
    ("name=a/b", "name 'a/b': expected a non-empty name without '/'"),
])
def test_bad_options_are_one_line(folder, query, message):
    root, _ = folder
    with pytest.raises(SensorError, match=f"^camera:{root}: " + message.replace("[", r"\[").replace("]", r"\]")):
        open_driver(f"camera:{root}?{query}").open()


def test_a_calibration_for_another_size_is_refused(folder, tmp_path):
    root, _ = folder
    calib = tmp_path / "cam.json"
    calib.write_text(json.dumps({"width": 640, "height": 480, **K}))
    with pytest.raises(SensorError, match="the calibration is for 640 x 480 px images, the camera's are 160 x 120 px"):
        open_driver(f"camera:{root}?calibration={calib}").open()
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"fx": 1}))
    with pytest.raises(SensorError, match=f"^{bad}: cannot read the camera intrinsics: no fy, cx, cy"):
        open_driver(f"camera:{root}?calibration={bad}")


def test_a_missing_device_is_one_line(tmp_path):
    res = t2r("sensors", "record", "camera:/dev/no-such-camera", "--out", str(tmp_path / "x.mcap"))
    assert res.code == 2
    assert res.err.strip() == "error: camera:/dev/no-such-camera: no such camera device or folder '/dev/no-such-camera'"


def test_the_synthetic_camera_films_the_hand_it_records(camera_demo):
    """The rendered camera and the recorded hand motion agree: the skin-coloured pixels of a frame sit where the
    recorded keypoints project with the recording's T_world_cam and intrinsics."""
    from t2r_toolkit.geometry import quat_to_matrix
    from t2r_toolkit.tasks.camera import Camera

    demo = read_demo(camera_demo)
    cam = camera_images(demo)["camera"]
    assert abs(len(cam) - 30 * demo.duration) < 3
    meta = demo.metadata["camera_intrinsics"]
    assert (meta["width"], meta["height"]) == (cam.width, cam.height) == (320, 240)
    assert np.allclose(cam.intrinsics, [meta["fx"], meta["fy"], meta["cx"], meta["cy"]])
    camera = Camera("camera", np.asarray(demo.metadata["T_world_cam"]), 320, 240, *cam.intrinsics)
    wrist, keypoints = demo["/human/wrist"], demo["/human/keypoints"]
    checked = 0
    for i in range(0, len(cam), 20):
        j = int(np.argmin(np.abs(wrist.t - cam.t[i])))
        if abs(wrist.t[j] - cam.t[i]) > 0.02:
            continue
        pose = wrist.data[j]
        world = keypoints.data[j] @ quat_to_matrix(pose[3:]).T + pose[:3]
        uv, depth = camera.project(world)
        skin = skin_mask(cam.rgb(i))
        assert (depth > 0).all()
        near = [skin[max(0, round(v) - 4):round(v) + 5, max(0, round(u) - 4):round(u) + 5].any()
                for u, v in uv]
        assert np.mean(near) >= 0.6, f"image {i}: skin at {sum(near)} of 21 keypoints"  # some hidden by the cube
        vs, us = np.nonzero(skin)
        nearest = np.hypot(us[:, None] - uv[None, :, 0], vs[:, None] - uv[None, :, 1]).min(axis=1)
        assert len(us) > 200 and np.median(nearest) < 10  # [px]: the skin is where the keypoints are
        checked += 1
    assert checked >= 5
