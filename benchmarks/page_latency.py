"""End-to-end latency of the live view: from a hand frame's arrival (``t_host``) to the browser drawing the robot pose
that frame led to.

How: `MarkedView` is the collect viewer with one more scene node, a small sphere (``/latency/marker``) whose height
encodes a code for the newest hand frame behind the poses it sends (the oldest such frame over the hands), moved in
the same `server.atomic` batch as those poses, by 10 µm per code (invisible; exact in the page's float64 and
float32). Headless Chromium runs under the DevTools protocol (`Browser`); after the page has loaded, a script in it
(`PAGE_HOOK`) wraps three.js's ``scene.onAfterRender``: after every render of the scene it reads the marker node's
position from viser's scene tree (``window.__viserMutable``, which viser exposes for its own end-to-end tests) and
notes, for each new code, the page clock (``performance.timeOrigin + performance.now()``, ms since the epoch) and the
start of the next animation frame (by then the rendered frame has gone to the compositor). The benchmark reads the
notes back at the end and subtracts each code's ``t_host``.

Clock: both on this machine. The page clock's offset from Python's `time.time` is measured with round trips
(`Browser.clock_offset_ms`, the smallest of 20, its half round trip the uncertainty) and removed.

Included: the wait for the next tick, retargeting, simulation, the wait for the viewer's next update (it runs at its
own rate), its messages, viser's send window, WebSocket, the page's decode and message queue, and the WebGL draw
calls of the frame. Not included: the sensor's own delay before the host received the frame (``t_host`` is the
receive time), and compositing and scan-out after the draw (the next animation frame's start bounds that: the
``next_frame`` figures). Software rendering (SwiftShader) on the same 2 cores, not a GPU.
"""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import time
import urllib.request
from pathlib import Path

import numpy as np

from t2r_toolkit.collect.view import CollectView

MARKER = "/latency/marker"
MARKER_BASE_Z = 0.02
"""[m] the marker's height at code 0 (beside the human's column, on the table)."""
MARKER_STEP_M = 1e-5
CODES = 2000
"""Codes wrap after this many frames (22 s at 90 Hz: far longer than a frame can take to show)."""

PAGE_HOOK = f"""
(() => {{
  const m = window.__viserMutable;
  if (!m || !m.scene || !m.nodeRefFromName) return false;
  if (window.__latency) return true;
  const notes = window.__latency = [];
  window.__renders = 0;
  let last = null;
  const scene = m.scene, previous = scene.onAfterRender;
  scene.onAfterRender = function (...args) {{
    window.__renders += 1;
    const node = m.nodeRefFromName[{json.dumps(MARKER)}];
    if (node) {{
      const code = Math.round((node.position.z - {MARKER_BASE_Z}) / {MARKER_STEP_M});
      if (code !== last) {{
        last = code;
        const note = [code, performance.timeOrigin + performance.now(), null];
        notes.push(note);
        requestAnimationFrame(() => {{ note[2] = performance.timeOrigin + performance.now(); }});
      }}
    }}
    if (previous) return previous.apply(this, args);
  }};
  return true;
}})()
"""
"""Installed in the page once viser's scene exists; ``window.__latency`` collects [code, drawn, next frame] (ms)."""


class MarkedView(CollectView):
    """`CollectView` plus the latency marker (see the module docstring); ``sent`` maps code -> (``t_host`` of the
    frame, `time.time` of the tick that published it, `time.time` when the update was queued) [s]."""

    def __init__(self, server, collector, **kw):
        super().__init__(server, collector, **kw)
        obj = np.asarray(collector.instance.object.pose_world[:3], float)
        self.marker_xy = (self.offsets[0] + obj)[:2] + [0.0, -0.12]
        self.marker = server.scene.add_icosphere(MARKER, radius=0.006, color=(255, 0, 255),
                                                 position=(*self.marker_xy, MARKER_BASE_Z - MARKER_STEP_M))
        self.sent: dict[int, tuple[float, float, float]] = {}
        self.cpu_ms: list[float] = []
        """The viewer thread's CPU time per update [ms] (the wall time is the loop's ``viewer`` stage)."""
        self._frames = 0
        self._last_t: float | None = None

    def update(self, state) -> None:
        t_frame = min((getattr(hv, "frame_t_host", math.nan) for hv in state.hands), default=math.nan)
        code, cpu0 = None, time.thread_time()
        with self.server.atomic():
            super().update(state)
            if math.isfinite(t_frame) and t_frame != self._last_t:
                self._last_t = t_frame
                code = self._frames % CODES
                self._frames += 1
                self.marker.position = (*self.marker_xy, MARKER_BASE_Z + code * MARKER_STEP_M)
        self.server.flush()  # (the view's own flush came inside this batch)
        self.cpu_ms.append(1e3 * (time.thread_time() - cpu0))
        if code is not None:  # the batch is queued for sending when the atomic block ends
            self.sent[code] = (t_frame, getattr(state, "t_host", math.nan), time.time())


class Browser:
    """Headless Chromium on ``url`` under the DevTools protocol (a process group of its own, killed by `close`).
    The page is opened from the command line, as a user's browser would be (a page navigated to over the protocol
    from a blank one rendered only about once a second)."""

    def __init__(self, chromium: Path, url: str, profile: str, size=(1280, 720)):
        self.proc = subprocess.Popen(
            [str(chromium), "--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
             "--disable-component-update", "--disable-sync", "--no-first-run", f"--user-data-dir={profile}",
             f"--window-size={size[0]},{size[1]}", "--remote-debugging-port=0", url],
            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
        from websockets.sync.client import connect

        port_file = Path(profile) / "DevToolsActivePort"
        deadline = time.monotonic() + 60
        while not (port_file.exists() and port_file.read_text().strip()) and time.monotonic() < deadline:
            time.sleep(0.05)
        port = int(port_file.read_text().split()[0])
        with urllib.request.urlopen(f"http://127.0.0.1:{port}/json", timeout=10) as r:
            page = next(t for t in json.load(r) if t["type"] == "page")
        self.ws = connect(page["webSocketDebuggerUrl"], max_size=None, open_timeout=30)
        self._id = 0

    @property
    def pid(self) -> int:
        return self.proc.pid

    def call(self, method: str, **params):
        self._id += 1
        self.ws.send(json.dumps({"id": self._id, "method": method, "params": params}))
        while True:
            message = json.loads(self.ws.recv(timeout=60))
            if message.get("id") == self._id:
                if "error" in message:
                    raise RuntimeError(f"{method}: {message['error']}")
                return message["result"]

    def evaluate(self, expression: str):
        return self.call("Runtime.evaluate", expression=expression, returnByValue=True)["result"].get("value")

    def hook(self, timeout: float = 60.0) -> None:
        """Install `PAGE_HOOK` once viser's scene exists in the page."""
        deadline = time.monotonic() + timeout
        while not self.evaluate(PAGE_HOOK):
            if time.monotonic() > deadline:
                raise RuntimeError("the viewer page did not expose its scene (window.__viserMutable)")
            time.sleep(0.2)

    def clock_offset_ms(self, n: int = 20) -> tuple[float, float]:
        """(page clock - `time.time`, uncertainty) [ms]: the round trip of ``n`` with the shortest."""
        best = (math.inf, 0.0)
        for _ in range(n):
            t0 = time.time()
            page = self.evaluate("performance.timeOrigin + performance.now()")
            t1 = time.time()
            rtt = 1e3 * (t1 - t0)
            if rtt < best[0]:
                best = (rtt, page - 1e3 * 0.5 * (t0 + t1))
        return best[1], 0.5 * best[0]

    def renders(self) -> int:
        """Renders of the scene since `hook`."""
        return int(self.evaluate("window.__renders || 0"))

    def notes(self) -> list:
        """[code, drawn, next frame] [ms, page clock] per marker code the page drew."""
        return json.loads(self.evaluate("JSON.stringify(window.__latency || [])"))

    def close(self) -> None:
        try:
            self.ws.close()
        finally:
            os.killpg(self.proc.pid, signal.SIGKILL)
            self.proc.wait(10)


def latency_summary(view: MarkedView, notes: list, offset_ms: float, uncertainty_ms: float,
                    renders_per_s: float | None = None) -> dict:
    """Median / p95 [ms] of frame arrival -> drawn (and -> the next animation frame), and the parts of it."""
    drawn, next_frame, to_tick, to_queue, to_page = [], [], [], [], []
    for code, t_drawn, t_next in notes:
        if code not in view.sent:
            continue
        t_frame, t_tick, t_queued = view.sent[code]
        page_ms = t_drawn - offset_ms
        drawn.append(page_ms - 1e3 * t_frame)
        if t_next is not None:
            next_frame.append(t_next - offset_ms - 1e3 * t_frame)
        to_tick.append(1e3 * (t_tick - t_frame))
        to_queue.append(1e3 * (t_queued - t_tick))
        to_page.append(page_ms - 1e3 * t_queued)

    def stats(values):
        a = np.asarray(values, float)
        if not len(a):
            return {"median": None, "p95": None, "max": None, "n": 0}
        return {"median": round(float(np.median(a)), 1), "p95": round(float(np.percentile(a, 95)), 1),
                "max": round(float(a.max()), 1), "n": len(a)}

    return {"frame_to_drawn_ms": stats(drawn), "frame_to_next_frame_ms": stats(next_frame),
            "parts_ms": {"frame_to_tick_published": stats(to_tick), "tick_to_update_queued": stats(to_queue),
                         "update_queued_to_drawn": stats(to_page)},
            "poses_sent": len(view.sent), "poses_drawn": len(drawn), "page_renders_per_s": renders_per_s,
            "clock_offset_ms": round(offset_ms, 2), "clock_uncertainty_ms": round(uncertainty_ms, 2)}
