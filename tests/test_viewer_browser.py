"""The collect viewer in a real browser: headless Chromium opens the page, the 3D canvas renders the live scene,
and a tactile region's colour change shows in the rendered pixels (viser's ``client.get_render``)."""

from __future__ import annotations

import os
import signal
import subprocess
import time
from contextlib import contextmanager
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from t2r_toolkit.collect import CollectOptions, Collector
from t2r_toolkit.collect.view import CollectView, look_at
from t2r_toolkit.viewer import EXTRA, IDLE, serve

CHROMIUM = Path("/usr/bin/chromium")
pytestmark = pytest.mark.skipif(
    not CHROMIUM.exists(),
    reason="no browser: this real-browser check of the viewer needs Debian's chromium at /usr/bin/chromium "
           "(apt-get install chromium; .ci/run installs it)")


@contextmanager
def headless_chromium(url: str, profile: Path, size=(960, 540)):
    """Chromium headless on ``url`` (software rendering, a throw-away profile) in its own process group, which
    is killed on exit."""
    proc = subprocess.Popen(
        [str(CHROMIUM), "--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
         "--disable-component-update", "--disable-sync", "--no-first-run", f"--user-data-dir={profile}",
         f"--window-size={size[0]},{size[1]}", url], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
        start_new_session=True)
    try:
        yield proc
    finally:
        os.killpg(proc.pid, signal.SIGCONT)
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait(10)


def wait_for_client(server, timeout: float = 30.0):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        clients = server.get_clients()
        if clients:
            return next(iter(clients.values()))
        time.sleep(0.1)
    pytest.fail(f"headless Chromium did not connect to the viewer within {timeout:.0f} s")


def _hue_sat(rgb: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Hue [deg] and saturation of (N, 3) colours 0-255."""
    x = np.asarray(rgb, float).reshape(-1, 3) / 255.0
    mx, mn = x.max(axis=1), x.min(axis=1)
    d = np.where(mx > mn, mx - mn, 1.0)
    r, g, b = x.T
    h = np.where(mx == r, (g - b) / d % 6, np.where(mx == g, (b - r) / d + 2, (r - g) / d + 4)) * 60.0
    return h, np.where(mx > 0, (mx - mn) / np.where(mx > 0, mx, 1.0), 0.0)


def colour_share(img: np.ndarray, rgb, tol_deg: float = 15.0) -> float:
    """Share of the pixels of ``img`` (H, W, 3) that show the colour ``rgb`` under any lighting: saturated pixels
    whose hue is within ``tol_deg`` of its hue (shading changes brightness, not hue)."""
    h, s = _hue_sat(img)
    ref_h, ref_s = _hue_sat(np.asarray(rgb)[None])
    dist = np.abs((h - ref_h[0] + 180.0) % 360.0 - 180.0)
    return float(np.mean((dist < tol_deg) & (s > 0.5 * ref_s[0])))


def test_canvas_renders_and_a_region_colour_change_shows(tmp_path):
    from test_collect import scripted_pick

    pick = scripted_pick(tmp_path / "pick.mcap", seconds=2.0)
    server = serve(port=0)
    views: list[CollectView] = []

    def factory(collector):
        views.append(CollectView(server, collector))
        return views[-1]

    opt = CollectOptions(hands=("leap",), sources=(f"replay:{pick}",), out=tmp_path / "out", duration=1.2,
                         episodes=1)
    try:
        collector = Collector(opt, viewer_factory=factory)
        with headless_chromium(f"http://127.0.0.1:{server.get_port()}", tmp_path / "profile"):
            collector.run()  # the live loop drives the view while the browser connects
            client = wait_for_client(server)
            view, hand = views[0], collector.hands[0]
            state = collector.snapshot()
            # look at the thumb pad from outside the hand, the object hidden so that it cannot cover the pad
            model, data = hand.rec.model, hand.rec.data
            for g, mesh in view.views[0].meshes.items():
                if model.geom(g).name.startswith("task/"):
                    mesh.visible = False
            k = hand.regions.index("thumb_tip")
            geom = model.geom("robot/" + hand.spec.tactile_regions["thumb_tip"].geoms[0]).id
            view.update(state)
            offset = view.views[0].offset  # where the view draws this hand's simulation
            pad = data.geom_xpos[geom] + offset
            centre = np.mean([data.geom_xpos[g] for g in view.views[0].meshes if model.geom(g).name.startswith("robot/")],
                             axis=0) + offset
            out = (pad - centre) / np.linalg.norm(pad - centre)
            eye = pad + 0.12 * out + [0.0, 0.0, 0.02]
            camera = {"position": eye, "wxyz": look_at(eye, pad)}

            def render(contact, human) -> np.ndarray:
                hv = replace(state.hands[0], contact=contact, human=human)
                view.update(replace(state, hands=(hv,)))
                server.flush()
                time.sleep(0.5)
                return client.get_render(240, 320, **camera, timeout=60.0)

            K = len(hand.regions)
            idle = render(np.zeros(K, bool), np.zeros(K, bool))
            robot_only = np.zeros(K, bool)
            robot_only[k] = True
            extra = render(robot_only, np.zeros(K, bool))
    finally:
        server.stop()
    from PIL import Image

    Image.fromarray(idle).save(tmp_path / "idle.png")
    Image.fromarray(extra).save(tmp_path / "extra.png")
    # the canvas drew a scene, not a blank page
    assert idle.shape == (240, 320, 3) and idle.std() > 10
    centre_idle, centre_extra = idle[80:160, 100:220], extra[80:160, 100:220]
    assert colour_share(centre_idle, IDLE) > 0.05, "the idle thumb pad is not in view"
    # the scene itself has a few red-hued pixels near the pad (0.0-1.3 % measured): the pad's change is what counts
    assert colour_share(centre_idle, EXTRA) < 0.03
    assert colour_share(centre_extra, EXTRA) > colour_share(centre_idle, EXTRA) + 0.04, \
        "the pad did not turn red in the browser"
    assert colour_share(centre_extra, EXTRA) > colour_share(centre_extra, IDLE)


def test_a_frozen_browser_does_not_slow_the_loop(tmp_path):
    """The browser connects, then its processes are stopped (a frozen tab): it reads nothing more, the viewer
    keeps drawing at its own rate and the loop keeps its rate."""
    from test_collect import scripted_pick

    pick = scripted_pick(tmp_path / "pick.mcap", seconds=3.0)
    server = serve(port=0)
    views: list[CollectView] = []
    opt = CollectOptions(hands=("leap",), sources=(f"replay:{pick}",), out=tmp_path / "out", duration=2.0,
                         episodes=1, rate_hz=30.0)
    try:
        collector = Collector(opt, viewer_factory=lambda c: views.append(CollectView(server, c)) or views[-1])
        with headless_chromium(f"http://127.0.0.1:{server.get_port()}", tmp_path / "profile") as proc:
            wait_for_client(server)
            os.killpg(proc.pid, signal.SIGSTOP)
            summaries = collector.run()
            assert server.get_clients(), "the frozen browser should still be connected"
    finally:
        server.stop()
    assert summaries[0].ticks >= 0.6 * 2.0 * 30  # (a viewer that waited for the browser would tick ~never)
    assert views[0].updates >= 20
