"""Recording overhead of the demonstration format, side by side with the bare mcap library.

A realistic 60 s demo: Juqiao taxels at 100 Hz (mostly unloaded, a few pressed regions, with IMU),
MANUS hand motion at 90 Hz (wrist + 21 keypoints + ergonomics), FoundationPose at 30 Hz.
Measured, each over several repeats (median and p95):
- per-frame cost of `DemoWriter.write_frame` (what a recorder thread pays per frame) [us];
- whole-file write and `read_demo` times [s] and file size, for zstd and uncompressed chunks;
- the same messages through the bare `mcap` Writer (library defaults, 1 MiB chunks) and read back
  with `make_reader().iter_messages()` + one `np.frombuffer` per message: the peer to beat;
- the spec case: 5,000 messages of 256 uint8 values.

    python benchmarks/bench_recording.py [--repeats 7] [--out benchmarks/results/recording.json]
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import tempfile
import time
from pathlib import Path

import numpy as np

from t2r_toolkit.demo.format import HEADER, DemoWriter
from t2r_toolkit.demo.reader import read_demo
from t2r_toolkit.types import HandMotionFrame, ObjectPoseFrame, TaxelFrame

SECONDS = 60.0
RATES = {"taxels": 100.0, "hand": 90.0, "pose": 30.0}


def make_frames(seconds: float = SECONDS, seed: int = 0) -> list:
    """The demo's frames in host-time order."""
    rng = np.random.default_rng(seed)
    t0 = 1.7e9
    frames = []
    for k in range(int(seconds * RATES["taxels"])):
        taxels = np.zeros(256, np.uint8)
        taxels[rng.choice(162, 30, replace=False)] = rng.integers(0, 4, 30)  # noise on the real sensors
        if (k // 150) % 2:  # a grasp every 3 s: 40 pressed taxels
            taxels[rng.choice(162, 40, replace=False)] = rng.integers(20, 200, 40)
        frames.append(TaxelFrame(t_device=k / 100.0, t_host=t0 + k / 100.0 + 0.002, taxels=taxels,
                                 imu_wxyz=np.array([1.0, 0.0, 0.0, 0.0])))
    for k in range(int(seconds * RATES["hand"])):
        frames.append(HandMotionFrame(t_device=math.nan, t_host=t0 + k / 90.0, wrist=np.r_[rng.normal(size=3), 1, 0, 0, 0],
                                      keypoints=rng.normal(size=(21, 3)) * 0.05, ergonomics=rng.normal(size=20) * 30))
    for k in range(int(seconds * RATES["pose"])):
        frames.append(ObjectPoseFrame(t_device=math.nan, t_host=t0 + k / 30.0 + 0.01,
                                      pose=np.r_[rng.normal(size=3), 1, 0, 0, 0]))
    frames.sort(key=lambda f: f.t_host)
    return frames


def stats(values: list[float]) -> dict[str, float]:
    a = np.asarray(values)
    return {"median": float(np.median(a)), "p95": float(np.percentile(a, 95)), "min": float(a.min()), "n": len(a)}


def bench_ours(frames: list, folder: Path, repeats: int, compression: str) -> dict:
    path = folder / f"ours-{compression}.mcap"
    write_s, read_s, per_frame_us = [], [], []
    for _ in range(repeats):
        t = time.perf_counter()
        with DemoWriter(path, compression=compression) as w:
            for f in frames:
                t_f = time.perf_counter_ns()
                w.write_frame(f)
                per_frame_us.append((time.perf_counter_ns() - t_f) / 1e3)
        write_s.append(time.perf_counter() - t)
        t = time.perf_counter()
        demo = read_demo(path)
        read_s.append(time.perf_counter() - t)
    messages = sum(len(s) for s in demo.streams.values())
    return {"messages": messages, "file_bytes": os.path.getsize(path), "write_s": stats(write_s),
            "read_s": stats(read_s), "write_frame_us": stats(per_frame_us),
            "write_msgs_per_s": messages / float(np.median(write_s)), "read_msgs_per_s": messages / float(np.median(read_s))}


def _messages(frames: list) -> list[tuple[str, bytes, int]]:
    out = []
    fields = {TaxelFrame: (("taxels", "/human/taxels"), ("imu_wxyz", "/human/imu")),
              HandMotionFrame: (("wrist", "/human/wrist"), ("keypoints", "/human/keypoints"), ("ergonomics", "/human/ergonomics")),
              ObjectPoseFrame: (("pose", "/object/pose"),)}
    for f in frames:
        for name, topic in fields[type(f)]:
            out.append((topic, HEADER.pack(f.t_device, f.t_host) + np.asarray(getattr(f, name)).tobytes(), int(f.t_host * 1e9)))
    return out


def bench_bare_mcap(frames: list, folder: Path, repeats: int) -> dict:
    from mcap.reader import make_reader
    from mcap.writer import Writer

    messages = _messages(frames)
    dtypes = {"/human/taxels": "|u1"}
    path = folder / "bare.mcap"
    write_s, read_s = [], []
    for _ in range(repeats):
        t = time.perf_counter()
        with open(path, "wb") as fh:
            w = Writer(fh)
            w.start()
            ids: dict[str, int] = {}
            for topic, payload, ns in messages:
                if topic not in ids:
                    ids[topic] = w.register_channel(topic, "t2r.array/v1", 0)
                w.add_message(ids[topic], log_time=ns, data=payload, publish_time=ns)
            w.finish()
        write_s.append(time.perf_counter() - t)
        t = time.perf_counter()
        with open(path, "rb") as fh:
            arrays: dict[str, list] = {}
            for _, channel, message in make_reader(fh).iter_messages():
                arrays.setdefault(channel.topic, []).append(
                    np.frombuffer(message.data, dtypes.get(channel.topic, "<f8"), offset=HEADER.size))
            {k: np.stack(v) for k, v in arrays.items()}
        read_s.append(time.perf_counter() - t)
    return {"messages": len(messages), "file_bytes": os.path.getsize(path), "write_s": stats(write_s),
            "read_s": stats(read_s), "write_msgs_per_s": len(messages) / float(np.median(write_s)),
            "read_msgs_per_s": len(messages) / float(np.median(read_s))}


def bench_spec(folder: Path, repeats: int) -> dict:
    taxels = np.random.default_rng(1).integers(0, 256, (5000, 256), dtype=np.uint8)
    path = folder / "spec.mcap"
    write_s, read_s = [], []
    for _ in range(repeats):
        t = time.perf_counter()
        with DemoWriter(path) as w:
            for i in range(5000):
                w.write("/human/taxels", taxels[i], math.nan, 1000.0 + i * 0.01)
        write_s.append(time.perf_counter() - t)
        t = time.perf_counter()
        read_demo(path)
        read_s.append(time.perf_counter() - t)
    return {"messages": 5000, "write_s": stats(write_s), "read_s": stats(read_s), "limits_s": {"write": 0.5, "read": 0.3}}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=7)
    parser.add_argument("--seconds", type=float, default=SECONDS)
    parser.add_argument("--out", type=Path, default=Path(__file__).parent / "results" / "recording.json")
    args = parser.parse_args()
    frames = make_frames(args.seconds)
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        result = {
            "benchmark": "recording",
            "demo": {"seconds": args.seconds, "rates_hz": RATES, "frames": len(frames)},
            "machine": {"python": platform.python_version(), "cpu": platform.processor() or platform.machine(),
                        "cores": os.cpu_count()},
            "repeats": args.repeats,
            "t2r_zstd": bench_ours(frames, folder, args.repeats, "zstd"),
            "t2r_uncompressed": bench_ours(frames, folder, args.repeats, "none"),
            "bare_mcap_library": bench_bare_mcap(frames, folder, args.repeats),
            "spec_5000x256": bench_spec(folder, args.repeats),
        }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=2) + "\n")
    for name in ("t2r_zstd", "t2r_uncompressed", "bare_mcap_library"):
        r = result[name]
        print(f"{name:18s} write {r['write_s']['median']:.3f} s (p95 {r['write_s']['p95']:.3f})  "
              f"read {r['read_s']['median']:.3f} s (p95 {r['read_s']['p95']:.3f})  {r['file_bytes'] / 1e6:.2f} MB")
    r = result["t2r_zstd"]["write_frame_us"]
    print(f"write_frame per frame: median {r['median']:.1f} us, p95 {r['p95']:.1f} us")
    s = result["spec_5000x256"]
    print(f"5,000 x 256: write {s['write_s']['median']:.3f} s, read {s['read_s']['median']:.3f} s -> {args.out}")


if __name__ == "__main__":
    main()
