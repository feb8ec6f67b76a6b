"""Retargeters by name: the one way every stage (eval, collect, teach, retarget, export, replay) obtains one.

A name is ``NAME`` or ``NAME:ARGUMENT``: an exact registered name first (``kinematic:contact``), else the registered
``NAME`` whose type takes an argument (``teacher:runs/pick_cube``, ``teacher:runs/pick_cube/model_200.pt``).

    kind, argument = retargeter_type("kinematic:contact")
    retargeter = build_retargeter("kinematic:contact", spec, geometry=ObjectGeometry.from_spec("cube", mjspec))
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from t2r_toolkit.errors import T2RError, UnknownNameError
from t2r_toolkit.hands.spec import HandSpec
from t2r_toolkit.retarget.contract import Needs, OfflineRetargeter, Retargeter, RetargeterType

if TYPE_CHECKING:
    from t2r_toolkit.sim.objects import ObjectGeometry


class RetargeterError(T2RError):
    """A retargeter name that does not resolve, or a retargeter that cannot run where it was asked to."""


def _registry():
    from t2r_toolkit.plugins import get_plugins

    return get_plugins()["retargeters"]


def retargeter_names(*, causal: bool = False) -> list[str]:
    """Every spelling users can pass: plain names, and ``NAME:ARG`` for the ones that take an argument;
    ``causal``: only those that run live (no ``Needs.future``)."""
    out = []
    for entry in _registry():
        kind = entry.value
        if not isinstance(kind, RetargeterType):
            continue
        if causal and kind.needs.future:
            continue
        if kind.argument_optional or not kind.argument:
            out.append(entry.name)
        if kind.argument:
            out.append(f"{entry.name}:{kind.argument}")
    return out


def retargeter_type(name: str) -> tuple[RetargeterType, str | None]:
    """The registered type of ``name`` and its argument (None when it takes none)."""
    registry = _registry()
    base, argument = (name, None) if name in registry else (name.partition(":")[0], name.partition(":")[2] or None)
    if base not in registry:
        raise UnknownNameError("retargeter", name, retargeter_names())
    entry = registry.entry(base)
    kind = entry.value
    if not isinstance(kind, RetargeterType):
        raise RetargeterError(f"retargeter {base!r} (plugin {entry.plugin!r}) is registered as a "
                              f"{type(kind).__name__}: register a t2r_toolkit.retarget.contract.RetargeterType")
    if kind.argument and argument is None and not kind.argument_optional:
        raise RetargeterError(f"retargeter {base!r} takes an argument: {base}:{kind.argument}")
    if not kind.argument and argument is not None:
        raise RetargeterError(f"retargeter {base!r} takes no argument, got {name!r}; known: "
                              f"{', '.join(retargeter_names())}")
    return kind, argument


def retargeter_needs(name: str) -> Needs:
    kind, argument = retargeter_type(name)
    return kind.needs_of(argument)


def build_retargeter(name: str, spec: HandSpec, *, geometry: ObjectGeometry | None = None,
                     live: bool = False) -> Retargeter | OfflineRetargeter:
    """Build the retargeter ``name`` for ``spec``; ``geometry`` is passed when its `Needs` ask for it (an error when
    they do and it is None). ``live``: it must be causal (refuses ``Needs.future``)."""
    kind, argument = retargeter_type(name)
    needs = kind.needs_of(argument)
    if live and needs.future:
        raise RetargeterError(f"retargeter {name!r} needs the whole demonstration (offline only); live collection "
                              f"needs a causal one: {', '.join(retargeter_names(causal=True))}")
    if needs.object_geometry and geometry is None:
        raise RetargeterError(f"retargeter {name!r} needs the object's geometry: give the task (its object)")
    retargeter = kind.build(spec, argument=argument, geometry=geometry if needs.object_geometry else None)
    if getattr(retargeter, "needs", None) != needs:
        raise RetargeterError(f"retargeter {name!r} built an object whose needs ({getattr(retargeter, 'needs', None)}) "
                              f"differ from its registered needs ({needs})")
    return retargeter
