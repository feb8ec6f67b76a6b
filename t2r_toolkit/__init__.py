"""t2r-toolkit: human demonstrations -> robot-hand demonstrations with the contacts a robot really makes."""

from t2r_toolkit.hookspecs import hookimpl

__version__ = "0.1.0"
__all__ = ["__version__", "hookimpl"]
