"""Observations binned one per drone per step: the reading at time k, the moves after it."""

from __future__ import annotations

import pytest

from mission_service.runs.steps import StepBinner


def test_each_drone_measures_once_a_step_at_its_position_at_time_k() -> None:
    binner = StepBinner(lag_s=2.0)
    for i in range(1, 8):  # drone 0 at x = 10 t, a reading every half second, off the step times
        t = 0.25 + 0.5 * i
        binner.add(0, t, (10.0 * t, 5.0), 0.8 if i % 2 else 0.6)
    steps = [binner.close_next(now_s=4.5, expecting=[0]) for _ in range(4)]
    assert [s.index for s in steps[:3]] == [1, 2, 3] and steps[3] is None  # step 4 waits for a reading past 4
    for step in steps[:3]:
        (x, y), m = step.measurements[0]
        assert (x, y) == pytest.approx((10.0 * step.index, 5.0))
        assert m in (0.6, 0.8)


def test_a_step_waits_for_the_drones_expected_until_its_lag_is_up() -> None:
    binner = StepBinner(lag_s=1.0)
    binner.add(0, 0.9, (1.0, 0.0), 1.0)
    binner.add(0, 1.2, (2.0, 0.0), 1.0)
    assert binner.close_next(now_s=1.5, expecting=[0, 1]) is None  # drone 1 may still report
    step = binner.close_next(now_s=2.0, expecting=[0, 1])
    assert step.index == 1 and set(step.measurements) == {0}
    binner.add(1, 0.95, (3.0, 3.0), 1.0)  # too late: step 1 is closed, nothing open wants it
    assert binner.late == 1


def test_readings_on_one_side_only_count_within_a_step() -> None:
    binner = StepBinner(lag_s=0.5)
    binner.add(3, 1.8, (4.0, 4.0), 0.5)  # lost after this one
    first, second = binner.close_next(now_s=9.0, expecting=[]), binner.close_next(now_s=9.0, expecting=[])
    assert first.measurements == {3: ((4.0, 4.0), 0.5)}  # 0.8 s before step 2... and after step 1
    assert second.measurements == {3: ((4.0, 4.0), 0.5)}
    assert binner.close_next(now_s=9.0, expecting=[]).measurements == {}  # step 3: 1.2 s away


def test_target_moves_go_with_their_step_and_late_ones_with_the_next() -> None:
    binner = StepBinner(lag_s=0.5)
    binner.add_move(0.7, 2, (5.0, 5.0))
    binner.add_move(1.0, 4, (6.0, 6.0))
    binner.add_move(1.1, 2, (7.0, 7.0))
    assert binner.close_next(now_s=1.6, expecting=[]).moves == [(2, (5.0, 5.0)), (4, (6.0, 6.0))]
    binner.add_move(0.2, 1, (1.0, 1.0))  # arrived after step 1 closed
    assert binner.close_next(now_s=2.6, expecting=[]).moves == [(2, (7.0, 7.0)), (1, (1.0, 1.0))]


def test_a_resumed_run_starts_at_its_next_step() -> None:
    binner = StepBinner(lag_s=0.5, first=31)
    binner.add(0, 29.5, (0.0, 0.0), 1.0)
    assert binner.late == 1
    assert binner.close_next(now_s=30.9, expecting=[]) is None
    assert binner.close_next(now_s=31.6, expecting=[]).index == 31
