"""The viser scene of ``t2r collect``: the human and every target hand side by side, contacts coloured live.

Columns, left to right as seen from the default camera (the operator's side, -x): the human (skeleton from the
hand-motion keypoints with its touched regions lit, and the tracked object), then one column per ``--hand``:
that hand's own simulation (robot geoms and the object, the table hidden) with each tactile region coloured by
state (`t2r_toolkit.viewer`: MATCH, MISSED, EXTRA, IDLE). The columns follow the object across the table (each
keeps its object at its place, only the height changes), so hands never drift into their neighbours. A status panel shows the loop rate, the per-stage
latency (p50/p95), dropped frames and stale sources; buttons start, stop, keep or discard an episode.

The view runs in its own thread at its own rate (``viewer_hz``, at most `MAX_SHARE` of the wall time) right after a
tick, so a slow browser never slows the loop; it sends only what changed: body frames that moved past `MjView`'s
tolerances, region colours whose contact state changed.
"""

from __future__ import annotations

import logging
import math
import threading
import time
from collections.abc import Callable, Sequence

import mujoco
import numpy as np

from t2r_toolkit.geometry import quat_from_matrix
from t2r_toolkit.hands.spec import HUMAN_REGIONS
from t2r_toolkit.viewer import EXTRA, IDLE, MATCH, MISSED, MjView, RegionHighlighter

log = logging.getLogger(__name__)

COLUMN_SPACING = 0.42
"""[m] between the columns (a hand with its object fits in 0.35 m)."""
SKELETON = (70, 70, 80)
OBJECT_COLOR = (205, 205, 210)
OBJECT_OPACITY = 0.55
HUMAN_TOUCH = (255, 200, 0)
"""A region the human touches (the human column has nothing to compare with)."""
BONES = ((0, 1), (1, 2), (2, 3), (3, 4), (0, 5), (5, 6), (6, 7), (7, 8), (0, 9), (9, 10), (10, 11), (11, 12),
         (0, 13), (13, 14), (14, 15), (15, 16), (0, 17), (17, 18), (18, 19), (19, 20), (5, 9), (9, 13), (13, 17))
"""MANO keypoint pairs: thumb, index, middle, ring, little chains, then the knuckle line."""
BONE_REGION = [0, 0, 0, 0, 1, 1, 1, 1, 2, 2, 2, 2, 3, 3, 3, 3, 4, 4, 4, 4, -1, -1, -1]
"""The human region (index into T1..P4) a bone lights with: each finger's chain with its tip, -1 never."""
STATUS_HZ = 4.0
MAX_SHARE = 0.3
"""The viewer thread spends at most this share of the wall time drawing: on a machine too busy to draw at
``viewer_hz`` it draws less often rather than hold the GIL the loop's tick needs (the loop keeps its rate)."""
CAMERA_FOV_DEG = 45.0


def look_at(position: Sequence[float], target: Sequence[float]) -> np.ndarray:
    """A viser camera wxyz at ``position`` looking at ``target`` (columns x right, y down, z forward), z up."""
    z = np.asarray(target, float) - np.asarray(position, float)
    z /= np.linalg.norm(z)
    x = np.cross(z, [0.0, 0.0, 1.0])
    x /= np.linalg.norm(x)
    return quat_from_matrix(np.column_stack([x, np.cross(z, x), z]))


def human_points(hand_frame) -> np.ndarray:
    """(21 + 4, 3) [m] world keypoints of a `HandMotionFrame`, then the centres of the palm regions P1..P4."""
    R = np.zeros(9)
    mujoco.mju_quat2Mat(R, np.asarray(hand_frame.wrist[3:], float))
    kp = np.asarray(hand_frame.keypoints, float) @ R.reshape(3, 3).T + np.asarray(hand_frame.wrist[:3], float)
    radial, ulnar = 0.5 * (kp[5] + kp[9]), 0.5 * (kp[13] + kp[17])  # thumb side, little side of the knuckles
    palm = [0.3 * kp[0] + 0.7 * radial, 0.3 * kp[0] + 0.7 * ulnar, 0.7 * kp[0] + 0.3 * radial,
            0.7 * kp[0] + 0.3 * ulnar]
    return np.vstack([kp, palm])


class CollectView:
    """The live scene of a `Collector` on a viser ``server`` (see the module docstring)."""

    def __init__(self, server, collector, *, rate_hz: float | None = None, follow_object: bool = True,
                 max_share: float = MAX_SHARE):
        self.server, self.collector = server, collector
        self.rate_hz = rate_hz or collector.options.viewer_hz
        self.max_share = max_share
        self.follow_object = follow_object
        hands = collector.hands
        n = len(hands) + 1
        self.offsets = [np.array([0.0, ((n - 1) / 2 - i) * COLUMN_SPACING, 0.0]) for i in range(n)]
        scene = server.scene
        scene.set_up_direction("+z")
        inst = collector.instance
        object_geoms = set(inst.object.geoms)
        self.views: list[MjView] = []
        self.highlighters: list[RegionHighlighter] = []
        for i, h in enumerate(hands):
            model = h.rec.model
            view = MjView(server, model, root=f"/hands/{h.label}", offset=self.offsets[i + 1])
            for g, mesh in view.meshes.items():
                name = model.geom(g).name
                if name in object_geoms:  # neutral and see-through: the regions behind it stay visible
                    mesh.color, mesh.opacity = OBJECT_COLOR, OBJECT_OPACITY
                elif name.startswith("task/"):  # the table and markers would hide or mimic the region colours
                    mesh.visible = False
            self.views.append(view)
            self.highlighters.append(RegionHighlighter.for_hand(view, h.rec.hand))
        self.labels = [h.label for h in hands]
        obj = np.asarray(inst.object.pose_world[:3], float)
        self._anchor = obj.copy()
        self._shift = np.zeros(3)
        for i, name in enumerate(["human", *(h.label for h in hands)]):
            scene.add_label(f"/labels/{name}", name, position=self.offsets[i] + obj + [0.0, 0.0, 0.22])
        scene.add_grid("/floor", width=0.35, height=n * COLUMN_SPACING + 0.1, cell_size=0.05, section_size=0.1,
                       position=(obj[0], obj[1], inst.table.top_z - 0.001))
        mesh = inst.object_mesh()
        self.object = scene.add_frame("/human/object", show_axes=False, position=self.offsets[0] + obj)
        scene.add_mesh_simple("/human/object/mesh", vertices=np.asarray(mesh.vertices, np.float32),
                              faces=np.asarray(mesh.faces, np.uint32), color=OBJECT_COLOR, opacity=OBJECT_OPACITY)
        self.skeleton = scene.add_line_segments("/human/skeleton", np.zeros((len(BONES), 2, 3), np.float32),
                                                np.full((len(BONES), 2, 3), SKELETON, np.uint8), thickness=0.006,
                                                visible=False)
        self.touch_points = scene.add_point_cloud("/human/regions", np.zeros((len(HUMAN_REGIONS), 3), np.float32),
                                                  np.full((len(HUMAN_REGIONS), 3), SKELETON, np.uint8),
                                                  point_size=0.016, point_shape="circle", visible=False)
        self._touch_colors: np.ndarray | None = None
        self._bone_colors: np.ndarray | None = None
        self._shown_contact: dict[str, tuple] = {}
        """label -> (robot contact, human touch) last coloured."""
        # the operator's view: from behind the table (-x), 35 degrees down, far enough for every column
        distance = 0.35 + 0.42 * n * COLUMN_SPACING
        target = np.array([obj[0], obj[1], obj[2] + 0.05])
        server.initial_camera.fov = math.radians(CAMERA_FOV_DEG)
        server.initial_camera.position = tuple(target + distance * np.array([-math.cos(0.61), 0.0, math.sin(0.61)]))
        server.initial_camera.look_at = tuple(target)
        self._gui(server)
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._next_status = 0.0
        self.updates = 0

    @classmethod
    def factory(cls, server, **kw) -> Callable:
        """``Collector(..., viewer_factory=CollectView.factory(server))``."""
        return lambda collector: cls(server, collector, **kw)

    def _gui(self, server) -> None:
        gui = server.gui
        with gui.add_folder("Episode"):
            self.episode_md = gui.add_markdown("**idle**")
            self.buttons = {name: gui.add_button(name.capitalize(), hint=hint) for name, hint in (
                ("start", "Start recording an episode"), ("stop", "Stop recording; then keep or discard"),
                ("keep", "Keep the episode's file"), ("discard", "Delete the episode's file"))}
        for name, button in self.buttons.items():
            button.on_click(lambda _event, name=name: self.collector.request(name))
        with gui.add_folder("Status"):
            self.status_md = gui.add_markdown("starting ...")
        legend = " · ".join(f"<span style='color:rgb{c}'>■</span> {t}" for c, t in (
            (MATCH, "match"), (MISSED, "human only"), (EXTRA, "robot only"), (IDLE, "no contact")))
        gui.add_markdown(legend)

    # -- the thread ---------------------------------------------------------------------------------------
    def start(self) -> None:
        self._thread = threading.Thread(target=self._run, name="collect viewer", daemon=True)
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(2.0)

    def _run(self) -> None:
        period = 1.0 / self.rate_hz
        last_tick = -1
        next_update = time.perf_counter()
        while not self._stop.is_set():
            self._stop.wait(max(0.0, next_update - time.perf_counter()))
            state = self.collector.wait_tick(timeout=period)  # draw just after a tick, in the loop's idle time
            t0 = time.perf_counter()
            next_update = max(next_update + period, t0 - period)  # the average rate holds; no burst after a stall
            if state is not None and state.tick != last_tick:
                last_tick = state.tick
                try:
                    self.update(state)
                except Exception as exc:  # noqa: BLE001 - a viewer problem must never stop the recording
                    log.warning("viewer update failed: %s: %s", type(exc).__name__, exc)
                busy = time.perf_counter() - t0
                self.collector.timings.add("viewer", 1e3 * busy)
                t_frame = min((hv.frame_t_host for hv in state.hands), default=math.nan)
                if math.isfinite(t_frame):
                    self.collector.timings.add("frame_to_view", 1e3 * (time.time() - t_frame))
                next_update = max(next_update, t0 + busy / self.max_share)
            if time.monotonic() >= self._next_status:
                self._next_status = time.monotonic() + 1.0 / STATUS_HZ
                self.show_status(self.collector.status())

    # -- drawing ------------------------------------------------------------------------------------------
    def update(self, state) -> None:
        """Move every hand and object, colour the regions, draw the human (one `server.atomic` batch, sent at once)."""
        self.updates += 1
        if self.follow_object and state.object_pose is not None:
            # every column keeps its object at its place on the floor (only the height changes): a task that
            # carries the object across the table would otherwise carry each hand into its neighbour's column
            self._shift = np.r_[state.object_pose[:2] - self._anchor[:2], 0.0]
        with self.server.atomic():
            # by label: a hand whose first target has not arrived yet (an IK cold start) is not in the snapshot
            published = {hv.label: hv for hv in state.hands}
            for i, (view, highlighter, label) in enumerate(zip(self.views, self.highlighters, self.labels)):
                hv = published.get(label)
                if hv is None:
                    continue
                view.offset = self.offsets[i + 1] - self._shift
                view.update(hv)  # HandView has the xpos/xquat MjView reads
                shown = self._shown_contact.get(label)
                if shown is None or not (np.array_equal(shown[0], hv.contact) and _same(shown[1], hv.human)):
                    highlighter.show(hv.contact, hv.human)
                    self._shown_contact[label] = (np.array(hv.contact), None if hv.human is None else np.array(hv.human))
            if state.object_pose is not None:
                self.object.position = state.object_pose[:3] + self.offsets[0] - self._shift
                self.object.wxyz = state.object_pose[3:]
            if state.hand_frame is not None:
                self._draw_human(state.hand_frame, state.human_touch)
            label = state.episode
            self.episode_md.content = f"**{label}**"
            recording = label.startswith(("recording", "waiting"))
            self.buttons["start"].disabled = recording
            self.buttons["stop"].disabled = not recording
            decided = not (recording or label.startswith("stopped"))
            self.buttons["keep"].disabled = decided
            self.buttons["discard"].disabled = decided
        # viser sends in windows: a batch queued while its sender waits would otherwise wait up to a window (1/60 s)
        self.server.flush()

    def _draw_human(self, hand_frame, touch) -> None:
        pts = human_points(hand_frame) + self.offsets[0] - self._shift
        touch = np.zeros(len(HUMAN_REGIONS), bool) if touch is None else np.asarray(touch, bool)
        colors = np.array([HUMAN_TOUCH if r >= 0 and touch[r] else SKELETON for r in BONE_REGION], np.uint8)
        self.skeleton.points = pts[np.array(BONES)].astype(np.float32)
        if self._bone_colors is None or not np.array_equal(colors, self._bone_colors):
            self.skeleton.colors = np.repeat(colors[:, None, :], 2, axis=1)
            self._bone_colors = colors
        self.skeleton.visible = True
        # the regions' points: fingertips T1..T5 (keypoints 4, 8, 12, 16, 20), then the palm centres P1..P4
        self.touch_points.points = pts[[4, 8, 12, 16, 20, 21, 22, 23, 24]].astype(np.float32)
        region_colors = np.array([HUMAN_TOUCH if t else SKELETON for t in touch], np.uint8)
        if self._touch_colors is None or not np.array_equal(region_colors, self._touch_colors):
            self.touch_points.colors = region_colors
            self._touch_colors = region_colors
        self.touch_points.visible = True

    def show_status(self, status: dict) -> None:
        self.status_md.content = status_markdown(status)


def status_markdown(status: dict) -> str:
    """The status panel: loop rate, latency per stage, dropped frames, late ticks, every stream's rate and age."""
    lat = status["latency_ms"]
    lines = [f"**loop** {_num(status['rate_hz'])} Hz (target {status['target_hz']:.0f}) · ticks {status['ticks']}",
             "", "| stage | p50 ms | p95 ms |", "|---|---|---|"]
    lines += [f"| {stage} | {_num(p50, 2)} | {_num(p95, 2)} |" for stage, (p50, p95) in lat.items()]
    lines += ["", (f"**dropped frames** {status['dropped']} · **late ticks** {status['late_ticks']} · "
                   f"**touch** {status['touch']}"), ""]
    for s in status["streams"]:
        flag = "ended" if s["ended"] else "**STALE**" if s["stale"] else "ok"
        lines.append(f"- `{s['name']}` {_num(s['rate_hz'])} Hz, age {_num(1e3 * s['age_s'], 0)} ms — {flag}")
    errors = {k: v for k, v in status.get("retarget_errors", {}).items() if v}
    if errors:
        lines.append("")
        lines.append("**retarget errors** " + ", ".join(f"{k}: {v}" for k, v in errors.items()))
    return "\n".join(lines)


def _same(a: np.ndarray | None, b: np.ndarray | None) -> bool:
    return (a is None and b is None) or (a is not None and b is not None and np.array_equal(a, b))


def _num(x: float, digits: int = 1) -> str:
    return "–" if x is None or not math.isfinite(x) else f"{x:.{digits}f}"
