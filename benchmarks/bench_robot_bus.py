"""Dynamixel bus cycle time at 16 motors: one sync write of goals + one sync read of current/velocity/position.

The LEAP bus is emulated on a pseudo-terminal (`t2r robots emulate leap`, in its own process) and driven by the
toolkit's driver through dynamixel-sdk, side by side with the same emulator in the driver's process (sharing its
GIL). Per case: ``free`` runs cycles back to back (the most the bus path allows), ``controller`` runs the
`HandController` at its 100 Hz and reports its bus time and the achieved rate. For scale, the wire time of one
cycle on a real bus at 4 Mbaud is computed from the packet sizes (no return delay, no USB latency).

    python benchmarks/bench_robot_bus.py [--cycles 2000] [--seconds 5]

Writes ``benchmarks/results/robot_bus.json``. The emulator and the driver share the machine's cores: on a loaded
machine the tail (p95) is mostly the other processes.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from t2r_toolkit.plugins import get_plugins
from t2r_toolkit.robot.base import open_robot
from t2r_toolkit.robot.controller import HandController
from t2r_toolkit.robot.emulator import DynamixelBusEmulator

RESULTS = Path(__file__).resolve().parent / "results" / "robot_bus.json"
GOAL_HZ = 100.0
BAUD = 4_000_000


def stats_ms(seconds: list[float]) -> dict:
    ms = 1e3 * np.asarray(seconds)
    return {"median": float(np.median(ms)), "p95": float(np.percentile(ms, 95)), "max": float(ms.max()),
            "n": len(ms)}


def wire_ms(motors: int) -> float:
    """[ms] bytes of one cycle x 10 bits / baud: sync write (14 + 5 n), sync read (14 + n) + n status (11 + 10)."""
    total = (14 + 5 * motors) + (14 + motors) + motors * (11 + 10)
    return 1e3 * total * 10 / BAUD


def free_cycles(robot, cycles: int) -> list[float]:
    robot.open()
    try:
        q = robot.read().position
        out = []
        for k in range(cycles):
            t0 = time.perf_counter()
            robot.write(q)  # torque is off: the goals move nothing, the bus carries the same bytes
            robot.read()
            out.append(time.perf_counter() - t0)
        return out
    finally:
        robot.close()


def controller_run(robot, seconds: float) -> dict:
    bus: list[float] = []
    with HandController.for_robot(robot, on_cycle=lambda c: bus.append(c.bus_s)) as hand:
        q = hand.state.position.copy()
        t0 = time.monotonic()
        while time.monotonic() - t0 < seconds:
            hand.command(q + 0.1 * np.sin(2 * np.pi * 0.5 * (time.monotonic() - t0)))
            time.sleep(0.01)
        cycles, elapsed = hand.cycles, time.monotonic() - t0
    return {"bus_ms": stats_ms(bus), "rate_hz": cycles / elapsed, "goal_hz": GOAL_HZ}


def run_case(spec, port: str, args) -> dict:
    uri = f"dynamixel:{port}"
    free = stats_ms(free_cycles(open_robot(uri, spec), args.cycles))
    return {"free": {**free, "max_rate_hz": 1e3 / free["median"]},
            "controller": controller_run(open_robot(uri, spec), args.seconds)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cycles", type=int, default=2000)
    ap.add_argument("--seconds", type=float, default=5.0)
    args = ap.parse_args()
    spec = get_plugins().hands.get("leap")
    results: dict = {"machine": {"python": platform.python_version(), "processor": platform.processor(),
                                 "cpus": os.cpu_count(), "load_1min": os.getloadavg()[0]},
                     "motors": spec.dof, "wire_ms_at_4mbaud": wire_ms(spec.dof), "cases": {}}
    proc = subprocess.Popen([sys.executable, "-m", "t2r_toolkit.cli", "robots", "emulate", "leap"],
                            stdout=subprocess.PIPE, text=True)
    try:
        port = proc.stdout.readline().strip()
        results["cases"]["emulator_process"] = run_case(spec, port, args)
    finally:
        proc.terminate()
        proc.wait(timeout=10)
    with DynamixelBusEmulator.for_hand(spec) as port:
        results["cases"]["emulator_thread"] = run_case(spec, port, args)
    RESULTS.parent.mkdir(parents=True, exist_ok=True)
    RESULTS.write_text(json.dumps(results, indent=2) + "\n")
    for name, case in results["cases"].items():
        f, c = case["free"], case["controller"]
        bus = c["bus_ms"]
        print(f"{name}: free cycles median {f['median']:.2f} ms p95 {f['p95']:.2f} ms (max {f['max_rate_hz']:.0f} Hz); "
              f"controller {c['rate_hz']:.1f} Hz, bus median {bus['median']:.2f} ms p95 {bus['p95']:.2f} ms")
    print(f"wire time of one cycle at 4 Mbaud: {results['wire_ms_at_4mbaud']:.2f} ms; "
          f"load {results['machine']['load_1min']:.1f}")


if __name__ == "__main__":
    main()
