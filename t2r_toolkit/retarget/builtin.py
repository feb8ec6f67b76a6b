"""The built-in retargeters, registered through the same hook as a plugin's."""

from __future__ import annotations

from t2r_toolkit.hookspecs import hookimpl


def _build_teacher(spec, *, argument=None, geometry=None):
    from t2r_toolkit.teacher.retargeter import TeacherRetargeter

    return TeacherRetargeter.load(spec, argument)


def _build_student(spec, *, argument=None, geometry=None):
    from t2r_toolkit.distill.retargeter import build_student

    return build_student(spec, argument=argument, geometry=geometry)


@hookimpl
def t2r_retargeters(register):
    # imported when the retargeters are asked for: registering the plugin (every command, --help) stays cheap
    from t2r_toolkit.retarget.contract import Needs, RetargeterType
    from t2r_toolkit.retarget.kinematic import build_contact, build_kinematic

    register("kinematic", RetargeterType(build_kinematic, Needs(), "the kinematic reference of the hand motion alone"))
    register("kinematic:contact", RetargeterType(
        build_contact, Needs(object_pose=True, object_geometry=True),
        "object-aware: fingertips the human holds on the object are put on it"))
    register("teacher", RetargeterType(
        _build_teacher, Needs(object_pose=True, object_geometry=True, human_touch=True, future=True),
        "a `t2r teach` run (RUN or RUN/model_<it>.pt) on its demonstrations' reference; offline, free dynamics",
        argument="RUN"))
    register("student", RetargeterType(
        _build_student, Needs(object_pose=True, object_geometry=True, human_touch=True),
        "the distilled real-time retargeter: `student` (shipped for the hand) or student:RUN (a `t2r distill` run)",
        argument="RUN", argument_optional=True))
