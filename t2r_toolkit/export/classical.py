"""The built-in frame processor ``classical``: no learned model, only the recording's own geometry and OpenCV.

1. **Segment**: the tracked human hand model projected into the camera (`hand_mask`): each MANO bone a capsule of
   ``finger_radius_m``, the palm the polygon of the wrist and the knuckles, projected with the recording's
   ``T_world_cam`` and intrinsics, grown by ``margin_px`` for the tracker's error and the hand's width.
2. **Inpaint**: ``cv2.inpaint`` (Telea's method, ``inpaint_radius_px``) fills the mask from its surroundings.
3. **Composite**: the rendered robot hand over it, its edge softened by ``feather_px`` (alpha blending).

It stands in for the paper's SAM (segment) + ProPainter (video inpainting): a mask from the hand model covers the
whole hand only as well as the tracking does, and it cannot tell the hand from the object where the two overlap
in the image (the object there is inpainted too; the rendered robot is then composited over the object's rendered
pose only where the robot is in front of it). Options are keywords of the factory, e.g. ``margin_px=4``.
"""

from __future__ import annotations

import numpy as np

from t2r_toolkit.export.processing import CameraFrame, StagedProcessor
from t2r_toolkit.hands.spec import MANO_BONES
from t2r_toolkit.sensors.camera import require_cv2
from t2r_toolkit.tasks.camera import Camera

PALM = (0, 1, 5, 9, 13, 17)
"""MANO keypoints of the palm's outline: wrist, thumb base and the four knuckles."""


def hand_mask(camera: Camera, keypoints_world: np.ndarray, *, finger_radius_m: float = 0.011,
              margin_px: float = 3.0) -> np.ndarray:
    """(H, W) bool: the pixels of a hand of MANO ``keypoints_world`` (21, 3) [m], each bone a capsule of
    ``finger_radius_m`` [m] and the palm filled, grown by ``margin_px``; nothing for keypoints behind the camera."""
    cv2 = require_cv2()
    mask = np.zeros((camera.height, camera.width), np.uint8)
    uv, depth = camera.project(np.asarray(keypoints_world, float))
    ok = depth > 1e-3
    radius = np.where(ok, camera.fx * finger_radius_m / np.maximum(depth, 1e-3), 0.0) + margin_px
    px = np.round(uv * 4).astype(np.int64)  # 2 fractional bits: cv2 draws at sub-pixel positions
    palm = [i for i in PALM if ok[i]]
    if len(palm) >= 3:
        cv2.fillPoly(mask, [px[palm].reshape(-1, 1, 2).astype(np.int32)], 255, lineType=cv2.LINE_8, shift=2)
        # the palm's outline as thick as its bones, so the polygon's edge is grown like them
        cv2.polylines(mask, [px[palm].reshape(-1, 1, 2).astype(np.int32)], True, 255,
                      thickness=max(1, round(2 * radius[palm].mean())), shift=2)
    for a, b in MANO_BONES:
        if ok[a] and ok[b]:
            thickness = max(1, round(radius[a] + radius[b]))  # a capsule's width, both ends' mean
            cv2.line(mask, tuple(int(v) for v in px[a]), tuple(int(v) for v in px[b]), 255, thickness,
                     lineType=cv2.LINE_8, shift=2)
    return mask > 0


class ClassicalProcessor(StagedProcessor):
    """``classical``: the projected hand model, ``cv2.inpaint`` and alpha compositing (see the module docstring)."""

    def __init__(self, *, finger_radius_m: float = 0.011, margin_px: float = 3.0, inpaint_radius_px: float = 5.0,
                 feather_px: float = 1.0):
        self.cv2 = require_cv2()
        self.finger_radius_m, self.margin_px = float(finger_radius_m), float(margin_px)
        self.inpaint_radius_px, self.feather_px = float(inpaint_radius_px), float(feather_px)

    def segment(self, frame: CameraFrame) -> np.ndarray:
        return hand_mask(frame.camera, frame.keypoints_world, finger_radius_m=self.finger_radius_m,
                         margin_px=self.margin_px)

    def inpaint(self, frame: CameraFrame, mask: np.ndarray) -> np.ndarray:
        if not mask.any():
            return frame.image.copy()
        return self.cv2.inpaint(np.ascontiguousarray(frame.image), mask.astype(np.uint8) * 255,
                                self.inpaint_radius_px, self.cv2.INPAINT_TELEA)

    def composite(self, frame: CameraFrame, background: np.ndarray) -> np.ndarray:
        alpha = frame.robot_mask.astype(np.float32)
        if self.feather_px > 0:
            alpha = self.cv2.GaussianBlur(alpha, (0, 0), self.feather_px) * frame.robot_mask  # soft inside edge only
        alpha = alpha[..., None]
        out = alpha * frame.robot.astype(np.float32) + (1.0 - alpha) * background.astype(np.float32)
        return np.clip(np.round(out), 0, 255).astype(np.uint8)
