"""``t2r hands show NAME --view``: the hand in viser, with what its hand file says about it.

Shown at the rest pose: the collision geoms (each tactile region in its own colour, the rest grey), the
base body's frame and the human wrist (operator) frame the mount puts on it, every keypoint frame (a
sphere with its label) joined by a line to the human hand's rest keypoint it follows (scaled about the
wrist by the hand file's scale: where the IK would aim it). ``--screenshot F.png`` renders the page in
headless Chromium and exits.
"""

from __future__ import annotations

import logging
import os
import shutil
import signal
import subprocess
import tempfile
import time
from pathlib import Path

import mujoco
import numpy as np

log = logging.getLogger(__name__)

REGION_COLOURS = [(230, 80, 60), (60, 160, 230), (80, 190, 90), (240, 180, 40), (170, 90, 210), (40, 200, 190),
                  (240, 120, 170), (140, 110, 70), (120, 120, 240)]
ROBOT_POINT = (250, 60, 60)
HUMAN_POINT = (60, 120, 250)


def human_targets(spec, side: str) -> np.ndarray:
    """The simulated human hand's rest keypoints, scaled by the hand file and put in the base body's frame."""
    from t2r_toolkit.synth.human.hand import build_human_hand

    model, human = build_human_hand(side=side)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    kp = human.keypoints_operator(data) * spec.retarget.scale
    T_base_wrist = np.linalg.inv(spec.base.mount.matrix())
    return kp @ T_base_wrist[:3, :3].T + T_base_wrist[:3, 3]


def build_scene(server, hand) -> tuple[np.ndarray, np.ndarray]:
    """Populate ``server`` with the hand; returns a camera target (the keypoints' centre) and eye (in front of
    the palm), world."""
    from t2r_toolkit.viewer import MjView

    spec, model = hand.spec, hand.model
    data = mujoco.MjData(model)
    hand.set_q(data, hand.clip(np.zeros(hand.dof)))
    mujoco.mj_forward(model, data)
    view = MjView(server, model, root="/hand", groups=tuple(range(6)))
    view.update(data)
    region_geoms = set()
    for k, (region, cfg) in enumerate(spec.tactile_regions.items()):
        ids = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, g) for g in cfg.geoms]
        view.color_geoms(ids, REGION_COLOURS[k % len(REGION_COLOURS)])
        region_geoms.update(ids)
        centre = np.mean([data.geom_xpos[i] for i in ids], axis=0)
        server.scene.add_label(f"/regions/{region}", f"{region} ({cfg.human})", position=centre)
    view.color_geoms([g for g in range(model.ngeom) if g not in region_geoms], (175, 175, 175))
    T_world_base = np.eye(4)
    T_world_base[:3, :3] = data.xmat[hand.base_body_id].reshape(3, 3)
    T_world_base[:3, 3] = data.xpos[hand.base_body_id]
    T_world_wrist = T_world_base @ np.linalg.inv(spec.base.mount.matrix())
    for name, T in (("base", T_world_base), ("wrist", T_world_wrist)):
        quat = np.empty(4)
        mujoco.mju_mat2Quat(quat, T[:3, :3].reshape(-1))
        server.scene.add_frame(f"/frames/{name}", wxyz=quat, position=T[:3, 3], axes_length=0.04, axes_radius=0.002)
        server.scene.add_label(f"/frames/{name}/label", name, position=(0.0, 0.0, 0.045))
    robot = hand.keypoint_positions(data)
    human_base = human_targets(spec, spec.side)
    human = human_base @ T_world_base[:3, :3].T + T_world_base[:3, 3]
    segments = []
    for i, kp in enumerate(spec.keypoints):
        server.scene.add_icosphere(f"/keypoints/robot_{i}", radius=0.004, color=ROBOT_POINT, position=robot[i])
        server.scene.add_label(f"/keypoints/robot_{i}/label", f"{kp.frame} <- {kp.human}", position=(0, 0, 0.008))
        server.scene.add_icosphere(f"/keypoints/human_{i}", radius=0.003, color=HUMAN_POINT,
                                   position=human[kp.human])
        segments.append([robot[i], human[kp.human]])
    if segments:
        server.scene.add_line_segments("/keypoints/correspondences", points=np.array(segments, np.float32),
                                       colors=(90, 90, 90), thickness=2.0,
                                       thickness_units="screen")
    target = 0.5 * (robot.mean(axis=0) + T_world_wrist[:3, 3]) if len(robot) else T_world_base[:3, 3]
    x, y, z = T_world_wrist[:3, :3].T
    return target, target + 0.22 * x + 0.08 * y + 0.1 * z


def screenshot(server, target: np.ndarray, eye: np.ndarray, path: Path, *, size=(960, 720),
               timeout: float = 60.0) -> None:
    """Render the viewer page in headless Chromium and save it as a PNG."""
    from PIL import Image

    browser = shutil.which("chromium") or shutil.which("chromium-browser")
    if browser is None:
        from t2r_toolkit.errors import T2RError

        raise T2RError("--screenshot needs Chromium (apt-get install chromium)")
    url = f"http://127.0.0.1:{server.get_port()}"
    with tempfile.TemporaryDirectory() as profile:
        proc = subprocess.Popen([browser, "--headless", "--no-sandbox", "--disable-gpu", "--no-first-run",
                                 "--disable-background-networking", "--disable-component-update", "--disable-sync",
                                 f"--user-data-dir={profile}", f"--window-size={size[0]},{size[1]}", url],
                                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
        try:
            deadline = time.monotonic() + timeout
            while not server.get_clients():
                if time.monotonic() > deadline:
                    from t2r_toolkit.errors import T2RError

                    raise T2RError(f"Chromium did not open the viewer within {timeout:.0f} s")
                time.sleep(0.1)
            client = next(iter(server.get_clients().values()))
            from t2r_toolkit.collect.view import look_at

            image = client.get_render(size[1], size[0], position=eye, wxyz=look_at(eye, target), timeout=timeout)
        finally:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(10)
    path.parent.mkdir(parents=True, exist_ok=True)
    Image.fromarray(np.asarray(image)[..., :3]).save(path)
