"""Manipulation tasks: scene builders, objects, completion metrics and success criteria (see ``docs/tasks.md``).

A task is a `Task` (config + scene builder + named metric) registered by name through the ``t2r_tasks`` hook;
`Task.build` adds it to a scene and returns a `TaskInstance`, whose `TaskInstance.tracker` scores a trial.
"""

from typing import TYPE_CHECKING

from t2r_toolkit.lazy import lazy_exports

if TYPE_CHECKING:
    from t2r_toolkit.tasks.base import (
        TASK_PREFIX,
        Goal,
        ObjectParams,
        SafetyLimits,
        TableParams,
        Task,
        TaskConfig,
        TaskInstance,
        get_task,
    )
    from t2r_toolkit.tasks.tracker import TaskStatus, TaskTracker

# the scenes (MuJoCo, trimesh) load on first use: registering the built-in tasks (`t2r_toolkit.tasks.builtin`)
# must not build them for `t2r hands list`
__getattr__, __dir__ = lazy_exports(__name__, {
    "base": ("TASK_PREFIX", "Goal", "ObjectParams", "SafetyLimits", "TableParams", "Task", "TaskConfig",
             "TaskInstance", "get_task"),
    "tracker": ("TaskStatus", "TaskTracker"),
})

__all__ = [
    "TASK_PREFIX",
    "Goal",
    "ObjectParams",
    "SafetyLimits",
    "TableParams",
    "Task",
    "TaskConfig",
    "TaskInstance",
    "TaskStatus",
    "TaskTracker",
    "get_task",
]
