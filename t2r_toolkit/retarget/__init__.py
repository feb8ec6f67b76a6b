"""Retargeters: human hand motion -> robot joint targets, frame by frame (streaming) or over a whole demonstration.

    retargeter = KinematicRetargeter("leap")              # or get_plugins()["retargeters"].get("kinematic")
    target = retargeter.push(hand_frame)                  # RobotTarget: q, base_pose, timing, status
    result = retarget_demo(read_demo("grasp.mcap"), "leap")   # RetargetResult: (T, dof) q, (T, 7) base poses, ...

The kinematic retargeter is the mink IK of `t2r_toolkit.reference` behind the input guards of
`t2r_toolkit.reference.guards` and a first-order low-pass on its targets (keypoints and wrist pose, so the output
stays inside the limits and collision-free). A learned student implements the same `Retargeter` protocol.
"""
