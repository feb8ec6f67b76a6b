"""The synthetic demonstrator's runner: scene, physics loop, device sampling, keep-or-retry, the MCAP file.

    result = synthesize("pick", object="cube", style="pinch", seed=3, path="pick_cube_pinch_3.mcap")
    result.completion, result.assistance, result.duration_s

One attempt (`run_attempt`): build the task scene (``task.build(scene, object, seed, randomize=True)``, the
same call `t2r eval` makes from the metadata), attach the person's hand (`HumanHandParams.from_seed`) at the
script's start pose, and step the physics at the scene's 2 ms. The scripted human (`t2r_toolkit.synth.scripts`)
commands the wrist (the floating base) and the fingers at ``control_hz``; the weak virtual controller
(`t2r_toolkit.synth.assist`) may help the object while the hand touches it; the task's tracker scores every
control step; MANUS, glove and tracker sample the state on their own clocks (`t2r_toolkit.synth.streams`).
A demonstration is kept when the tracker reaches ``keep_completion`` without failing; otherwise the person tries
again with a new attempt seed, up to ``max_attempts`` (`synthesize` logs each retry and says why).
"""

from __future__ import annotations

import itertools
import logging
import math
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import mujoco
import numpy as np

from t2r_toolkit.errors import T2RError, UnknownNameError
from t2r_toolkit.geometry import quat_from_matrix
from t2r_toolkit.sim.scene import new_scene
from t2r_toolkit.synth.assist import Assist, AssistLog
from t2r_toolkit.synth.behaviour import TouchPlan
from t2r_toolkit.synth.catalog import get_script
from t2r_toolkit.synth.config import SynthConfig
from t2r_toolkit.synth.human import GloveReader, HumanHandParams, attach_human_hand
from t2r_toolkit.synth.human.flaws import GloveFlaws
from t2r_toolkit.synth.motion import unwrap_angles
from t2r_toolkit.synth.scripts import Demonstrator
from t2r_toolkit.synth.streams import CameraSim, DeviceClock, GloveSim, ManusSim, TrackerSim
from t2r_toolkit.tasks import get_task
from t2r_toolkit.tasks.camera import Camera
from t2r_toolkit.types import Frame

log = logging.getLogger(__name__)

PREFIX = "human/"
R_MOUNT = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0]])
"""The hand's floating base is mounted with its first hinge (x) along world z: a turn about the vertical, the
largest rotation the scripts make, is then one hinge, far from the base's gimbal lock (the fingers pointing
straight up or down)."""
ASSIST_TOPIC = "/synth/assist"
"""(6,) [N, N m] the virtual controller's force and torque on the object, world frame, per control step."""


class SynthesisError(T2RError):
    """The scripted human did not complete the task in any attempt."""


@dataclass(frozen=True, eq=False)
class Attempt:
    """One try of the scripted human: its score, its frames and the help it got."""

    completion: float
    failure: str | None
    stage: str
    details: dict[str, float]
    duration_s: float
    """[s] simulated."""
    wall_s: float
    assisted: bool
    """Whether the virtual controller was allowed to help in this attempt."""
    frames: list[Frame] = field(repr=False)
    assist: AssistLog = field(repr=False)
    phases: list[tuple[str, float]] = field(repr=False)
    """(phase, start time [s]) in order."""
    camera: Camera | None = None
    """The camera that filmed it (`SynthConfig.camera`), or None."""
    touch: dict = field(default_factory=dict, repr=False)
    """The human touch model of this attempt: the glove's drawn flaws and the person's touch plan and its outcome
    (the metadata's ``human_touch``)."""


@dataclass(frozen=True)
class SynthResult:
    """A kept demonstration (or the best failed attempt, when `synthesize` is told not to raise)."""

    path: Path | None
    task: str
    object: str
    style: str
    speed: str
    seed: int
    attempts: int
    completion: float
    failure: str | None
    duration_s: float
    wall_s: float
    """[s] wall time of all attempts together."""
    assistance: dict[str, Any]
    metadata: dict[str, Any] = field(repr=False)

    @property
    def kept(self) -> bool:
        return self.path is not None

    @property
    def rate(self) -> float:
        """Demonstration seconds produced per wall second."""
        return self.duration_s / self.wall_s if self.wall_s > 0 else math.nan


def mount(T_world_wrist: np.ndarray) -> np.ndarray:
    """(3, 3) the base's mount orientation for a hand starting at ``T_world_wrist``: `R_MOUNT` turned about the
    vertical to the start's heading, so that the first hinge starts near 0 and a scripted turn of up to +-2 pi
    either way stays within its range."""
    R = T_world_wrist[:3, :3]
    v = R[:, 2] if np.hypot(R[0, 2], R[1, 2]) > 0.3 else R[:, 0]  # the fingers' heading, or the palm's
    yaw = float(np.arctan2(v[1], v[0]))
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]) @ R_MOUNT


def synth_camera(task, instance, config: SynthConfig) -> Camera:
    """The camera filming a demonstration: the task's first camera (`Task.cameras`), named ``camera`` as a
    recording's own camera is, at ``config.camera.width``."""
    cam = task.cameras(instance)[0]
    return Camera("camera", cam.T_world_cam, cam.width, cam.height, cam.fx, cam.fy, cam.cx, cam.cy
                  ).resized(config.camera.width)


def demo_filename(task: str, object: str, style: str, seed: int) -> str:
    """``<task>_<object>_<style>_<seed>.mcap``"""
    return f"{task}_{object}_{style}_{seed}.mcap"


def resolve(task: str, object: str | None, style: str | None, speed: str, config: SynthConfig):
    """(task, object name, style, speed factor) after checking every name against its registry."""
    task_obj = get_task(task)
    object_name, _ = task_obj.object_config(object)
    script = get_script(task)
    style = style or script.styles[0]
    if style not in script.styles:
        raise UnknownNameError(f"grasp style for task {task!r}", style, list(script.styles))
    if speed not in config.speeds:
        raise UnknownNameError("speed", speed, list(config.speeds))
    return task_obj, object_name, style, config.speeds[speed]


def run_attempt(task: str, *, object: str | None, style: str, seed: int, attempt: int = 0, variant: int = 0,
                speed: float = 1.0, side: str = "right", person: int | None = None, config: SynthConfig | None = None,
                host_epoch: float = 0.0, progress: Callable[[float, str], None] | None = None,
                observer: Callable[[mujoco.MjModel, mujoco.MjData, Demonstrator], None] | None = None) -> Attempt:
    """Simulate one demonstration attempt (nothing is written). ``observer(model, data, human)`` is called after
    every control step (a viewer, a debugging snapshot)."""
    config = SynthConfig() if config is None else config
    wall0 = time.perf_counter()
    scene = new_scene()
    inst = get_task(task).build(scene, object=object, seed=seed, randomize=True)
    params = HumanHandParams.from_seed(seed if person is None else person)
    # streams 0-6 as before the touch model (so a demonstration with it turned off is the one it was); 7-8 draw
    # the person's touch and the glove's flaws
    # stream 9 is the camera's clock (drawn only with the camera on)
    streams = np.random.SeedSequence([seed, attempt, 7] + ([variant] if variant else [])).spawn(10)
    rng = [np.random.default_rng(s) for s in streams]
    script = get_script(task)(inst, style, params, side, rng[0])
    plan = TouchPlan.draw(script.style, config.touch.behaviours, rng[7], palm_rest=script.palm_rest)
    T0 = script.start()
    hand = attach_human_hand(scene, params, side=side, prefix=PREFIX, pos=T0[:3, 3], quat=quat_from_matrix(mount(T0)))
    camera = synth_camera(get_task(task), inst, config) if config.camera.enabled else None
    if camera is not None:
        from t2r_toolkit.export.render import add_cameras

        add_cameras(scene, [camera])
    model = scene.compile()
    hand = hand.bind(model)
    data = mujoco.MjData(model)
    hand.set_base(data, T0)
    q_open = script.style.open
    hand.set_q(data, hand.coupled(q_open))
    hand.set_targets(data, q_open)
    mujoco.mj_forward(model, data)

    body = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, inst.object_body)
    flaws_cfg = config.touch.flaws
    reader = GloveReader(hand)
    flaws = GloveFlaws.draw(reader, flaws_cfg, rng[8], settle_s=config.rest_s) if flaws_cfg is not None else None
    glove = GloveSim(hand, config.glove_noise, rng[1], flaws=flaws, side_roll=plan.rolls_rad())
    devices = [(DeviceClock(config.hand_motion, rng[2], host_epoch), ManusSim(hand, config.hand_noise, rng[3])),
               (DeviceClock(config.glove, rng[4], host_epoch), glove),
               (DeviceClock(config.object_pose, rng[5], host_epoch),
                TrackerSim(body, config.object_noise, rng[6], inst.object.name))]
    if camera is not None:
        devices.append((DeviceClock(config.camera.clock, rng[9], host_epoch), CameraSim(model, camera,
                                                                                        config.camera.quality)))
    tracker = inst.tracker(model, hands=(PREFIX,))
    assist, assist_log = Assist(model, body, config.assist), AssistLog()
    dt_control = 1.0 / config.control_hz
    substeps = max(1, round(dt_control / model.opt.timestep))
    human = Demonstrator(hand, glove.reader, model, data, body, T_start=T0, q_start=q_open,
                         dt=substeps * model.opt.timestep, speed=speed, timing_jitter=config.timing_jitter, rng=rng[0],
                         plan=plan)
    helped = config.assist.enabled and (script.needs_assist or (attempt > 0 and config.assist.on_retry))
    frames: list[Frame] = []
    phases: list[tuple[str, float]] = []
    base_prev = None
    last_report = -math.inf
    steps = itertools.chain(human.hold(config.rest_s, phase="rest"), script.run(human))
    failure = None
    for _ in steps:
        if not phases or phases[-1][0] != human.phase:
            phases.append((human.phase, float(data.time)))
        base_prev = unwrap_angles(hand.base_q(human.T), base_prev)
        hand.set_targets(data, human.q, base=base_prev)
        goal = human.assist if helped else None
        wrench = assist.wrench(data, goal, goal is not None and human.touching())
        assist.apply(data, wrench)
        for _ in range(substeps):
            mujoco.mj_step(model, data)
            for clock, device in devices:
                while clock.due(data.time):
                    _, t_device, t_host = clock.tick()
                    frames.append(device.sample(data, t_device, t_host))
        assist_log.add(data.time, wrench)
        tracker.update(model, data, data.time)
        if observer is not None:
            observer(model, data, human)
        failure = tracker.failed()
        if failure:
            break
        if data.time > config.max_duration_s:
            failure = f"the script ran past max_duration_s = {config.max_duration_s} s"
            break
        if progress is not None and data.time - last_report >= 0.25:
            last_report = data.time
            progress(float(data.time), human.phase)
    data.xfrc_applied[:] = 0.0
    for _, device in devices:
        if isinstance(device, CameraSim):
            device.close()  # its OpenGL context (an exception before this leaves it to the process's end)
    if failure is None and human.missed:
        failure = f"the grasp was not a {style}: the {', '.join(human.missed)} never touched the object"
    elif failure is None and script.style.palm and not human.palm_touched:
        failure = f"the grasp was not a {style}: the palm never touched the object"
    touch = {"enabled": config.touch.enabled, "glove": None if flaws is None else flaws.summary(),
             "behaviour": human.touch_summary() if config.touch.behaviours is not None else None}
    return Attempt(completion=float(tracker.completion()), failure=failure, stage=tracker.stage,
                   details={k: float(v) for k, v in tracker.details().items()}, duration_s=float(data.time),
                   wall_s=time.perf_counter() - wall0, assisted=helped, frames=frames, assist=assist_log, phases=phases,
                   touch=touch, camera=camera)


def synthesize(task: str, *, object: str | None = None, style: str | None = None, seed: int = 0, variant: int = 0,
               speed: str = "normal", side: str = "right", person: int | None = None,
               config: SynthConfig | None = None, path: str | Path | None = None, host_epoch: float | None = None,
               progress: Callable[[int, float, str], None] | None = None, raise_on_failure: bool = True
               ) -> SynthResult:
    """Synthesize one kept demonstration of ``task`` (retrying up to ``config.max_attempts``) and write it to
    ``path`` (nothing is written when None). ``seed`` draws the scene and the person; ``variant`` > 0 draws
    another performance of the same person in the same scene. ``progress(attempt, t [s], phase)`` is called as
    it runs.

    Raises `SynthesisError` when no attempt completes (``raise_on_failure=False``: returns the best attempt,
    unwritten, with ``path`` None)."""
    config = SynthConfig() if config is None else config
    if side not in ("right", "left"):
        raise T2RError(f"unknown hand side {side!r}; expected 'right' or 'left'")
    _, object_name, style, factor = resolve(task, object, style, speed, config)
    host_epoch = time.time() if host_epoch is None else float(host_epoch)
    wall = 0.0
    best = None
    for attempt in range(config.max_attempts):
        report = None if progress is None else (lambda t, phase, a=attempt: progress(a + 1, t, phase))
        trial = run_attempt(task, object=object_name, style=style, seed=seed, attempt=attempt, variant=variant,
                            speed=factor,
                            side=side, person=person, config=config, host_epoch=host_epoch, progress=report)
        wall += trial.wall_s
        ok = trial.failure is None and trial.completion >= config.keep_completion
        if best is None or ok or trial.completion > best.completion:
            best, best_attempt = trial, attempt
        if ok:
            break
        why = trial.failure or f"stopped at stage {trial.stage!r}"
        more = "retrying with a new attempt seed" if attempt + 1 < config.max_attempts else "giving up"
        log.warning("%s seed %d attempt %d: %.0f %% complete (%s); %s", task, seed, attempt + 1,
                    100 * trial.completion, why, more)
    kept = best.failure is None and best.completion >= config.keep_completion
    meta = metadata(task, object_name, style, speed, factor, seed, side, person, best_attempt, best, config)
    meta["variant"] = variant
    result = SynthResult(path=None, task=task, object=object_name, style=style, speed=speed, seed=seed,
                         attempts=attempt + 1, completion=best.completion, failure=best.failure,
                         duration_s=best.duration_s, wall_s=wall, assistance=meta["assistance"], metadata=meta)
    if not kept:
        if raise_on_failure:
            raise SynthesisError(
                f"{task} ({object_name}, {style}, seed {seed}): the scripted human reached at most "
                f"{100 * best.completion:.0f} % in {attempt + 1} attempts (needs {100 * config.keep_completion:.0f} %)"
                + (f"; {best.failure}" if best.failure else ""))
        return result
    if path is not None:
        write_demo(path, best, meta, host_epoch)
        result = SynthResult(**{**result.__dict__, "path": Path(path)})
    return result


def metadata(task, object_name, style, speed, factor, seed, side, person, attempt, trial: Attempt,
             config: SynthConfig) -> dict[str, Any]:
    """The demonstration's metadata: what `t2r eval` needs to rebuild the scene, and what the human did."""
    params = HumanHandParams.from_seed(seed if person is None else person)
    return {
        "task": task, "object": object_name, "seed": seed, "randomize": True,
        "layout": f"juqiao_{side}", "hand_side": side, "style": style, "speed": speed, "speed_factor": factor,
        "person": {"seed": seed if person is None else person, **asdict(params)},
        "attempt": attempt + 1, "attempts": attempt + 1,
        "assistance": trial.assist.summary(config.assist, trial.assisted),
        "completion": trial.completion, "stage": trial.stage, "task_details": trial.details,
        "phases": [[name, round(t, 3)] for name, t in trial.phases],
        "human_touch": trial.touch,
        "synthetic": True, "generator": "t2r_toolkit.synth",
        "rates_hz": {"hand_motion": config.hand_motion.rate_hz, "glove": config.glove.rate_hz,
                     "object_pose": config.object_pose.rate_hz},
        "synth_config": config.model_dump(),
        "operator": f"simulated person {seed if person is None else person}",
        **({} if trial.camera is None else camera_metadata(trial.camera)),
    }


def camera_metadata(camera: Camera) -> dict[str, Any]:
    """``T_world_cam`` and ``camera_intrinsics`` of the recording's camera (``docs/file-format.md``)."""
    c = camera
    return {"T_world_cam": c.T_world_cam.tolist(),
            "camera_intrinsics": {"width": c.width, "height": c.height, "fx": c.fx, "fy": c.fy, "cx": c.cx, "cy": c.cy}}


def write_demo(path: str | Path, trial: Attempt, meta: dict[str, Any], host_epoch: float) -> None:
    """The attempt's frames (in host-time order) and the assistance stream, as a demonstration MCAP file."""
    from t2r_toolkit.demo.format import DemoWriter

    sources = {"HandMotionFrame": "synthetic:manus", "TaxelFrame": "synthetic:juqiao",
               "ObjectPoseFrame": "synthetic:foundationpose", "ImageFrame": "synthetic:camera"}
    assist_t = trial.assist.t
    assist_w = trial.assist.wrenches
    with DemoWriter(path, metadata=meta) as out:
        k = 0
        for frame in sorted(trial.frames, key=lambda f: f.t_host):
            while k < len(assist_t) and host_epoch + assist_t[k] <= frame.t_host:
                out.write(ASSIST_TOPIC, assist_w[k], t_host=host_epoch + assist_t[k])
                k += 1
            out.write_frame(frame, source=sources[type(frame).__name__])
        for j in range(k, len(assist_t)):
            out.write(ASSIST_TOPIC, assist_w[j], t_host=host_epoch + assist_t[j])
