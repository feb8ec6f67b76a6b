"""The demonstration: one MCAP file of timestamped streams.

- `format`: the encoding and `DemoWriter`; `reader`: `read_demo` (files cut short or with a damaged chunk, `scan`);
  `model`: `Demo` and `Stream` in memory, resampling; `metadata`: `DemoMetadata`, the typed keys;
  `prepare`: `PreparedDemo`, a demonstration on the control clock for the later stages.

    with DemoWriter("grasp.mcap", metadata={"task": "pick", "object": "mug"}) as out:
        out.write_frame(hand_frame)
    demo = read_demo("grasp.mcap")
"""

from t2r_toolkit.demo.format import ENCODING, TOPICS, DemoError, DemoWriter, StreamSpec
from t2r_toolkit.demo.model import Demo, Stream, best_clock
from t2r_toolkit.demo.reader import read_demo

__all__ = ["ENCODING", "TOPICS", "Demo", "DemoError", "DemoWriter", "Stream", "StreamSpec", "best_clock", "read_demo"]
