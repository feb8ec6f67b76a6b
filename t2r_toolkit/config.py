"""Declarative config files (hands, tactile layouts, ...): read TOML, validate with pydantic, report by field.

Every problem becomes a `ConfigError` printed as ``FILE: FIELD: message``; an unknown key lists the keys that
are valid at that place, so a typo is fixed without opening the docs.
"""

from __future__ import annotations

import tomllib
import typing
from pathlib import Path
from typing import TypeVar

from pydantic import BaseModel, ConfigDict, ValidationError

from t2r_toolkit.errors import ConfigError, ConfigErrors

M = TypeVar("M", bound=BaseModel)


class StrictModel(BaseModel):
    """Base of every config model: unknown keys are refused, instances are immutable."""

    model_config = ConfigDict(extra="forbid", frozen=True)


def unique(values: list, what: str) -> list:
    """``values`` unchanged, or a ValueError naming the first one listed twice (``what``: "joint", "motor id")."""
    seen = set()
    for value in values:
        if value in seen:
            raise ValueError(f"{what} {value!r} is listed twice")
        seen.add(value)
    return values


def read_toml(path: Path | str, what: str) -> dict:
    """The parsed TOML table of ``path``; ``what`` names the kind of file in errors ("hand file")."""
    path = Path(str(path))
    try:
        return tomllib.loads(path.read_bytes().decode("utf-8"))
    except FileNotFoundError:
        raise ConfigError(str(path), "", f"no such {what}") from None
    except IsADirectoryError:
        raise ConfigError(str(path), "", f"is a folder, not a {what}") from None
    except PermissionError:
        raise ConfigError(str(path), "", f"cannot read the {what}: permission denied") from None
    except UnicodeDecodeError as exc:
        raise ConfigError(path.name, "", f"not a text (UTF-8) {what}: byte {exc.start} is "
                          f"0x{exc.object[exc.start]:02x}") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(path.name, "", f"not valid TOML: {exc}") from None
    except RecursionError:
        raise ConfigError(path.name, "", "not valid TOML: arrays or tables nested too deeply") from None


def validate(model: type[M], raw: dict, path: Path | str) -> M:
    """``model.model_validate(raw)`` with every error turned into a field-path `ConfigError`."""
    try:
        return model.model_validate(raw)
    except ValidationError as exc:
        raise_all([ConfigError(Path(str(path)).name, field_path(err["loc"]), error_message(err, model))
                   for err in exc.errors()])
    raise AssertionError("unreachable")


def raise_all(errors: list[ConfigError]) -> None:
    """Raise one `ConfigError`, or `ConfigErrors` when there are several; nothing when the list is empty."""
    if errors:
        raise (errors[0] if len(errors) == 1 else ConfigErrors(errors)) from None


def field_path(loc: tuple) -> str:
    """pydantic's error location as a readable path: ``tactile_regions.index_tip.geoms[0]``."""
    out = ""
    for part in loc:
        out += f"[{part}]" if isinstance(part, int) else (f".{part}" if out else str(part))
    return out


def error_message(err: dict, root: type[BaseModel]) -> str:
    if err["type"] == "extra_forbidden":
        parent = model_at(root, err["loc"][:-1])
        return f"unknown key; expected one of: {', '.join(parent.model_fields)}" if parent else "unknown key"
    if err["type"] == "missing":
        return "required field is missing"
    return err["msg"].removeprefix("Value error, ")


def model_at(root: type[BaseModel], loc: tuple) -> type[BaseModel] | None:
    """The model class that a location inside ``root`` points into (dict keys and list indices pass through)."""
    model: type[BaseModel] | None = root
    for part in loc:
        if model is None:
            return None
        field = model.model_fields.get(part) if isinstance(part, str) else None
        if field is not None:
            model = _inner_model(field.annotation)
    return model


def _inner_model(annotation) -> type[BaseModel] | None:
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return annotation
    for arg in typing.get_args(annotation):
        found = _inner_model(arg)
        if found is not None:
            return found
    return None
