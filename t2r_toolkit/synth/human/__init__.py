"""The simulated human demonstrator: a MuJoCo hand wearing the gloves (hand motion, Juqiao taxels).

- `hand`: the hand model (`HumanHandParams`, `attach_human_hand`, `HumanHand`, the operator frame);
- `glove`: where each Juqiao slot sits on the hand (``juqiao_glove.toml``);
- `taxels`: contact forces -> per-taxel force -> uint8 glove frames (`GloveReader`, `to_counts`);
- `grasps`: named postures and grasp styles for scripted demonstrations (`GRASPS`, `GraspCloser`).
"""

from t2r_toolkit.synth.human.glove import FINGERS, Glove, GloveSide, TaxelPlace, load_glove
from t2r_toolkit.synth.human.grasps import GRASPS, GraspCloser, GraspStyle, grasp, posture
from t2r_toolkit.synth.human.hand import (
    JOINT_NAMES,
    KEYPOINT_SITES,
    HumanHand,
    attach_human_hand,
    build_human_hand,
    human_hand_mjspec,
    human_operator_frame,
    keypoints_operator,
    operator_frame_from_keypoints,
)
from t2r_toolkit.synth.human.params import HumanHandParams
from t2r_toolkit.synth.human.taxels import PARTS, GloveNoise, GloveReader, to_counts

__all__ = [
    "FINGERS",
    "GRASPS",
    "JOINT_NAMES",
    "KEYPOINT_SITES",
    "PARTS",
    "Glove",
    "GloveNoise",
    "GloveReader",
    "GloveSide",
    "GraspCloser",
    "GraspStyle",
    "HumanHand",
    "HumanHandParams",
    "TaxelPlace",
    "attach_human_hand",
    "build_human_hand",
    "grasp",
    "human_hand_mjspec",
    "human_operator_frame",
    "keypoints_operator",
    "load_glove",
    "operator_frame_from_keypoints",
    "posture",
    "to_counts",
]
