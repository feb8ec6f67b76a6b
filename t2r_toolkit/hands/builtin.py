"""The built-in reference hand, registered through the same hook as any hand plugin."""

from __future__ import annotations

from importlib.resources import files

from t2r_toolkit.hookspecs import hookimpl


@hookimpl
def t2r_hands(register):
    register(files("t2r_toolkit.hands") / "leap" / "leap_right.toml")
