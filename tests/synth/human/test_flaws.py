"""A real glove's flaws (`GloveFlaws`): each one alone, on a glove at rest or loaded by hand-made forces."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from t2r_toolkit.synth.config import GloveFlawsConfig
from t2r_toolkit.synth.human import FINGERS, GloveNoise, GloveReader, build_human_hand
from t2r_toolkit.synth.human.flaws import GloveFlaws, neighbour_matrix

OFF = GloveFlawsConfig(noise_spread=0.0, drift_counts_per_s=0.0, activation_force_n=0.0, gain_spread=0.0,
                       crosstalk=0.0, settle_offset_counts=0.0, flex_counts_per_rad=0.0)
"""Every flaw at zero: the glove reads baseline + force / newton_per_count."""


@pytest.fixture(scope="module")
def reader():
    _, hand = build_human_hand()
    return GloveReader(hand)


def _flaws(reader, **changes) -> GloveFlaws:
    return GloveFlaws.draw(reader, OFF.model_copy(update=changes), np.random.default_rng(3), settle_s=1.2)


def _read(reader, flaws, force, t=0.0, flexion=None, noise=None):
    flexion = np.zeros(5) if flexion is None else flexion
    noise = GloveNoise(np.full(reader.num_slots, 2.0) * reader.real, 0.0, reader.real) if noise is None else noise
    return flaws.counts(force, t, flexion, np.random.default_rng(0), noise,
                        newton_per_count=reader.sensing.newton_per_count)


def _slot(reader, part, row, col) -> int:
    return next(t.slot - 1 for t in reader.hand.taxels if (t.part, t.row, t.col) == (part, row, col))


def test_all_flaws_off_is_the_ideal_reading(reader):
    force = np.zeros(reader.num_slots)
    i = _slot(reader, "index", 1, 2)
    force[i] = 0.4
    counts = _read(reader, _flaws(reader), force)
    assert counts[i] == pytest.approx(2.0 + 0.4 / reader.sensing.newton_per_count)
    assert np.all(counts[reader.slot_index] >= 2.0) and np.all(counts[reader.bend_index] == 0.0)


def test_a_light_contact_below_a_taxels_activation_is_missed(reader):
    flaws = _flaws(reader, activation_force_n=0.3)
    i = _slot(reader, "index", 1, 2)
    act = flaws.activation[i]
    assert 0.15 <= act <= 0.45
    force = np.zeros(reader.num_slots)
    force[i] = 0.9 * act
    assert _read(reader, flaws, force)[i] == 2.0  # nothing above the rest level
    force[i] = 1.1 * act
    assert _read(reader, flaws, force)[i] > 2.0 + 0.9 * act / reader.sensing.newton_per_count


def test_each_taxel_has_its_own_gain(reader):
    flaws = _flaws(reader, gain_spread=0.3)
    force = np.zeros(reader.num_slots)
    force[reader.slot_index] = 0.2
    counts = _read(reader, flaws, force)[reader.slot_index] - 2.0
    np.testing.assert_allclose(counts, flaws.gain[reader.slot_index] * 0.2 / reader.sensing.newton_per_count)
    assert counts.std() / counts.mean() == pytest.approx(0.3, abs=0.08)  # log-normal spread of 0.3


def test_the_rest_level_drifts_and_settles_after_the_rest(reader):
    flaws = _flaws(reader, drift_counts_per_s=0.3, settle_offset_counts=1.5)
    p = reader.slot_index
    zero = np.zeros(reader.num_slots)
    assert 1.2 <= flaws.settle_s <= 1.5
    at0 = _read(reader, flaws, zero, t=0.0)
    before = _read(reader, flaws, zero, t=flaws.settle_s - 1e-3)
    after = _read(reader, flaws, zero, t=10.0)
    np.testing.assert_allclose(before[p] - at0[p], flaws.drift[p] * (flaws.settle_s - 1e-3))
    np.testing.assert_allclose(after[p] - at0[p], flaws.drift[p] * 10.0 + flaws.settle_offset[p])
    assert np.abs(flaws.drift[p]).max() <= 0.3 and np.abs(flaws.drift[p]).max() > 0.25
    assert np.abs(after[p] - at0[p]).max() > 3.0  # several counts after a demonstration's length


def test_cross_talk_reaches_the_grid_neighbours_only(reader):
    flaws = _flaws(reader, crosstalk=0.12)
    i = _slot(reader, "index", 2, 2)
    force = np.zeros(reader.num_slots)
    force[i] = 0.4
    counts = _read(reader, flaws, force) - 2.0 * reader.real
    loaded = 0.4 / reader.sensing.newton_per_count
    near = [_slot(reader, "index", r, c) for r, c in ((1, 2), (3, 2), (2, 1), (2, 3))]
    np.testing.assert_allclose(counts[near], 0.12 * loaded)
    others = np.setdiff1d(reader.slot_index, near + [i])
    assert np.all(counts[others] == 0.0) and counts[i] == pytest.approx(loaded)
    m = neighbour_matrix(reader)
    assert np.array_equal(m, m.T) and m.sum(axis=1).max() == 4  # symmetric, at most 4 neighbours


def test_a_bent_finger_reads_on_its_own_taxels(reader):
    flaws = _flaws(reader, flex_counts_per_rad=0.8)
    zero = np.zeros(reader.num_slots)
    flexion = np.zeros(5)
    flexion[FINGERS.index("ring")] = 2.5
    delta = _read(reader, flaws, zero, flexion=flexion) - _read(reader, flaws, zero)
    ring = [t.slot - 1 for t in reader.hand.taxels if t.part == "ring"]
    rest = np.setdiff1d(reader.slot_index, ring)
    np.testing.assert_allclose(delta[ring], 2.0)
    assert np.all(delta[rest] == 0.0)


def test_some_taxels_flicker_more_than_others(reader):
    flaws = _flaws(reader, noise_spread=0.5)
    noise = GloveNoise(np.full(reader.num_slots, 10.0) * reader.real, 1.0, reader.real)
    rng = np.random.default_rng(1)
    zero = np.zeros(reader.num_slots)
    rows = np.stack([flaws.counts(zero, 0.0, np.zeros(5), rng, noise, newton_per_count=0.04) for _ in range(3000)])
    p = reader.slot_index
    np.testing.assert_allclose(rows[:, p].std(0), flaws.noise_scale[p], rtol=0.1)
    assert flaws.noise_scale[p].min() < 0.6 and flaws.noise_scale[p].max() > 1.4


def test_the_summary_names_the_drawn_ranges(reader):
    flaws = GloveFlaws.draw(reader, GloveFlawsConfig(), np.random.default_rng(0), settle_s=1.2)
    s = flaws.summary()
    assert s["taxels"] == 132 and s["crosstalk"] == GloveFlawsConfig().crosstalk
    assert s["drift_counts_per_s"][0] < 0 < s["drift_counts_per_s"][1]
    again = GloveFlaws.draw(reader, GloveFlawsConfig(), np.random.default_rng(0), settle_s=1.2)
    assert all(np.array_equal(getattr(flaws, f.name), getattr(again, f.name)) for f in dataclasses.fields(flaws))
