"""t2r-allegro: the Allegro Hand (right, 16 DoF) as a t2r-toolkit hand plugin.

A hand plugin is declarative: a hand file (``allegro_right.toml``) and the model it names
(``allegro_right.urdf``), registered through the ``t2r_hands`` hook. The package announces
this module in the ``t2r`` entry-point group, so after ``pip install`` the hand shows up in
``t2r hands list`` as ``allegro_right`` (alias ``allegro``).
"""

from __future__ import annotations

from importlib.resources import files

from t2r_toolkit import hookimpl

__version__ = "0.1.0"


@hookimpl
def t2r_hands(register):
    register(files(__package__) / "allegro_right.toml")
