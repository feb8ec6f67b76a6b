"""Foxglove's well-known schemas in MCAP: messages built with the ``foxglove-sdk`` package, read back with protobuf.

    messages = require_messages()                      # foxglove.messages, or a FoxgloveError naming the pip
    msg = messages.CompressedImage(timestamp=stamp(t), frame_id="camera", data=jpeg, format="jpeg")
    name, encoding, data = schema_of(messages.CompressedImage)          # "foxglove.CompressedImage", "protobuf"
    decoded = decoder(name, data)(msg.encode())        # a protobuf message: decoded.format == "jpeg"

Foxglove (the app) shows a channel whose schema is one of its well-known ones (``foxglove.CompressedImage``,
``foxglove.FrameTransforms``, ``foxglove.SceneUpdate``, ...) in its image and 3D panels; the SDK's message classes
encode them as protobuf and carry their schemas (a ``FileDescriptorSet``), so nothing here is hand-written. Reading
needs only ``protobuf``: `decoder` builds the message class from the schema stored in the file.
"""

from __future__ import annotations

import functools
import math
from typing import Any

from t2r_toolkit.errors import T2RError

ENCODING = "protobuf"
"""MCAP message and schema encoding of the Foxglove schemas."""
INSTALL = "pip install 't2r-toolkit[foxglove]'"


class FoxgloveError(T2RError):
    """No ``foxglove-sdk`` (or ``protobuf``) to write or read Foxglove's schemas."""


def require_messages() -> Any:
    """The ``foxglove.messages`` module of the ``foxglove-sdk`` package."""
    try:
        from foxglove import messages
    except ImportError:
        raise FoxgloveError(f"Foxglove's schemas need the foxglove-sdk package: {INSTALL}") from None
    return messages


def stamp(t_s: float) -> Any:
    """A ``foxglove.messages.Timestamp`` of ``t_s`` [s] since the epoch (whole nanoseconds; NaN or < 0: 0)."""
    messages = require_messages()
    ns = round(t_s * 1e9) if math.isfinite(t_s) and t_s > 0 else 0
    return messages.Timestamp(sec=ns // 1_000_000_000, nsec=ns % 1_000_000_000)


def schema_of(message_class: Any) -> tuple[str, str, bytes]:
    """(name, encoding, data) of a ``foxglove.messages`` class's schema, as an MCAP schema record holds it."""
    schema = message_class.get_schema()
    return schema.name, schema.encoding, bytes(schema.data)


@functools.lru_cache(maxsize=32)
def decoder(schema_name: str, schema_data: bytes):
    """``decode(payload) -> protobuf message`` for a protobuf schema record (a ``FileDescriptorSet``)."""
    try:
        from google.protobuf import descriptor_pb2, descriptor_pool, message_factory
    except ImportError:
        raise FoxgloveError(f"reading Foxglove's schemas needs protobuf: {INSTALL}") from None
    files = descriptor_pb2.FileDescriptorSet.FromString(schema_data)
    pool = descriptor_pool.DescriptorPool()
    for proto in files.file:
        pool.Add(proto)
    try:
        cls = message_factory.GetMessageClass(pool.FindMessageTypeByName(schema_name))
    except KeyError:
        raise FoxgloveError(f"schema {schema_name!r}: not among the messages its descriptors define") from None
    return cls.FromString
