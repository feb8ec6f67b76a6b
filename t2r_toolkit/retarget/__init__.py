"""Retargeters: human hand motion -> robot joint targets, frame by frame (streaming) or over a whole demonstration.

- `contract`: what a retargeter declares (`Needs`), receives (`Observation`) and returns (`RobotTarget`,
  `RetargetResult`); `registry`: every stage obtains one by name (`build_retargeter`); `kinematic`: the mink IK of
  `t2r_toolkit.reference` behind the input guards and a low-pass (``kinematic``, ``kinematic:contact``);
  `offline`: a whole demonstration through any retargeter (`run_retargeter`); `remote`: one in its own process.

    retargeter = build_retargeter("kinematic:contact", spec, geometry=task_object_geometry(build))
    target = retargeter.push(Observation(t, hand=frame, object_pose=pose))
    result = run_retargeter(retargeter, prepare("grasp.mcap"))   # RetargetResult: (T, dof) q, (T, 6) q_base, ...
"""

DEFAULT = "kinematic:contact"
"""The retargeter `t2r collect`, `t2r eval`, `t2r replay` and `t2r export` use unless told otherwise: the best measured
one that ships (object-aware: on the README's synthetic pick, F1 against the human's touch 62 % vs 19 % for
``kinematic``, the hand motion alone). A distilled student that beats it on held-out demonstrations replaces it."""


def default_for(spec) -> str:
    """The default retargeter of ``spec``: its shipped student where one ships and its measurement says it beats
    `DEFAULT` on held-out demonstrations (``t2r_toolkit/distill/shipped/<hand>.json``, ``"default": true``), else
    `DEFAULT`."""
    import json
    from importlib import resources

    side = resources.files("t2r_toolkit.distill") / "shipped" / f"{spec.name}.json"
    if side.is_file() and json.loads(side.read_text()).get("default") is True:
        return "student"
    return DEFAULT
