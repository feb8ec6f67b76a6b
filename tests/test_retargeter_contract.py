"""The retargeter contract: a plugin's retargeter that asks for the human's touch, the object's geometry and pose and
a history gets exactly that, in `t2r eval` and in `t2r collect`, through the registry alone."""

from __future__ import annotations

import json

import numpy as np
import pytest

from t2r_toolkit.errors import T2RError
from t2r_toolkit.plugins import get_plugins
from tests.conftest import make_plugin_dist

PROBE = """
    import json, os
    from dataclasses import replace

    import numpy as np

    from t2r_toolkit import hookimpl
    from t2r_toolkit.retarget.contract import Needs, RetargeterType
    from t2r_toolkit.retarget.kinematic import KinematicRetargeter

    NEEDS = Needs(object_pose=True, object_geometry=True, human_touch=True, history=3)


    class Probe:
        needs = NEEDS

        def __init__(self, spec, geometry):
            self.spec, self.inner = spec, KinematicRetargeter(spec)
            self.points = geometry.surface_points(64)
            self.log = open(os.environ["T2R_PROBE_LOG"], "a")
            self.log.write(json.dumps({"geometry": geometry.name, "points": self.points.shape[0]}) + "\\n")

        def reset(self):
            self.inner.reset()

        def push(self, obs):
            self.log.write(json.dumps({
                "t": obs.t, "pose": None if obs.object_pose is None else list(obs.object_pose),
                "touch": None if obs.touch is None else [bool(x) for x in obs.touch],
                "history": [h.t for h in obs.history]}) + "\\n")
            self.log.flush()
            return self.inner.push(replace(obs, object_pose=None, touch=None, history=()))


    @hookimpl
    def t2r_retargeters(register):
        register("probe", RetargeterType(lambda spec, *, argument, geometry: Probe(spec, geometry), NEEDS,
                                         "records what it is given"))
"""


@pytest.fixture
def probe(plugin_path, tmp_path, monkeypatch):
    make_plugin_dist(plugin_path, "t2r-probe", "probe", "probe_retargeter", PROBE)
    log = tmp_path / "probe.jsonl"
    monkeypatch.setenv("T2R_PROBE_LOG", str(log))
    get_plugins(reload=True)
    yield log
    monkeypatch.undo()
    get_plugins(reload=True)


@pytest.fixture(scope="module")
def pick_demo(tmp_path_factory):
    from t2r_toolkit.synth import synthesize

    path = tmp_path_factory.mktemp("demos") / "pick.mcap"
    synthesize("pick", object="cube", style="pinch", seed=1, path=path)
    return path


def _records(log):
    lines = [json.loads(line) for line in log.read_text().splitlines()]
    return lines[0], lines[1:]


def _check(header, ticks, regions):
    assert header == {"geometry": "cube", "points": 64}
    assert len(ticks) > 30
    assert all(len(r["pose"]) == 7 for r in ticks)
    assert all(r["touch"] is None or len(r["touch"]) == regions for r in ticks)
    assert any(r["touch"] and any(r["touch"]) for r in ticks)  # the human touched the cube
    # the history: the last 3 observations of the stream, oldest first, this one last (live, a frame that arrives
    # while the retargeter is busy is in the history without being pushed itself)
    lengths = [len(r["history"]) for r in ticks]
    assert lengths[0] == 1 and lengths == sorted(lengths) and lengths[-1] == 3
    assert all(r["history"][-1] == r["t"] and r["history"] == sorted(r["history"]) for r in ticks)


def test_eval_gives_a_plugin_retargeter_touch_geometry_pose_and_history(probe, pick_demo):
    from t2r_toolkit.cli import main

    assert main(["eval", str(pick_demo), "--hand", "leap", "--retargeter", "probe", "--mode", "free"]) == 0
    header, ticks = _records(probe)
    _check(header, ticks, regions=8)


def test_collect_gives_a_plugin_retargeter_the_same(probe, pick_demo, tmp_path):
    from t2r_toolkit.collect import CollectOptions, Collector

    opt = CollectOptions(hands=("leap",), sources=(f"replay:{pick_demo}",), out=tmp_path / "out", duration=6.0,
                         episodes=1, retargeter="probe")
    Collector(opt).run()
    header, ticks = _records(probe)
    _check(header, ticks, regions=8)


def test_names_resolve_with_one_spelling_and_clear_errors():
    from t2r_toolkit.retarget.registry import build_retargeter, retargeter_names, retargeter_type

    spec = get_plugins().hands.get("leap")
    assert {"kinematic", "kinematic:contact", "teacher:RUN"} <= set(retargeter_names())
    assert retargeter_type("teacher:runs/pick/model_10.pt")[1] == "runs/pick/model_10.pt"
    with pytest.raises(T2RError, match="no retargeter named 'kinematc'; registered: kinematic"):
        retargeter_type("kinematc")
    with pytest.raises(T2RError, match="takes an argument: teacher:RUN"):
        retargeter_type("teacher")
    with pytest.raises(T2RError, match="takes no argument"):
        retargeter_type("kinematic:fast")
    with pytest.raises(T2RError, match="needs the object's geometry"):
        build_retargeter("kinematic:contact", spec)
    with pytest.raises(T2RError, match="offline only.*kinematic, kinematic:contact"):
        build_retargeter("teacher:runs/x", spec, live=True)


def test_object_geometry_samples_points_on_the_object_surface():
    import mujoco

    from t2r_toolkit.sim.objects import ObjectGeometry

    scene = mujoco.MjSpec()
    scene.worldbody.add_body(name="obj").add_geom(type=mujoco.mjtGeom.mjGEOM_BOX, size=[0.03, 0.02, 0.01])
    points = ObjectGeometry.from_spec("box", scene).surface_points(500, seed=1)
    assert points.shape == (500, 3)
    outside = np.abs(points) / np.array([0.03, 0.02, 0.01])
    np.testing.assert_allclose(outside.max(axis=1), 1.0, atol=1e-6)  # every point on a face
