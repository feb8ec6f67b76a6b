"""The human touch model of the synthetic demonstrator: a glove with a real one's flaws and a person's own ways of
touching (side contacts, a finger resting near the object, the palm laid on it); recorded, and switched off."""

from __future__ import annotations

import numpy as np
import pytest

from t2r_toolkit.demo.reader import read_demo
from t2r_toolkit.errors import ConfigError
from t2r_toolkit.sensors.touch import human_touch
from t2r_toolkit.synth import SynthConfig, load_synth_config, synthesize
from t2r_toolkit.synth.behaviour import RestingFinger
from t2r_toolkit.synth.human import FINGERS
from t2r_toolkit.synth.runner import run_attempt

EPOCH = 1_700_000_000.0
NONE = {"side_contact_probability": 0.0, "resting_finger_probability": 0.0, "palm_rest_probability": 0.0}


def only(**behaviour) -> SynthConfig:
    """The glove's flaws off and only the given behaviours (their probabilities set to 1)."""
    return SynthConfig.model_validate({"touch": {"glove": {"enabled": False}, "behaviour": {**NONE, **behaviour}}})


OFF = SynthConfig.model_validate({"touch": {"enabled": False}})


def _demo(tmp_path, name, config, seed=2, task="pick", obj="cube", style="pinch"):
    r = synthesize(task, object=obj, style=style, seed=seed, config=config, path=tmp_path / f"{name}.mcap",
                   host_epoch=EPOCH)
    return r, read_demo(r.path)


@pytest.fixture(scope="module")
def off_demo(tmp_path_factory):
    return _demo(tmp_path_factory.mktemp("off"), "off", OFF)


def test_the_touch_model_is_in_the_metadata_and_turns_off(off_demo, tmp_path):
    r, demo = _demo(tmp_path, "on", SynthConfig())
    touch = demo.metadata["human_touch"]
    assert touch["enabled"] is True and touch["glove"]["taxels"] == 132
    assert set(touch["behaviour"]) >= {"side_contact_deg", "resting_finger", "resting_gap_mm", "palm_rest"}
    assert demo.metadata["synth_config"]["touch"]["glove"]["crosstalk"] == SynthConfig().touch.glove.crosstalk
    assert r.kept and r.completion >= 0.9
    off = off_demo[1]
    assert off.metadata["human_touch"] == {"enabled": False, "glove": None, "behaviour": None}
    assert not np.array_equal(demo["/human/taxels"].data, off["/human/taxels"].data)
    both_off = SynthConfig.model_validate({"touch": {"glove": {"enabled": False}, "behaviour": {"enabled": False}}})
    _, again = _demo(tmp_path, "both_off", both_off)
    np.testing.assert_array_equal(again["/human/taxels"].data, off["/human/taxels"].data)  # one switch or two
    np.testing.assert_array_equal(again["/object/pose"].data, off["/object/pose"].data)


def test_the_glove_flaws_change_the_reading_not_the_physics(off_demo, tmp_path):
    flawed = SynthConfig.model_validate({"touch": {"behaviour": {"enabled": False}}})
    _, demo = _demo(tmp_path, "flawed", flawed)
    off = off_demo[1]
    np.testing.assert_array_equal(demo["/object/pose"].data, off["/object/pose"].data)
    a, b = demo["/human/taxels"].data.astype(int), off["/human/taxels"].data.astype(int)
    assert np.abs(a - b).max() > 3
    touch = human_touch(demo)
    assert touch.source.startswith("calibrated")  # the rest is still an unloaded stretch to calibrate on


def test_side_contacts_are_the_same_grasp_read_from_the_side(off_demo, tmp_path):
    """The thumb and the index touch with their sides: the physics is the pad grasp's, the glove feels far less."""
    _, demo = _demo(tmp_path, "side", only(side_contact_probability=1.0, side_roll_deg=(85.0, 90.0)))
    rolls = demo.metadata["human_touch"]["behaviour"]["side_contact_deg"]
    assert set(rolls) == {"thumb", "index"} and all(85.0 <= abs(v) <= 90.0 for v in rolls.values())
    off = off_demo[1]
    np.testing.assert_array_equal(demo["/object/pose"].data, off["/object/pose"].data)
    side, pad = human_touch(demo).contact.mean(axis=0), human_touch(off).contact.mean(axis=0)
    assert pad[0] > 0.2 and pad[1] > 0.2
    assert side[0] < 0.5 * pad[0] and side[1] < 0.5 * pad[1]


def test_a_resting_finger_curls_close_to_the_object_without_touching_it(tmp_path):
    def distances(config):
        out = {"d": [], "felt": 0.0}

        def observe(model, data, human):
            if "finger" not in out:
                out["finger"] = RestingFinger(model, human.hand, "middle", 0.005, human.object_body)
            if human.phase in ("lift", "carry"):
                out["d"].append(out["finger"].distance(data))
                on_object = human.object_forces()  # [N] per hand body: palm, thumb x3, index x3, middle x3, ...
                out["felt"] = max(out["felt"], float(on_object[7:10].sum()))

        attempt = run_attempt("pick", object="cube", style="pinch", seed=2, config=config, observer=observe)
        return attempt, np.array(out["d"]), out["felt"]

    attempt, resting, felt = distances(only(resting_finger_probability=1.0, resting_gap_m=(0.005, 0.005)))
    behaviour = attempt.touch["behaviour"]
    assert behaviour["resting_finger"] == "middle" and behaviour["resting_gap_mm"] == 5.0
    assert behaviour["resting"]["touched"] is False and behaviour["resting"]["closest_mm"] > 2.0
    assert attempt.completion >= 0.9 and attempt.failure is None
    tucked = distances(OFF)[1]
    assert np.median(resting) < 0.0065 and np.median(tucked) > np.median(resting) + 0.002
    assert resting.min() > 0.0 and felt == 0.0  # never touching the object


def test_the_palm_rests_on_the_object_after_letting_go(off_demo, tmp_path):
    r, demo = _demo(tmp_path, "palm", only(palm_rest_probability=1.0))
    palm = demo.metadata["human_touch"]["behaviour"]["palm"]
    assert palm["touched"] and palm["palm_force_n"] + palm["thenar_force_n"] >= 1.0
    assert r.kept and r.completion >= 0.9
    phases = {name: t for name, t in demo.metadata["phases"]}
    touch = human_touch(demo)
    t = touch.t - demo["/human/taxels"].t[0]
    on_palm = touch.contact[:, 5:].any(axis=1)
    assert on_palm[t >= phases["palm rest"]].sum() >= 20  # a fifth of a second at least, at 100 Hz
    assert not on_palm[t < phases["palm rest"]].any()
    assert not human_touch(off_demo[1]).contact[:, 5:].any()


def test_touch_settings_are_validated_with_the_field(tmp_path):
    bad = tmp_path / "synth.toml"
    bad.write_text("[touch.behaviour]\nresting_gap_m = [0.012, 0.003]\n")
    with pytest.raises(ConfigError, match=r"synth.toml: touch.behaviour: .*resting_gap_m: the range \(0.012, 0.003\)"):
        load_synth_config(bad)
    bad.write_text("[touch.glove]\ndrift = 1.0\n")
    with pytest.raises(ConfigError, match=r"touch.glove.drift: unknown key; expected one of: enabled, noise_spread"):
        load_synth_config(bad)
    bad.write_text("[touch]\nenabled = false\n")
    cfg = load_synth_config(bad)
    assert cfg.touch.flaws is None and cfg.touch.behaviours is None and cfg.touch.glove.enabled
    assert FINGERS[0] == "thumb"
