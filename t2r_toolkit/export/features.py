"""The features of an exported dataset: what each frame holds, with its dtype, shape and per-element names.

Policy inputs and outputs follow LeRobot's names (``observation.*``, ``action``); the human demonstration the frame
came from is kept under ``provenance.human.*``, which LeRobot's policies never read (they take ``observation.*``
and ``action`` only), so a policy cannot be trained on the human's touch by mistake.

=================================  =========  ===================================================================
key                                shape      what
=================================  =========  ===================================================================
``observation.state``              dof + 7    the simulated robot's joint positions [rad] (hand file order), then
                                              its base pose in the world [m, wxyz]
``observation.tactile``            2 K        each tactile region's net contact force [N], then its contact
                                              (1.0 at >= the threshold, else 0.0), hand file region order
``observation.environment_state``  7          the object's pose in the world (simulated) [m, wxyz]
``observation.images.<camera>``    H, W, 3    the rendered robot hand and object (video)
``action``                         dof + 7    the retargeter's joint targets [rad], then its base pose target
``provenance.human.keypoints``     63         the human's 21 keypoints in the operator frame [m], x y z each
``provenance.human.wrist``         7          the human's T_world_wrist [m, wxyz]
``provenance.human.object_pose``   7          the tracked object pose of the recording [m, wxyz]
``provenance.human.touch``         9          the human's binarised touch on T1..T5, P1..P4 (with a glove)
=================================  =========  ===================================================================
"""

from __future__ import annotations

from collections.abc import Sequence

from t2r_toolkit.errors import T2RError
from t2r_toolkit.hands.spec import HUMAN_REGIONS, HandSpec
from t2r_toolkit.tasks.camera import Camera

POSE = ("x", "y", "z", "qw", "qx", "qy", "qz")
IMAGE_PREFIX = "observation.images."
KEYPOINTS = 21
DEFAULT_FEATURES = {
    "timestamp": {"dtype": "float32", "shape": [1], "names": None},
    "frame_index": {"dtype": "int64", "shape": [1], "names": None},
    "episode_index": {"dtype": "int64", "shape": [1], "names": None},
    "index": {"dtype": "int64", "shape": [1], "names": None},
    "task_index": {"dtype": "int64", "shape": [1], "names": None},
}
"""The bookkeeping columns every LeRobot frame has."""


class FeatureMismatch(T2RError):
    """Episodes whose features differ from the dataset's (another hand, camera or set of streams)."""


def pose_names(prefix: str) -> list[str]:
    return [f"{prefix}.{axis}" for axis in POSE]


def vector(names: Sequence[str], dtype: str = "float32") -> dict:
    return {"dtype": dtype, "shape": [len(names)], "names": list(names)}


def robot_features(spec: HandSpec, cameras: Sequence[Camera], *, human_touch: bool) -> dict[str, dict]:
    """The features of episodes of ``spec`` rendered from ``cameras`` (none: no video); ``human_touch``: the
    recordings have a glove. Bookkeeping columns (`DEFAULT_FEATURES`) last, as LeRobot writes them."""
    joints = list(spec.joints)
    regions = list(spec.tactile_regions)
    features = {
        "observation.state": vector(joints + pose_names("base")),
        "observation.tactile": vector([f"{r}.force_N" for r in regions] + [f"{r}.contact" for r in regions]),
        "observation.environment_state": vector(pose_names("object")),
    }
    for cam in cameras:
        features[IMAGE_PREFIX + cam.name] = {"dtype": "video", "shape": [cam.height, cam.width, 3],
                                             "names": ["height", "width", "channels"]}
    features["action"] = vector(joints + pose_names("base"))
    features["provenance.human.keypoints"] = vector([f"kp{i}.{a}" for i in range(KEYPOINTS) for a in "xyz"])
    features["provenance.human.wrist"] = vector(pose_names("wrist"))
    features["provenance.human.object_pose"] = vector(pose_names("object"))
    if human_touch:
        features["provenance.human.touch"] = vector(HUMAN_REGIONS, "bool")
    return {**features, **DEFAULT_FEATURES}


def video_keys(features: dict[str, dict]) -> list[str]:
    return [k for k, f in features.items() if f["dtype"] == "video"]


def _shown(value) -> str:
    return f"{list(value)[:4]} ..." if isinstance(value, (list, tuple)) and len(value) > 4 else str(value)


def difference(have: dict[str, dict], want: dict[str, dict]) -> str | None:
    """The first way ``want`` differs from ``have`` (keys, dtypes, shapes, names; a video's encoding info is not
    compared), as a phrase; None when they match."""
    missing = [k for k in have if k not in want]
    extra = [k for k in want if k not in have]
    if missing or extra:
        parts = ([f"lacks {', '.join(missing)}"] if missing else []) + ([f"adds {', '.join(extra)}"] if extra else [])
        return " and ".join(parts)
    for key, f in have.items():
        g = want[key]
        for field in ("dtype", "shape", "names"):
            a, b = f.get(field), g.get(field)
            if (list(a) if isinstance(a, (list, tuple)) else a) != (list(b) if isinstance(b, (list, tuple)) else b):
                return f"{key}.{field} is {_shown(b)} (the dataset's: {_shown(a)})"
    return None
