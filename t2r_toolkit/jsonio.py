"""JSON out of the toolkit: plain values only, and never a bare ``NaN`` or ``Infinity`` (they are not JSON).

Every JSON the toolkit writes (``metrics.json``, run manifests, ``--json`` output) goes through `dumps`, so a
metric that could not be computed reads as ``null`` in any JSON parser instead of breaking it:

    dumps({"f1_pct": float("nan"), "q": np.zeros(2)})   # '{"f1_pct": null, "q": [0.0, 0.0]}'
"""

from __future__ import annotations

import json
import math
from pathlib import Path, PurePath
from typing import Any


def plain(value: Any) -> Any:
    """``value`` as JSON values: NaN and +-inf become None, numpy scalars and arrays Python numbers and lists,
    tuples lists, paths strings, mapping keys strings."""
    if isinstance(value, dict):
        return {str(k): plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [plain(v) for v in value]
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, (str, int, bool)) or value is None:
        return value
    if isinstance(value, PurePath):
        return str(value)
    if hasattr(value, "tolist"):  # numpy scalars and arrays, without importing numpy here
        return plain(value.tolist())
    raise TypeError(f"{type(value).__name__} is not JSON: {value!r:.80}")


def dumps(value: Any, *, indent: int | None = None) -> str:
    """`json.dumps` of `plain` ``value``; raises rather than writing a non-standard NaN."""
    return json.dumps(plain(value), indent=indent, allow_nan=False)


def write_json(path: str | Path, value: Any, *, indent: int | None = 2) -> Path:
    """Write ``value`` as JSON (with a final newline) to ``path`` atomically (a reader sees the old file or the
    new one, never half of one: written beside it, then renamed); returns the path."""
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(dumps(value, indent=indent) + "\n")
    tmp.replace(path)
    return path
