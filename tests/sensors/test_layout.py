"""Tactile layouts: the built-in Juqiao files against the vendor sheet, reductions, binarisation, robot side."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import pytest

from t2r_toolkit.errors import ConfigError, ConfigErrors
from t2r_toolkit.hands.spec import HUMAN_REGIONS, parse_hand_spec
from t2r_toolkit.plugins import _load_layout, get_plugins
from t2r_toolkit.sensors import builtin
from t2r_toolkit.sensors.layout import (
    Thresholds,
    binarize,
    calibrate_thresholds,
    find_unloaded_stretch,
    load_layout,
    parse_layout,
    recording_thresholds,
)
from t2r_toolkit.sensors.robot_tactile import (
    RobotTactileMap,
    RobotThresholds,
    align_to_hand,
    calibrate_robot_thresholds,
    robot_contacts,
    twintac_baseline,
)

LAYOUTS = Path(__file__).resolve().parents[2] / "t2r_toolkit" / "sensors" / "layouts"

# The right glove as the vendor sheet prints it (1-based slots), typed in independently of the TOML file.
SHEET_RIGHT_FINGERS = {
    "thumb": [240, 239, 238, 256, 255, 254, 16, 15, 14, 32, 31, 30],
    "index": [237, 236, 235, 253, 252, 251, 13, 12, 11, 29, 28, 27],
    "middle": [234, 233, 232, 250, 249, 248, 10, 9, 8, 26, 25, 24],
    "ring": [231, 230, 229, 247, 246, 245, 7, 6, 5, 23, 22, 21],
    "little": [228, 227, 226, 244, 243, 242, 4, 3, 2, 20, 19, 18],
}
SHEET_RIGHT_BEND = [47, 44, 41, 38, 35]
# 5 rows from the fingers towards the wrist, each listed from the thumb side.
SHEET_RIGHT_PALM = [list(range(61, 49, -1))] + [list(range(hi, hi - 15, -1)) for hi in (80, 96, 112, 128)]


def slots_of(layout, name):
    """1-based slots of a region or auxiliary set."""
    index = layout.slot_index.get(name)
    index = layout.auxiliary_index[name] if index is None else index
    return set((index + 1).tolist())


@pytest.fixture(scope="module")
def right():
    return load_layout(LAYOUTS / "juqiao_right.toml")


@pytest.fixture(scope="module")
def left():
    return load_layout(LAYOUTS / "juqiao_left.toml")


def small_layout(**overrides):
    """A 30-slot layout: T1..P4 hold slots 1-3, 4-6, ..., 25-27 (1-based)."""
    regions = {name: {"group": "fingertip" if name[0] == "T" else "palm", "slots": [3 * i + 1, 3 * i + 2, 3 * i + 3]}
               for i, name in enumerate(HUMAN_REGIONS)}
    raw = {"name": "tiny", "side": "right", "device": "test", "num_slots": 30, "full_scale_newton": 350.0,
           "groups": {"fingertip": {"threshold_counts": 4}, "palm": {"threshold_counts": 6}},
           "regions": regions, "auxiliary": {"bend": {"kind": "bend", "slots": [28, 29]}}}
    raw.update(overrides)
    return raw


# -- the built-in files ------------------------------------------------------------------------------
def test_both_builtin_layouts_load_through_the_plugin_hook():
    loaded = []
    builtin.t2r_tactile_layouts(register=lambda path: loaded.append(_load_layout(path)))
    assert [(x.name, x.aliases, x.side, x.device) for x in loaded] == [
        ("juqiao_right", ("juqiao",), "right", "juqiao"), ("juqiao_left", (), "left", "juqiao")]
    for layout in loaded:
        assert layout.region_names == HUMAN_REGIONS
        assert layout.region_groups == ("fingertip",) * 5 + ("palm",) * 4
        assert layout.num_slots == 256 and layout.full_scale_newton == 350.0


def test_every_registered_layout_and_hand_work_together():
    plugins = get_plugins()
    assert {"juqiao_right", "juqiao_left"} <= set(plugins["tactile_layouts"].names())
    assert plugins["tactile_layouts"].get("juqiao").name == "juqiao_right"
    for entry in plugins["tactile_layouts"]:
        layout = entry.value
        contact = binarize(layout, np.zeros((3, layout.num_slots), np.uint8))
        assert contact.shape == (3, 9) and not contact.any()
        for hand in plugins.hands:
            aligned = align_to_hand(contact, hand.value)
            assert aligned.shape == (3, len(hand.value.tactile_regions))


def test_hand_checked_right_slots(right):
    assert {240, 239, 238} <= slots_of(right, "T1")  # thumb tip row
    assert {237, 236, 235} <= slots_of(right, "T2")
    assert 61 in slots_of(right, "P1")  # palm row 1, thumb side
    assert 50 in slots_of(right, "P2")  # palm row 1, little side
    assert 128 in slots_of(right, "P3")  # last palm row, thumb side
    assert 114 in slots_of(right, "P4")  # last palm row, little side
    assert slots_of(right, "bend") == set(SHEET_RIGHT_BEND)


def test_every_sheet_slot_of_the_right_glove_lands_in_its_region(right):
    for i, (finger, slots) in enumerate(SHEET_RIGHT_FINGERS.items()):
        assert slots_of(right, f"T{i + 1}") == set(slots[:6])  # rows 1-2 (distal)
        assert slots_of(right, f"{finger}_proximal") == set(slots[6:])  # rows 3-4
    expected = {p: set() for p in ("P1", "P2", "P3", "P4")}
    for r, row in enumerate(SHEET_RIGHT_PALM):
        half = {12: 6, 15: 8}[len(row)]  # thumb-side taxels of the row
        for j, slot in enumerate(row):
            finger_side, thumb_side = r < 3, j < half
            expected[{(True, True): "P1", (True, False): "P2", (False, True): "P3", (False, False): "P4"}[
                finger_side, thumb_side]].add(slot)
    for name, slots in expected.items():
        assert slots_of(right, name) == slots, name


def test_declared_slot_count_matches_the_sheets_lists_not_its_162(right, left):
    for layout in (right, left):
        fingers = sum(len(slots_of(layout, n)) for n in layout.region_names[:5])
        fingers += sum(len(slots_of(layout, n)) for n in layout.auxiliary_kinds if n.endswith("_proximal"))
        palm = sum(len(slots_of(layout, n)) for n in layout.region_names[5:])
        bend = len(slots_of(layout, "bend"))
        assert (fingers, palm, bend) == (60, 72, 5)
        # The sheet says 162 real sensors but lists only these 137 slots; the other 25 are not located.
        assert fingers + palm + bend == 137


def test_no_slot_is_in_two_sets(right, left):
    for layout in (right, left):
        sets = [slots_of(layout, n) for n in (*layout.region_names, *layout.auxiliary_index)]
        union = set().union(*sets)
        assert len(union) == sum(len(s) for s in sets)
        assert min(union) >= 1 and max(union) <= 256


def test_left_glove_is_the_mirror_of_the_right(right, left):
    assert right.region_sizes() == left.region_sizes()
    assert right.region_sizes() == {"T1": 6, "T2": 6, "T3": 6, "T4": 6, "T5": 6, "P1": 22, "P2": 20, "P3": 16, "P4": 14}
    for name in (*right.region_names, *right.auxiliary_index):
        assert slots_of(left, name) == {257 - s for s in slots_of(right, name)}, name
    assert {19, 18, 17} <= slots_of(left, "T1")  # the left sheet's thumb tip row
    assert 196 in slots_of(left, "P1") and 129 in slots_of(left, "P3")  # thumb side = low end of a left row


def test_bend_sensors_never_count_as_contact(right):
    taxels = np.zeros(256, np.uint8)
    taxels[np.array(SHEET_RIGHT_BEND) - 1] = 255
    assert right.region_values(taxels).max() == 0
    assert not binarize(right, taxels).any()
    np.testing.assert_array_equal(right.auxiliary_values("bend", taxels), [255] * 5)


# -- region values ------------------------------------------------------------------------------------
def test_region_values_hand_computed():
    raw = small_layout()
    for name, reduction in zip(HUMAN_REGIONS, ["max", "mean", "sum", "top3mean", "max", "max", "mean", "sum", "max"]):
        raw["regions"][name]["reduction"] = reduction
    raw["regions"]["T4"]["slots"] = [10, 11, 12, 30]  # 4 taxels, so top3mean drops the smallest
    layout = parse_layout(raw)
    taxels = np.zeros((2, 30), np.uint8)
    taxels[0, [0, 1, 2]] = [5, 9, 1]  # T1 max -> 9
    taxels[0, [3, 4, 5]] = [3, 6, 9]  # T2 mean -> 6
    taxels[0, [6, 7, 8]] = [1, 2, 250]  # T3 sum -> 253 (no uint8 overflow)
    taxels[0, [9, 10, 11, 29]] = [2, 8, 4, 6]  # T4 top3mean -> (8 + 6 + 4) / 3
    taxels[1] = taxels[0]
    taxels[1, 1] = 20
    values = layout.region_values(taxels)
    assert values.shape == (2, 9)
    np.testing.assert_allclose(values[0], [9, 6, 253, 6, 0, 0, 0, 0, 0])
    assert values[1, 0] == 20
    np.testing.assert_allclose(layout.region_values(taxels[0]), values[0])
    baseline = np.full(30, 1.0)
    np.testing.assert_allclose(layout.region_values(taxels, baseline)[0, :4], [8, 5, 250, 5])


def test_region_values_of_10k_frames_take_milliseconds(right):
    taxels = np.random.default_rng(0).integers(0, 256, (10_000, 256), dtype=np.uint8)
    expected = np.stack([taxels[:, right.slot_index[n]].max(axis=1) for n in right.region_names], axis=1)
    np.testing.assert_array_equal(right.region_values(taxels), expected)
    start = time.perf_counter()
    right.region_values(taxels)
    assert time.perf_counter() - start < 0.2  # about 4 ms on a laptop core; generous for slow CI


# -- binarisation ---------------------------------------------------------------------------------------
def noisy_glove(rng, frames, layout):
    """An unloaded glove: a per-taxel rest level of 0-5 counts plus +-1-2 counts of noise on real taxels."""
    rest = rng.integers(0, 6, 256)
    real = np.zeros(256, bool)
    for name in (*layout.region_names, *layout.auxiliary_index):
        real[layout.slot_index.get(name, layout.auxiliary_index.get(name))] = True
    noise = np.rint(rng.normal(0, 0.7, (frames, 256)))
    return np.clip(rest + noise * real, 0, 255).astype(np.uint8)


def test_calibration_threshold_sits_above_the_noise_and_a_press_is_seen_only_where_it_is(right):
    rng = np.random.default_rng(1)
    recording = noisy_glove(rng, 600, right)
    th = calibrate_thresholds(right, recording[:200])
    assert set(th.groups) == {"fingertip", "palm"}
    quiet = right.region_values(recording[:200], th.baseline)
    assert th.groups["fingertip"] > quiet[:, :5].max() and th.groups["palm"] > quiet[:, 5:].max()
    assert th.groups["fingertip"] >= right.calibration.floor_counts
    assert not binarize(right, recording[200:], th).any()  # fresh unloaded frames: no contact anywhere

    pressed = recording[300:400].copy()
    pressed[:, 252 - 1] = 60  # index finger, row 2 -> T2
    pressed[:, 110 - 1] = 60  # palm row 4, thumb side -> P3
    contact = binarize(right, pressed, th)
    assert contact[:, [1, 7]].all()
    assert not np.delete(contact, [1, 7], axis=1).any()


def test_calibration_uses_the_per_taxel_mean_and_a_floor(right):
    flat = np.full((50, 256), 7, np.uint8)
    th = calibrate_thresholds(right, flat, margin=1.0, floor=2.5)
    np.testing.assert_array_equal(th.baseline, np.full(256, 7.0))
    assert th.groups == {"fingertip": 2.5, "palm": 2.5}  # no noise: mean + k std + margin = 1 < floor
    taxels = flat[:1].copy()
    taxels[0, 240 - 1] += 3  # 3 counts above its baseline > 2.5
    assert binarize(right, taxels, th)[0].tolist() == [True] + [False] * 8


def test_binarize_uses_per_region_overrides_and_an_explicit_baseline(right):
    taxels = np.zeros((1, 256), np.uint8)
    taxels[0, [240 - 1, 237 - 1]] = 10
    th = Thresholds(groups={"fingertip": 5, "palm": 5}, regions={"T2": 12})
    assert binarize(right, taxels, th)[0, :2].tolist() == [True, False]
    assert not binarize(right, taxels, th, baseline=np.full(256, 6.0))[0].any()
    assert binarize(right, taxels)[0, :2].tolist() == [True, True]  # file defaults: 4 counts


def test_find_unloaded_stretch_skips_a_loaded_start(right):
    rng = np.random.default_rng(2)
    recording = noisy_glove(rng, 600, right).astype(np.int16)
    recording[:150, 200:240] += 40  # the hand is still pressing during the first 1.5 s
    window = find_unloaded_stretch(recording, window=100, search=500)
    assert window.stop - window.start == 100 and window.start >= 150 and window.stop <= 500
    th = recording_thresholds(right, np.clip(recording, 0, 255).astype(np.uint8))
    assert th.groups["fingertip"] < 10  # calibrated on the quiet part, not on the press


# -- the robot side --------------------------------------------------------------------------------------
def leap_like_hand(**sensor_overrides):
    """An eight-region hand in an order unlike T1..P4, each with a real sensor."""
    regions = {
        "palm_a": ("P1", "fsr:0"), "thumb_tip": ("T1", "twintac:0"), "index_tip": ("T2", "twintac:1"),
        "palm_b": ("P2", "fsr:1"), "middle_tip": ("T3", "twintac:2"), "ring_tip": ("T4", "twintac:3"),
        "palm_c": ("P3", "fsr:2"), "palm_d": ("P4", "fsr:3"),
    }
    regions.update(sensor_overrides)
    raw = {"name": "leap_like", "side": "right", "model": "x.xml", "joints": ["j0"], "base": {"body": "palm"},
           "actuators": {"kp": 1.0},
           "tactile_regions": {n: {"geoms": ["g"], "human": h, **({"sensor": s} if s else {})}
                               for n, (h, s) in regions.items()}}
    return parse_hand_spec(raw, "leap_like.toml")


def test_align_to_hand_picks_each_regions_human_pair():
    hand = leap_like_hand()
    human = np.zeros((3, 9), bool)
    human[0, HUMAN_REGIONS.index("T1")] = True
    human[1, HUMAN_REGIONS.index("P3")] = True
    human[2, HUMAN_REGIONS.index("T5")] = True  # the little finger has no robot region: dropped
    aligned = align_to_hand(human, hand)
    assert aligned.shape == (3, 8)
    assert aligned[0].tolist() == [False, True, False, False, False, False, False, False]
    assert aligned[1].tolist() == [False, False, False, False, False, False, True, False]
    assert not aligned[2].any()


def test_twintac_baseline_is_the_mean_of_the_first_50_frames_and_fsr_threshold_is_zero():
    rng = np.random.default_rng(3)
    offsets = np.array([100.0, -20.0, 5.0, 3000.0])
    unloaded = offsets + rng.normal(0, [0.5, 2.0, 0.1, 10.0], (400, 4))
    th = calibrate_robot_thresholds(unloaded)
    np.testing.assert_allclose(th.twintac_baseline, unloaded[:50].mean(axis=0))
    np.testing.assert_allclose(twintac_baseline(unloaded), th.twintac_baseline)
    d = unloaded - unloaded[:50].mean(axis=0)
    np.testing.assert_allclose(th.twintac, d.mean(axis=0) + 4.0 * d.std(axis=0), rtol=1e-6)  # per channel
    assert th.fsr == 0.0

    th = calibrate_robot_thresholds(unloaded, k_sigma=6.0)  # far above the noise, so the check is exact

    replay = offsets + rng.normal(0, [0.5, 2.0, 0.1, 10.0], (100, 4))
    replay[40:60, 2] += 5.0  # the middle fingertip touches
    fsr = np.zeros((100, 4))
    fsr[10:20, 1] = 1  # the smallest FSR reading above zero is contact
    contact = robot_contacts(leap_like_hand(), replay, fsr, th)
    names = list(leap_like_hand().tactile_regions)
    expected = np.zeros((100, 8), bool)
    expected[40:60, names.index("middle_tip")] = True
    expected[10:20, names.index("palm_b")] = True
    np.testing.assert_array_equal(contact, expected)


def test_robot_contacts_explains_missing_sensors_and_channels():
    rmap = RobotTactileMap.from_hand(leap_like_hand())
    th = RobotThresholds(twintac=np.zeros(4), twintac_baseline=np.zeros(4))
    with pytest.raises(ValueError, match="twintac stream has shape .5, 2., i.e. 2 channels"):
        robot_contacts(rmap, np.zeros((5, 2)), np.zeros((5, 4)), th)
    with pytest.raises(ValueError, match="no fsr stream"):
        robot_contacts(rmap, np.zeros((5, 4)), None, th)
    with pytest.raises(ConfigError) as err:
        robot_contacts(leap_like_hand(palm_d=("P4", None)), np.zeros((5, 4)), np.zeros((5, 4)), th)
    assert (err.value.file, err.value.field) == ("leap_like.toml", "tactile_regions.palm_d.sensor")
    with pytest.raises(ConfigError, match="expected one of: fsr, twintac") as err:
        RobotTactileMap.from_hand(leap_like_hand(palm_d=("P4", "gelsight:0")))
    assert err.value.field == "tactile_regions.palm_d.sensor"


# -- bad files --------------------------------------------------------------------------------------------
def bad(raw, tmp_path):
    path = tmp_path / "bad_layout.toml"
    import tomli_w  # noqa: PLC0415 - only the bad-file tests write TOML

    path.write_text(tomli_w.dumps(raw))
    with pytest.raises(ConfigError) as err:
        load_layout(path)
    assert err.value.file == "bad_layout.toml"
    return err.value


def test_unknown_key_names_the_field_and_the_valid_keys(tmp_path):
    raw = small_layout()
    raw["regions"]["T2"]["reductoin"] = "mean"
    err = bad(raw, tmp_path)
    assert err.field == "regions.T2.reductoin"
    assert "expected one of: group, slots, reduction, description" in err.message
    err = bad(small_layout(thresholds={}), tmp_path)
    assert err.field == "thresholds" and "num_slots" in err.message


def test_slot_out_of_range(tmp_path):
    raw = small_layout(num_slots=256)
    raw["regions"]["T1"]["slots"] = [1, 2, 300]
    err = bad(raw, tmp_path)
    assert err.field == "regions.T1.slots[2]"
    assert "slot 300 is outside 1..256" in err.message and "1-based" in err.message


def test_slot_in_two_regions(tmp_path):
    raw = small_layout()
    raw["regions"]["P1"]["slots"] = [16, 17, 2]  # 2 belongs to T1
    err = bad(raw, tmp_path)
    assert err.field == "regions.P1.slots[2]"
    assert "slot 2 is already in regions.T1.slots[1]" in err.message


def test_missing_and_unknown_regions_and_groups(tmp_path):
    raw = small_layout()
    del raw["regions"]["P3"]
    err = bad(raw, tmp_path)
    assert err.field == "regions" and "missing semantic region(s) P3" in err.message
    raw = small_layout()
    raw["regions"]["T6"] = {"group": "fingertip", "slots": [30]}
    err = bad(raw, tmp_path)
    assert err.field == "regions.T6" and "expected one of T1, T2" in err.message
    raw = small_layout()
    raw["regions"]["T1"]["group"] = "tip"
    err = bad(raw, tmp_path)
    assert err.field == "regions.T1.group" and "declared groups: fingertip, palm" in err.message
    raw = small_layout()
    raw["regions"]["T1"]["reduction"] = "median"
    err = bad(raw, tmp_path)
    assert err.field == "regions.T1.reduction" and "'top3mean'" in err.message


def test_several_problems_are_reported_together():
    raw = small_layout()
    raw["regions"]["T1"]["slots"] = [0, 4]
    with pytest.raises(ConfigErrors) as err:
        parse_layout(raw, "x.toml")
    assert [e.field for e in err.value.errors] == ["regions.T1.slots[0]", "regions.T2.slots[0]"]
