"""The built-in frame processors, registered through the public hook (`t2r_toolkit.hookspecs.t2r_frame_processors`)."""

from __future__ import annotations

from t2r_toolkit.hookspecs import hookimpl

# name -> "module:Class"; imported only when a processor is built, so listing the plugins imports no OpenCV
PROCESSORS = {"classical": "t2r_toolkit.export.classical:ClassicalProcessor"}


@hookimpl
def t2r_frame_processors(register):
    for name, factory in PROCESSORS.items():
        register(name, factory)
