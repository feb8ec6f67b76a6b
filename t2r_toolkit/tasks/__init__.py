"""Manipulation tasks: scene builders, objects, completion metrics and success criteria (see ``docs/tasks.md``).

A task is a `Task` (config + scene builder + named metric) registered by name through the ``t2r_tasks`` hook;
`Task.build` adds it to a scene and returns a `TaskInstance`, whose `TaskInstance.tracker` scores a trial.
"""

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
