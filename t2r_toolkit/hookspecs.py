"""The plugin contract: every hook a t2r plugin may implement.

A plugin is a module (or object) with functions decorated by `t2r_toolkit.hookimpl`,
announced to the toolkit through an entry point in the group ``t2r``::

    [project.entry-points.t2r]
    allegro = "t2r_allegro"

Each registration hook receives a ``register`` callback. Declarative kinds (hands,
tactile layouts) register the path of their TOML file; code kinds register a name
and the object that implements it. The built-in hands, drivers and tasks register
through exactly these hooks.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import pluggy

PROJECT = "t2r"

hookspec = pluggy.HookspecMarker(PROJECT)
hookimpl = pluggy.HookimplMarker(PROJECT)


@hookspec
def t2r_hands(register: Callable[..., None]) -> None:
    """Register robot hands: ``register(path_to_hand_toml)`` once per hand and side."""


@hookspec
def t2r_tactile_layouts(register: Callable[..., None]) -> None:
    """Register tactile layouts (glove taxels -> semantic regions): ``register(path_to_layout_toml)``."""


@hookspec
def t2r_sensor_drivers(register: Callable[..., None]) -> None:
    """Register sensor drivers: ``register(scheme, factory)``; ``factory(uri, **options)`` opens ``scheme:...`` URIs."""


@hookspec
def t2r_tasks(register: Callable[..., None]) -> None:
    """Register manipulation tasks: ``register(name, task)``."""


@hookspec
def t2r_retargeters(register: Callable[..., None]) -> None:
    """Register retargeters (human motion -> robot targets): ``register(name, RetargeterType(build, needs, summary))``
    (`t2r_toolkit.retarget.contract`); the name is what ``--retargeter`` takes everywhere."""


@hookspec
def t2r_robots(register: Callable[..., None]) -> None:
    """Register real robots: ``register(scheme, factory)``; ``factory(target, hand_spec, **options)`` drives a hand
    over ``scheme:...`` URIs (`t2r_toolkit.robot.base.Robot`)."""


@hookspec
def t2r_frame_processors(register: Callable[..., None]) -> None:
    """Register frame processors (a real camera frame -> a robot-ready frame: segment the human hand, inpaint,
    composite the rendered robot): ``register(name, factory)``; ``factory(**options)`` returns a
    `t2r_toolkit.export.processing.FrameProcessor` (a ``"module:Class"`` string is imported when first used). The
    name is what ``t2r export lerobot --processor`` takes."""


@hookspec
def t2r_commands(app: Any) -> None:
    """Add CLI commands to the Typer app ``t2r`` (``app.command()(fn)`` or ``app.add_typer(sub, name=...)``)."""
