"""`t2r export foxglove`: the companion MCAP read back with the mcap reader and protobuf, message by message, against
the demonstration and the robot episode `t2r export lerobot` computes."""

from __future__ import annotations

import io
from collections import defaultdict
from pathlib import Path

import numpy as np
import pytest
from conftest import run_t2r

from t2r_toolkit.demo.prepare import prepare
from t2r_toolkit.export.episode import robot_episode
from t2r_toolkit.export.scene import CONTACT, PAD
from t2r_toolkit.plugins import get_plugins
from t2r_toolkit.synth import synthesize

pytest.importorskip("foxglove", reason="the companion needs foxglove-sdk: pip install 't2r-toolkit[foxglove]'")
mcap_protobuf = pytest.importorskip("mcap_protobuf", reason="reading it back needs mcap-protobuf-support (dev extra)")


@pytest.fixture(scope="module")
def demo(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("demos") / "pick_1.mcap"
    synthesize("pick", object="cube", seed=1, speed="fast", path=path)
    return path


@pytest.fixture(scope="module")
def companion(demo, tmp_path_factory) -> tuple[Path, str]:
    out = tmp_path_factory.mktemp("foxglove")
    res = run_t2r("export", "foxglove", str(demo), "--hand", "leap", "--out", str(out))
    assert res.code == 0, res.err
    return out / "pick_1.foxglove.mcap", res.out


def _read(path: Path):
    """{topic: [decoded message]}, {topic: schema name}, the metadata records: with mcap's reader and its protobuf
    decoder, as any MCAP tool reads the file."""
    from mcap.reader import make_reader
    from mcap_protobuf.decoder import DecoderFactory

    messages, schemas = defaultdict(list), {}
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        for channel in summary.channels.values():
            schema = summary.schemas[channel.schema_id]
            schemas[channel.topic] = (schema.name, schema.encoding, channel.message_encoding)
        for _, channel, message, decoded in reader.iter_decoded_messages(log_time_order=True):
            messages[channel.topic].append((message.log_time, decoded))
        metadata = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
    return messages, schemas, metadata


def test_the_companion_opens_with_foxgloves_schemas(companion, demo):
    path, out = companion
    assert out.startswith(f"{path}: ") and "/robot/scene" in out
    messages, schemas, metadata = _read(path)
    assert schemas == {
        "/tf": ("foxglove.FrameTransforms", "protobuf", "protobuf"),
        "/scene": ("foxglove.SceneUpdate", "protobuf", "protobuf"),
        "/robot/scene": ("foxglove.SceneUpdate", "protobuf", "protobuf"),
        "/human/hand": ("foxglove.SceneUpdate", "protobuf", "protobuf"),
        "/robot/camera/image": ("foxglove.CompressedImage", "protobuf", "protobuf"),
        "/robot/camera/calibration": ("foxglove.CameraCalibration", "protobuf", "protobuf"),
    }
    prepared = prepare(demo, 30.0, touch=False)
    T = prepared.frames
    assert {topic: len(v) for topic, v in messages.items()} == {**{t: T for t in schemas}, "/scene": 1}
    assert metadata["t2r.export"] == {"source": "pick_1.mcap", "hand": "leap_right", "retargeter": "kinematic:contact",
                                      "mode": "tracked", "fps": "30", "threshold_n": "0.5"}
    # the transforms are the recording's, at its frames' times
    for k in (0, T // 2, T - 1):
        t_ns, tf = messages["/tf"][k]
        assert t_ns == round(prepared.t[k] * 1e9)
        frames = {(x.parent_frame_id, x.child_frame_id): x for x in tf.transforms}
        wrist = frames[("world", "human/wrist")]
        got = [wrist.translation.x, wrist.translation.y, wrist.translation.z,
               wrist.rotation.w, wrist.rotation.x, wrist.rotation.y, wrist.rotation.z]
        assert np.allclose(got, prepared.wrist[k])
        tip = frames[("human/wrist", "human/kp8")].translation
        assert np.allclose([tip.x, tip.y, tip.z], prepared.keypoints[k, 8])
        obj = frames[("world", "object")].translation
        assert np.allclose([obj.x, obj.y, obj.z], prepared.object_pose[k, :3])
        assert ("world", "front") in frames  # the rendered camera's pose, for the 3D panel's image
    # images decode and match their calibration
    from PIL import Image

    _, image = messages["/robot/camera/image"][T // 2]
    _, calib = messages["/robot/camera/calibration"][T // 2]
    assert image.format == "jpeg" and image.frame_id == calib.frame_id == "front"
    assert Image.open(io.BytesIO(image.data)).size == (calib.width, calib.height) == (320, 240)
    assert calib.K[8] == 1.0 and calib.K[0] > 0 and len(calib.P) == 12


def test_the_robot_scene_shows_the_exports_contacts(companion, demo):
    spec = get_plugins().hands.get("leap")
    messages, _, _ = _read(companion[0])
    prepared = prepare(demo, 30.0, touch=False)
    tactile = robot_episode(prepared, spec).columns["observation.tactile"]
    K = len(spec.tactile_regions)
    in_contact = tactile[:, K:] > 0.5
    assert in_contact.any() and not in_contact.all()

    def count(entity, rgba) -> int:
        prims = list(entity.cubes) + list(entity.cylinders)  # a capsule pad: one cylinder (and two spheres)
        return sum(np.allclose([p.color.r, p.color.g, p.color.b, p.color.a], rgba) for p in prims)

    red = np.array([count(update.entities[0], CONTACT) for _, update in messages["/robot/scene"]])
    blue = np.array([count(update.entities[0], PAD) for _, update in messages["/robot/scene"]])
    # each of LEAP's regions is one geom: as many red pads as regions in contact, the others blue
    assert np.array_equal(red, in_contact.sum(axis=1))
    assert np.array_equal(red + blue, np.full(len(red), K))
    robot, obj = messages["/robot/scene"][0][1].entities
    assert (robot.id, obj.id, robot.frame_id) == ("robot", "object", "world")
    assert len(robot.cubes) + len(robot.cylinders) == 75 and len(obj.cubes) == 1  # LEAP: 71 boxes, 4 capsules
    (static,) = messages["/scene"][0][1].entities
    assert static.id == "scene" and len(static.cubes) >= 1  # the table


def test_bad_inputs_give_one_line(demo, tmp_path):
    res = run_t2r("export", "foxglove", str(tmp_path / "missing.mcap"), "--hand", "leap", "--out", str(tmp_path))
    assert res.code == 2 and res.err.strip() == f"error: {tmp_path / 'missing.mcap'}: no such demonstration file"
