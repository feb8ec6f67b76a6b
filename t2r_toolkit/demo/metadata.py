"""The demonstration's metadata as a typed model: what later stages read from a recording.

The file keeps its metadata as JSON values by key (``docs/file-format.md``); `DemoMetadata.of(demo)` reads the keys
the toolkit itself uses, checks their types, and keeps every other key in ``extra``.

    meta = DemoMetadata.of(demo)
    meta.task, meta.object, meta.seed            # "pick", "cube", 3
    meta.require("task", "seed")                 # DemoError naming the file and the missing keys
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields
from typing import Any

from t2r_toolkit.demo.format import DemoError
from t2r_toolkit.demo.model import Demo


@dataclass(frozen=True)
class DemoMetadata:
    """The known metadata keys of a demonstration (None: absent)."""

    source: str
    """The file (or ``demo``), for error messages."""
    task: str | None = None
    """The registered task whose scene the demonstration was recorded in."""
    object: str | None = None
    """The task's object (None: the task's first)."""
    seed: int | None = None
    """The scene seed (object placement, randomisation) that rebuilds the task scene."""
    randomize: bool = True
    """Whether the scene was randomised from ``seed``."""
    hand: str | None = None
    """The robot hand the demonstration was collected for (the live view's), when one was."""
    layout: str | None = None
    """The tactile layout of the glove: a registered name, an attachment or a file."""
    tactile_thresholds: dict | None = None
    """Recording-specific binarisation thresholds of the glove (``docs/tactile-layouts.md``)."""
    extra: dict[str, Any] = field(default_factory=dict)
    """Every other key, as recorded."""

    @classmethod
    def of(cls, demo: Demo) -> DemoMetadata:
        source = str(demo.path or "demo")
        meta, known = dict(demo.metadata), {f.name for f in fields(cls)} - {"source", "extra"}
        values: dict[str, Any] = {}
        for key in known:
            if key not in meta or meta[key] is None:
                continue
            value = meta[key]
            try:
                if key == "seed":
                    if isinstance(value, bool) or int(value) != value:
                        raise ValueError
                    value = int(value)
                elif key == "randomize":
                    if not isinstance(value, bool):
                        raise ValueError
                elif key == "tactile_thresholds":
                    if not isinstance(value, dict):
                        raise ValueError
                else:
                    value = str(value)
            except (TypeError, ValueError):
                expected = {"seed": "an integer", "randomize": "true or false", "tactile_thresholds": "a table"}
                raise DemoError(f"{source}: metadata {key} = {value!r}: expected {expected.get(key, 'a string')}"
                                ) from None
            values[key] = value
        return cls(source=source, **values, extra={k: v for k, v in meta.items() if k not in known})

    def require(self, *keys: str, purpose: str = "the task scene cannot be rebuilt") -> None:
        missing = [k for k in keys if getattr(self, k) is None]
        if missing:
            raise DemoError(f"{self.source}: metadata lacks {', '.join(missing)}: {purpose}")
