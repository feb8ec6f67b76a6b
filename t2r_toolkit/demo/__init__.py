"""The demonstration: one MCAP file of timestamped streams (`format`), read into a `Demo`.

    with DemoWriter("grasp.mcap", metadata={"task": "pick", "object": "mug"}) as out:
        out.write_frame(hand_frame)
    demo = read_demo("grasp.mcap")
"""

from t2r_toolkit.demo.format import (
    ENCODING,
    TOPICS,
    Demo,
    DemoError,
    DemoWriter,
    Stream,
    StreamSpec,
    best_clock,
    read_demo,
)

__all__ = ["ENCODING", "TOPICS", "Demo", "DemoError", "DemoWriter", "Stream", "StreamSpec", "best_clock", "read_demo"]
