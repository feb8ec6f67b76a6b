"""The paper's four tasks, registered through the same hook as any task plugin."""

from __future__ import annotations

from t2r_toolkit.hookspecs import hookimpl


@hookimpl
def t2r_tasks(register):
    from t2r_toolkit.tasks.drawer import DrawerTask
    from t2r_toolkit.tasks.pick import PickTask
    from t2r_toolkit.tasks.rotate import RotateTask
    from t2r_toolkit.tasks.wipe import WipeTask

    for task in (PickTask(), RotateTask(), WipeTask(), DrawerTask()):
        register(task.name, task)
