"""The guided-to-free curriculum's state transitions, per demonstration."""

from __future__ import annotations

import numpy as np
import pytest

from t2r_toolkit.errors import T2RError
from t2r_toolkit.teacher.config import CurriculumConfig
from t2r_toolkit.teacher.curriculum import GuidedToFree

CFG = CurriculumConfig(initial=0.1, step=0.2, success_rate=0.75, window=4)


def test_starts_guided_after_the_initial_prefix():
    cur = GuidedToFree([101, 51], CFG)
    assert cur.free_until.tolist() == [10, 5]
    assert cur.guided(np.array([0, 0, 1, 1]), np.array([10, 11, 5, 6])).tolist() == [False, True, False, True]
    assert not cur.done


def test_advances_only_on_a_full_window_of_mostly_controlled_segments():
    cur = GuidedToFree([101, 51], CFG)
    assert cur.record([0, 0, 0], [True, True, True]) == []          # window not full yet
    assert cur.record([0], [False]) == [0]                            # full: 3/4 = 0.75 >= 0.75, advance
    assert cur.free_until[0] == 10 + 20 and cur.free_until[1] == 5      # only demo 0 moved, by 20 % of 100 frames
    assert cur.advances == 1
    assert cur.record([0, 0, 0, 0], [True, False, False, True]) == []  # 2/4 < 0.75: stays
    assert cur.free_until[0] == 30
    assert cur.record([0], [True]) == [] and cur.record([0], [True]) == [0]  # the window slides: T F T T ... T T
    assert cur.free_until[0] == 50


def test_reaches_the_whole_trajectory_and_stops_there():
    cur = GuidedToFree([11], CurriculumConfig(initial=0.5, step=0.3, success_rate=1.0, window=1))
    assert cur.free_until[0] == 5
    cur.record([0], [True])
    assert cur.free_until[0] == 8
    cur.record([0], [True])
    assert cur.free_until[0] == 10 and cur.done      # clipped at T - 1
    assert cur.record([0], [True]) == [] and cur.free_until[0] == 10
    assert not cur.guided(np.array([0]), np.array([10]))[0]


def test_disabled_is_free_everywhere_and_never_moves():
    cur = GuidedToFree([30, 40], CurriculumConfig(enabled=False))
    assert cur.done and cur.free_until.tolist() == [29, 39]
    assert cur.record([0, 1], [True, True]) == []
    assert not cur.guided(np.array([0, 1]), np.array([29, 39])).any()


def test_state_round_trip_and_mismatch():
    cur = GuidedToFree([101, 51], CFG)
    cur.record([0, 0, 0, 0, 1], [True] * 5)
    other = GuidedToFree([101, 51], CFG)
    other.load_state_dict(cur.state_dict())
    assert other.free_until.tolist() == cur.free_until.tolist() and other.advances == 1
    assert np.array_equal(other.success_rates(), cur.success_rates(), equal_nan=True)
    with pytest.raises(T2RError, match="demonstrations of"):
        GuidedToFree([100], CFG).load_state_dict(cur.state_dict())
    with pytest.raises(T2RError, match="at least 2 frames"):
        GuidedToFree([1], CFG)
