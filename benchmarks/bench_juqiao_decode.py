"""Juqiao decode throughput on one core: `JuqiaoParser` vs a naive byte-at-a-time scan, side by side.

The stream is 20,000 emulated right-glove samples with the sync pattern and extra 0xAA bytes in every
sample's pressure data (``aa_in_data``) and a garbage burst before every 500th sample. It is fed in
284-byte chunks (one sample per serial read, as at 100 Hz), 4096-byte chunks (a busy port) and whole.
Each case is repeated; frames/s are reported at the median and at the 95th-percentile (slowest 5 %)
repeat time. For scale, a naive scan (find a sync byte by byte, jump a packet, pair halves, no cadence
lock, same `TaxelFrame`s) runs on the first 2,000 samples; its ``frames`` shows what it loses.

    python benchmarks/bench_juqiao_decode.py [--samples 20000] [--repeats 15]

Writes ``benchmarks/results/juqiao_decode.json``.
"""

from __future__ import annotations

import argparse
import json
import math
import platform
import statistics
import sys
import time
from pathlib import Path

import numpy as np

from t2r_toolkit.sensors.juqiao import SYNC, JuqiaoEmulator, JuqiaoParser, encode_sample
from t2r_toolkit.types import TaxelFrame

GOAL_FPS = 20_000
RESULTS = Path(__file__).resolve().parent / "results" / "juqiao_decode.json"


def make_stream(samples: int, seed: int = 0) -> tuple[bytes, int]:
    """(stream, garbage bytes in it)."""
    emu = JuqiaoEmulator(seed=seed, aa_in_data=True)
    rng = np.random.default_rng(seed)
    parts, garbage = [], 0
    for k in range(samples):
        if k and k % 500 == 0:
            junk = rng.integers(0, 256, int(rng.integers(1, 41)), dtype=np.uint8).tobytes()
            parts.append(junk)
            garbage += len(junk)
        parts.append(encode_sample(*emu.sample(k)))
    return b"".join(parts), garbage


def naive_decode(stream: bytes) -> int:
    """A byte-at-a-time scan for ``AA 55 03 99`` pairing halves, without cadence lock (for scale only)."""
    i, n, frames, first = 0, len(stream), 0, None
    while i + 6 <= n:
        if stream[i] == 0xAA and stream[i + 1] == 0x55 and stream[i + 2] == 0x03 and stream[i + 3] == 0x99:
            order = stream[i + 4]
            length = 134 if order == 1 else 150
            if i + length > n:
                break
            if order == 1:
                first = stream[i + 6:i + 134]
            elif first is not None:
                TaxelFrame(math.nan, math.nan, np.frombuffer(first + stream[i + 6:i + 134], np.uint8),
                           imu_wxyz=np.frombuffer(stream, "<f4", 4, i + 134).astype(float))
                frames += 1
                first = None
            i += length
        else:
            i += 1
    return frames


def run_case(stream: bytes, chunk: int | None, repeats: int) -> tuple[list[float], int]:
    times, frames = [], 0
    for _ in range(repeats):
        parser = JuqiaoParser()
        step = chunk or len(stream)
        started = time.perf_counter()
        frames = sum(len(parser.feed(stream[i:i + step])) for i in range(0, len(stream), step))
        times.append(time.perf_counter() - started)
    return times, frames


def summarise(times: list[float], frames: int) -> dict:
    median = statistics.median(times)
    p95 = float(np.percentile(times, 95))
    return {"frames": frames, "median_s": median, "p95_s": p95, "median_fps": frames / median,
            "p95_fps": frames / p95, "us_per_frame_median": 1e6 * median / frames}


def cpu_name() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def main(argv: list[str] | None = None) -> dict:
    args = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    args.add_argument("--samples", type=int, default=20_000)
    args.add_argument("--repeats", type=int, default=15)
    opts = args.parse_args(argv)
    stream, garbage = make_stream(opts.samples)
    cases = {}
    for name, chunk in (("chunk_284", 284), ("chunk_4096", 4096), ("whole", None)):
        times, frames = run_case(stream, chunk, opts.repeats)
        assert frames == opts.samples, (name, frames)
        cases[name] = summarise(times, frames)
    small = stream[:284 * 2000]
    times = []
    for _ in range(max(3, opts.repeats // 3)):
        started = time.perf_counter()
        frames = naive_decode(small)
        times.append(time.perf_counter() - started)
    cases["naive_byte_scan"] = summarise(times, frames)
    result = {
        "benchmark": "juqiao_decode", "samples": opts.samples, "bytes": len(stream), "garbage_bytes": garbage,
        "sync_patterns_in_pressure_data": stream.count(SYNC) - 2 * opts.samples, "repeats": opts.repeats,
        "goal_fps": GOAL_FPS,
        "meets_goal": min(cases[k]["p95_fps"] for k in ("chunk_284", "chunk_4096", "whole")) >= GOAL_FPS,
        "python": sys.version.split()[0], "numpy": np.__version__, "cpu": cpu_name(), "cases": cases,
    }
    RESULTS.parent.mkdir(parents=True, exist_ok=True)
    RESULTS.write_text(json.dumps(result, indent=2) + "\n")
    print(f"Juqiao decode, {opts.samples} samples ({len(stream)} bytes, {garbage} garbage), one core, {result['cpu']}")
    print(f"{'case':<16} {'frames':>13} {'median fps':>12} {'p95 fps':>12} {'us/frame':>9}")
    for name, c in cases.items():
        sent = 2000 if name == "naive_byte_scan" else opts.samples
        print(f"{name:<16} {c['frames']:>6}/{sent:<6} {c['median_fps']:>12,.0f} {c['p95_fps']:>12,.0f} "
              f"{c['us_per_frame_median']:>9.2f}")
    print(f"goal {GOAL_FPS:,} frames/s: {'met' if result['meets_goal'] else 'NOT met'}; wrote {RESULTS}")
    return result


if __name__ == "__main__":
    main()
