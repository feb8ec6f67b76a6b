"""Contact metrics against hand-computed cases, and their defining properties."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from t2r_toolkit.eval.metrics import (
    ContactCounts,
    aggregate,
    contact_counts,
    evaluate_contacts,
    object_motion_error,
    onset_errors,
    onset_times,
)

E = np.array([[1, 0], [1, 1], [0, 1], [0, 0]], bool)  # evaluated (T=4, K=2)
R = np.array([[1, 0], [0, 1], [0, 0], [1, 0]], bool)  # reference


def test_counts_by_hand():
    c = contact_counts(E, R)
    # region 0: (1,1) TP, (1,0) FP, (0,0) TN, (0,1) FN ; region 1: (0,0) TN, (1,1) TP, (1,0) FP, (0,0) TN
    assert (c.tp, c.fp, c.fn, c.tn) == (2, 2, 1, 3)
    assert c.precision == pytest.approx(2 / 4)
    assert c.recall == pytest.approx(2 / 3)
    assert c.f1 == pytest.approx(4 / 7)
    assert c.fpr == pytest.approx(2 / 5)


def test_onsets_by_hand():
    t = np.array([0.0, 0.1, 0.2, 0.3])
    np.testing.assert_allclose(onset_times(E, t), [0.0, 0.1])
    np.testing.assert_allclose(onset_times(R, t), [0.0, 0.1])
    late = np.array([[0, 0], [0, 0], [1, 0], [1, 0]], bool)
    errors = onset_errors(late, R, t)
    assert errors.pairs == 1 and errors.mean_ms == pytest.approx(200.0)  # region 1 has no onset in `late`


bools = arrays(bool, st.tuples(st.integers(1, 30), st.integers(1, 9)))


@settings(max_examples=60, deadline=None)
@given(bools)
def test_a_sequence_against_itself(seq):
    c = contact_counts(seq, seq)
    assert c.fp == c.fn == 0
    if seq.any():
        assert c.f1 == 1.0 and c.precision == 1.0 and c.recall == 1.0
    t = np.arange(len(seq)) * 0.01
    assert onset_errors(seq, seq, t).mean_ms in (0.0,) or not seq.any()


@settings(max_examples=60, deadline=None)
@given(bools)
def test_fpr_of_all_zeros_is_zero(ref):
    assert contact_counts(np.zeros_like(ref), ref).fpr in (0.0,) or ref.all()


def test_onset_ignores_regions_without_onset_on_both_sides():
    t = np.arange(5) * 0.1
    e = np.zeros((5, 3), bool)
    r = np.zeros((5, 3), bool)
    e[2:, 0] = True; r[1:, 0] = True   # both onsets: counts (0.1 s)
    e[3:, 1] = True                     # only evaluated: ignored
    r[4:, 2] = True                     # only reference: ignored
    errors = onset_errors(e, r, t)
    assert errors.pairs == 1 and errors.mean_ms == pytest.approx(100.0)


def test_aggregation_pools_pairs_not_rates():
    # demo A: 1 TP of 1 frame; demo B: 1 TP, 3 FP. Pooled precision 2/5, the mean of rates would be (1 + 1/4)/2.
    a = evaluate_contacts(np.array([[1]], bool), np.array([[1]], bool), np.array([0.0]))
    b = evaluate_contacts(np.array([[1], [1], [1], [1]], bool), np.array([[1], [0], [0], [0]], bool),
                          np.arange(4) * 0.1)
    pooled = aggregate([a, b])
    assert pooled.counts == ContactCounts(tp=2, fp=3, fn=0, tn=0)
    assert pooled.counts.precision == pytest.approx(2 / 5)
    assert pooled.trajectories == 2 and pooled.onsets.pairs == 2
    row = pooled.row()
    assert row["f1_pct"] == pytest.approx(100 * 4 / 7)


def test_undefined_rates_are_nan_not_zero():
    c = contact_counts(np.zeros((3, 2), bool), np.zeros((3, 2), bool))
    assert math.isnan(c.f1) and math.isnan(c.precision) and c.fpr == 0.0


def test_shape_mismatch_is_an_error():
    with pytest.raises(ValueError, match=r"\(T, K\)"):
        contact_counts(np.zeros((3, 2), bool), np.zeros((3, 3), bool))


def test_object_motion_error_normalised_by_reference_motion():
    ref = np.zeros((3, 7)); ref[:, 3] = 1.0
    ref[:, 0] = [0.0, 0.1, 0.2]            # the reference moves 0.2 m
    poses = ref.copy(); poses[:, 1] = 0.01  # 1 cm off everywhere
    err = object_motion_error(poses, ref)
    assert err["position_mm"] == pytest.approx(10.0)
    assert err["position_pct"] == pytest.approx(5.0)
    assert err["rotation_deg"] == pytest.approx(0.0, abs=1e-6)
    turned = ref.copy(); turned[:, 3:] = [np.cos(np.pi / 4), 0, 0, np.sin(np.pi / 4)]  # 90 deg about z
    assert object_motion_error(turned, ref)["rotation_deg"] == pytest.approx(90.0)
