"""The live loop's rate and per-stage latency, headless and with the viewer serving a connected browser.

Configurations, each over one synthetic pick streamed in real time (the synthetic demonstrator's driver; the tests'
scripted pick replayed when no synthetic pick can be made):

- ``leap``: LEAP alone (goal, with the viewer and the browser: >= 90 Hz at ``--rate 90``, compute p95 <= 10 ms);
- ``three``: three hands side by side (allegro_right when registered, else LEAPs; goal: >= 60 Hz at ``--rate 60``);

each headless (the baseline: the loop alone) and with `CollectView` on a viser server with headless Chromium
connected and rendering on the same cores. Reported per run: loop rate [Hz] (ticks per second from the first tick
to the last), late (skipped) ticks and how many of them a tick computing past its period explains (the rest the
loop's thread woke late for), the wake-up delays a separate sleeping process saw during the run (`WakeProbe`: what
the machine does to any thread), p50/p95 [ms] of every stage (read, retarget, sim, record, compute = their sum
per tick, compute_cpu = the tick thread's CPU time for them, viewer = one viewer update), viewer updates per
second and body poses sent per update, the cores used during the run (this process, its retargeting processes, the
browser's processes, every other process on the machine), the load average before and after it, and with the viewer
the end-to-end latency from a hand frame's arrival to the browser drawing the pose it led to (`page_latency`: a
marker in the scene read back from the page over the DevTools protocol; goal: median <= 50 ms). Other work on the same cores shows in the wall-time latencies; compute_cpu is what
the loop itself costs whatever the load.

    python benchmarks/bench_collect.py [--repeats 3] [--out benchmarks/results/collect.json] [--retargeter NAME]
                                       [--screenshot docs/img/collect_pick.png]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

from t2r_toolkit.collect import STAGES, CollectOptions, Collector
from t2r_toolkit.collect.view import CollectView
from t2r_toolkit.plugins import get_plugins
from t2r_toolkit.retarget.remote import RemoteRetargeter
from t2r_toolkit.viewer import serve

sys.path.insert(0, str(Path(__file__).resolve().parent))
from page_latency import Browser, MarkedView, latency_summary

CHROMIUM = Path("/usr/bin/chromium")
GOALS = {"leap": {"rate_hz": 90.0, "compute_p95_ms": 10.0}, "three": {"rate_hz": 60.0, "compute_p95_ms": 15.0}}
"""The issue's goals on a 2-core machine, viewer and browser included: loop rate [Hz] (at ``--rate`` 90 for LEAP, 60
for three hands; met within 0.5 %) and compute latency p95 [ms]."""
LATENCY_GOAL_MS = 50.0
"""Frame arrival -> the browser drawing the pose, median (the paper: 122 ms to its VR headset)."""


CANDIDATES = ("synthetic:pick?object=cylinder&style=power&seed=0", "synthetic:pick?object=cylinder&style=tripod&seed=0",
              "synthetic:pick?seed=0")
"""Synthetic picks to stream, richest contacts first (the first the demonstrator completes is used)."""


def pick_source(folder: Path) -> tuple[str, str]:
    """(URI, what it is) of a synthetic pick: the first of `CANDIDATES` the demonstrator completes."""
    from t2r_toolkit.sensors.base import open_driver

    if "synthetic" in get_plugins()["sensor_drivers"].names():
        for uri in CANDIDATES:
            driver = open_driver(uri)
            try:
                driver.open()
            except Exception as exc:  # noqa: BLE001 - the scripted human could not do this one: the next
                print(f"{uri}: {exc}")
                continue
            driver.close()
            return uri, f"{uri}, streamed in real time by the synthetic demonstrator's driver"
    import sys

    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
    from test_collect import scripted_pick

    path = scripted_pick(folder / "scripted_pick.mcap", seconds=8.0)
    return f"replay:{path}", "the tests' scripted pick (no synthetic pick available), replayed in real time"


def group_cpu_s(pgid: int) -> float:
    """CPU seconds (user + system) used so far by the processes of process group ``pgid`` (from /proc)."""
    total = 0
    for pid in filter(str.isdigit, os.listdir("/proc")):
        try:
            with open(f"/proc/{pid}/stat") as f:
                fields = f.read().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[2]) == pgid:
            total += int(fields[11]) + int(fields[12])
    return total / os.sysconf("SC_CLK_TCK")


def pid_cpu_s(pid: int) -> float:
    """CPU seconds (user + system) process ``pid`` has used so far (0 when it is gone)."""
    try:
        with open(f"/proc/{pid}/stat") as f:
            fields = f.read().rsplit(")", 1)[1].split()
    except OSError:
        return 0.0
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def _children_cpu_s() -> float:
    t = os.times()
    return t.children_user + t.children_system


def busy_cores() -> tuple[float, float]:
    """(busy, total) CPU time of the whole machine so far [s] (from /proc/stat)."""
    with open("/proc/stat") as f:
        fields = [float(x) for x in f.readline().split()[1:]]
    idle = fields[3] + fields[4]
    tick = os.sysconf("SC_CLK_TCK")
    return (sum(fields) - idle) / tick, sum(fields) / tick


def percentiles(values: list[float]) -> dict[str, float | None]:
    a = np.asarray(values, float)
    if not len(a):
        return {"p50": None, "p95": None, "n": 0}
    return {"p50": round(float(np.percentile(a, 50)), 3), "p95": round(float(np.percentile(a, 95)), 3), "n": len(a)}


PROBE = r"""
import json, signal, sys, time
period, late = float(sys.argv[1]), []
def done(*_):
    print(json.dumps(late)); sys.exit(0)
signal.signal(signal.SIGTERM, done)
while True:
    t = time.perf_counter(); time.sleep(0.002); d = time.perf_counter() - t - 0.002
    if d > 0.005: late.append(d)
"""
"""A process apart from the loop's (so no GIL in common) that sleeps 2 ms at a time and notes every wake-up
more than 5 ms late: what the machine itself does to a sleeping thread during the run."""


class WakeProbe:
    def __init__(self, period: float):
        self.period = period
        self.proc = subprocess.Popen([sys.executable, "-c", PROBE, str(period)], stdout=subprocess.PIPE, text=True)

    def result(self) -> dict:
        self.proc.send_signal(signal.SIGTERM)
        late = np.asarray(json.loads(self.proc.communicate(timeout=10)[0] or "[]"), float)
        return {"late_wakeups_over_5ms": len(late), "late_ms_total": round(1e3 * float(late.sum()), 1),
                "late_ms_max": round(1e3 * float(late.max()), 1) if len(late) else 0.0,
                "ticks_such_delays_skip": int(np.sum(np.floor(late / self.period)))}


def run(hands: tuple[str, ...], source: str, out: Path, *, viewer: bool, rate: float, retargeter: str = "kinematic",
        screenshot: Path | None = None, screenshot_at: float = 5.0, viewer_hz: float = 30.0) -> dict:
    load = os.getloadavg()[0]
    opt = CollectOptions(hands=hands, sources=(source,), out=out, episodes=1, rate_hz=rate, keep_timings=True,
                         retargeter=retargeter, viewer_hz=viewer_hz)
    server = proc = browser = None
    views: list[CollectView] = []
    latency = None
    try:
        if viewer:
            server = serve(port=0)
            collector = Collector(opt, viewer_factory=lambda c: views.append(MarkedView(server, c)) or views[-1])
            browser = Browser(CHROMIUM, f"http://127.0.0.1:{server.get_port()}", tempfile.mkdtemp(prefix="chromium-"))
            proc = browser.proc
            deadline = time.monotonic() + 60
            while not server.get_clients() and time.monotonic() < deadline:
                time.sleep(0.1)
            client = next(iter(server.get_clients().values()))
            client.get_render(90, 160, timeout=120.0)  # the page has drawn its first frame: rendering from now on
            browser.hook()
            offset = browser.clock_offset_ms()
        else:
            collector = Collector(opt)
        shot: dict = {}
        shooter = None
        if screenshot is not None:
            shooter = threading.Thread(target=_screenshot, args=(collector, views, client, screenshot, screenshot_at,
                                                                shot), daemon=True)
            shooter.start()
        # retargeting processes (several hands): their CPU before the run is their start-up; the whole of it is
        # added to this process's children times when the loop joins them at its end
        remote = [h.retargeter.pid for h in collector.hands if isinstance(h.retargeter, RemoteRetargeter)]
        t0, cpu0, (busy0, _) = time.monotonic(), time.process_time(), busy_cores()
        children0, startup = _children_cpu_s(), sum(pid_cpu_s(pid) for pid in remote)
        browser0 = group_cpu_s(proc.pid) if proc is not None else 0.0
        probe = WakeProbe(1.0 / rate)
        renders0 = browser.renders() if browser is not None else 0
        collector.run()
        wall = time.monotonic() - t0
        retarget_cores = (_children_cpu_s() - children0 - startup) / wall if remote else 0.0
        machine_delays = probe.result()
        loop_cores = (time.process_time() - cpu0) / wall
        browser_cores = (group_cpu_s(proc.pid) - browser0) / wall if proc is not None else 0.0
        machine = (busy_cores()[0] - busy0) / wall
        cores = {"loop_process": round(loop_cores, 2),
                 "retarget_processes": round(retarget_cores, 2) if remote else None,
                 "browser": round(browser_cores, 2) if proc else None,
                 "other_processes": round(max(0.0, machine - loop_cores - retarget_cores - browser_cores), 2)}
        if shooter is not None:
            shooter.join(60.0)
        if browser is not None:
            time.sleep(0.3)  # the last update drawn
            renders = round((browser.renders() - renders0) / (time.monotonic() - t0), 1)
            latency = latency_summary(views[0], browser.notes(), *offset, renders_per_s=renders)
    finally:
        if browser is not None:
            browser.close()
        if server is not None:
            server.stop()
    timings = collector.timings.all
    ticks = collector.tick_count
    result = {
        "hands": [h.label for h in collector.hands], "viewer": viewer, "target_hz": rate,
        "rate_hz": round((ticks - 1) / (collector.last_tick - collector.first_tick), 2), "ticks": ticks,
        "wall_s": round(wall, 2), "late_ticks": collector.late_ticks,
        "late_ticks_compute": collector.late_ticks_compute, "machine_wake_delays": machine_delays,
        "latency_ms": {s: percentiles(timings[s]) for s in STAGES},
        "viewer_hz": viewer_hz if viewer else None,
        "viewer_updates_per_s": round(views[0].updates / wall, 1) if views else None,
        "viewer_poses_sent_per_update": round(sum(getattr(v, "sent", 0) for v in views[0].views)
                                              / max(1, views[0].updates), 1) if views else None,
        "viewer_update_cpu_ms": percentiles(views[0].cpu_ms) if views else None,
        "latency": latency,
        "cpu_cores_used": cores,
        "load_average_before": round(load, 2),
        "load_average_after": round(os.getloadavg()[0], 2),
        "episode": collector.summaries[0].as_dict() if collector.summaries else None,
    }
    if shot:
        result["screenshot"] = shot
    return result


def _screenshot(collector, views, client, path: Path, at: float, info: dict) -> None:
    """A render of the live page ``at`` seconds into the episode, from a camera behind and above the columns."""
    try:
        _render(collector, views, client, path, at, info)
    except Exception as exc:  # noqa: BLE001 - reported in the JSON, the timing run goes on
        info["error"] = f"{type(exc).__name__}: {exc}"
        print(f"screenshot failed: {info['error']}")


def _render(collector, views, client, path: Path, at: float, info: dict) -> None:
    """Wait until the robot touches the object where the human does (or ``at`` seconds), then render the page
    as the user sees it (the viewer's initial camera)."""
    from PIL import Image

    deadline = time.monotonic() + at
    while time.monotonic() < deadline:
        state = collector.snapshot()
        if state is not None and any((hv.contact & hv.human).any() for hv in state.hands if hv.human is not None):
            break
        time.sleep(0.05)
    state = collector.snapshot()
    time.sleep(0.3)  # the viewer has sent this state
    img = client.get_render(720, 1280, timeout=60.0)
    path.parent.mkdir(parents=True, exist_ok=True)
    Image.fromarray(img).save(path)
    info.update({"path": str(path), "episode": state.episode if state else None,
                 "contacts": {hv.label: hv.contact.astype(int).tolist() for hv in (state.hands if state else ())},
                 "human": None if state is None or state.human_touch is None else state.human_touch.astype(int).tolist()})


def summarise(runs: list[dict], rate: float) -> dict:
    """Per configuration (``leap``, ``leap+viewer``, ...): the medians over its runs, against `GOALS`."""
    summary = {}
    for name, goals in GOALS.items():
        for viewer in (False, True):
            mine = [r for r in runs if r["config"] == name and r["viewer"] == viewer]
            if not mine:
                continue
            med = {k: float(np.median([get(r) for r in mine])) for k, get in (
                ("rate_hz", lambda r: r["rate_hz"]), ("compute_p95_ms", lambda r: r["latency_ms"]["compute"]["p95"]),
                ("compute_cpu_p95_ms", lambda r: r["latency_ms"]["compute_cpu"]["p95"]),
                ("load_average", lambda r: r["load_average_before"]))}
            med["runs"] = len(mine)
            goal = {**goals, "rate_hz": min(goals["rate_hz"], rate)}
            med["goals"] = {**goal, "rate_met": med["rate_hz"] >= 0.995 * goal["rate_hz"],
                            "compute_p95_met": med["compute_p95_ms"] <= goal["compute_p95_ms"]}
            lat = [r["latency"]["frame_to_drawn_ms"] for r in mine if r.get("latency")]
            if lat and all(x["n"] for x in lat):
                med["latency_median_ms"] = float(np.median([x["median"] for x in lat]))
                med["latency_p95_ms"] = float(np.median([x["p95"] for x in lat]))
                med["goals"]["latency_median_ms"] = LATENCY_GOAL_MS
                med["goals"]["latency_met"] = med["latency_median_ms"] <= LATENCY_GOAL_MS
            summary[f"{name}{'+viewer' if viewer else ''}"] = med
    return summary


def main() -> None:
    import logging

    logging.getLogger("websockets.server").setLevel(logging.CRITICAL)  # a browser's aborted pre-connection
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path(__file__).parent / "results" / "collect.json")
    parser.add_argument("--rate", type=float, default=60.0)
    parser.add_argument("--retargeter", default="kinematic", help="registered retargeter (e.g. kinematic:contact)")
    parser.add_argument("--screenshot", type=Path, default=None,
                        help="PNG of the viewer (human, LEAP, the second hand) during one more, untimed pick")
    parser.add_argument("--only", choices=("leap", "three"), default=None)
    parser.add_argument("--repeats", type=int, default=3, help="runs per configuration (the machine is shared)")
    parser.add_argument("--viewer-only", action="store_true", help="skip the headless runs")
    parser.add_argument("--viewer-hz", type=float, default=30.0, help="the viewer's rate (the default's)")
    args = parser.parse_args()
    names = get_plugins().hands.names()
    second = "allegro_right" if "allegro_right" in names else "leap"
    configs = {"leap": ("leap",), "three": ("leap", second, "leap")}
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        source, what = pick_source(folder)
        runs = []
        for name, hands in configs.items():
            if args.only and name != args.only:
                continue
            for viewer in (False, True):
                if viewer and not CHROMIUM.exists() or args.viewer_only and not viewer:
                    continue
                for repeat in range(args.repeats):
                    r = run(hands, source, folder / f"{name}_{int(viewer)}_{repeat}", viewer=viewer, rate=args.rate,
                            retargeter=args.retargeter, viewer_hz=args.viewer_hz)
                    r["config"], r["repeat"] = name, repeat
                    runs.append(r)
                    lat = r["latency_ms"]
                    print(f"{name:5s} viewer={viewer!s:5s} {r['rate_hz']:6.1f} Hz  late {r['late_ticks']:4d} "
                          f"(compute {r['late_ticks_compute']}, probe {r['machine_wake_delays']})  "
                          + "  ".join(f"{s} {lat[s]['p50']}/{lat[s]['p95']}" for s in STAGES if lat[s]["n"])
                          + f"  cores {r['cpu_cores_used']}  load {r['load_average_before']}"
                          + (f"  poses/update {r['viewer_poses_sent_per_update']}  latency "
                             f"{r['latency']['frame_to_drawn_ms']}" if r["latency"] else ""), flush=True)
        shot = None
        if args.screenshot is not None and CHROMIUM.exists():  # the cross-hand view, not timed
            shot = run(("leap", second), source, folder / "screenshot", viewer=True, rate=args.rate,
                       screenshot=args.screenshot).get("screenshot")
            print(f"screenshot: {shot}")
    summary = summarise(runs, args.rate)
    result = {
        "benchmark": "collect", "retargeter": args.retargeter, "source": what, "rate": args.rate,
        "load_average_at_end": [round(x, 2) for x in os.getloadavg()],
        "machine": {"cpus": os.cpu_count(), "python": platform.python_version(), "platform": platform.platform()},
        "browser": "headless Chromium (software rendering), 1280x720, on the same cores" if CHROMIUM.exists() else None,
        "median_over_repeats": summary,
        "runs": runs,
        "screenshot": shot,
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=2) + "\n")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
