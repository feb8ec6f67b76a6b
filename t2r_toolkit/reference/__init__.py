"""The kinematic reference (paper §III-A): mink IK from human keypoints to any registered hand.

options (`RetargetOptions`), ik (`KinematicReference`), limits (mink tasks and limits), collision (groups,
pair distances), surface (contact-target geometry), guards (input checks on keypoint frames).
"""
