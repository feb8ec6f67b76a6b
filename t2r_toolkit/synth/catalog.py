"""The scripted demonstrations by task name: one `Script` per built-in task (pick, rotate, wipe, drawer)."""

from __future__ import annotations

from t2r_toolkit.errors import UnknownNameError
from t2r_toolkit.synth.scripts import Script


def scripts() -> dict[str, type[Script]]:
    """The built-in scripts by task name."""
    from t2r_toolkit.synth.drawer import DrawerScript
    from t2r_toolkit.synth.pick import PickScript
    from t2r_toolkit.synth.rotate import RotateScript
    from t2r_toolkit.synth.wipe import WipeScript

    return {s.task: s for s in (PickScript, RotateScript, WipeScript, DrawerScript)}


def get_script(task: str) -> type[Script]:
    """The script of a task; a task without one (a plugin's) lists those that have one."""
    found = scripts()
    if task not in found:
        raise UnknownNameError("scripted demonstration for task", task, list(found))
    return found[task]
