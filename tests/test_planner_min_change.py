"""The planner never streams a segment whose joints change by less than MIN_CHANGE_DEG: it merges it (and
its time) into the next, so a slow Cartesian move does not make the servos pulse on tiny steps."""
from __future__ import annotations

import numpy as np
import pytest

from runtime.motion import planner
from runtime.robot import CartesianTarget, Speed

START = (0.0, 10.0, 30.0, -100.0, 0.0)


def _line(kin, offset_mm, speed_mm_s):
    start = planner.target_of(kin, START)
    end = CartesianTarget(tuple(np.add(start.position_mm, offset_mm)), start.pitch_deg, start.roll_deg)
    speed = Speed(linear_mm_s=speed_mm_s, linear_accel_mm_s2=1000.0)
    path = planner.sample_linear(start, end)
    return path, planner.plan_cartesian(kin, path, START, 30.0, speed), speed


def _steps(segments) -> np.ndarray:
    joints = np.array([START] + [s.joints_deg for s in segments])
    return np.max(np.abs(np.diff(joints, axis=0)), axis=1)


def test_slow_moves_merge_steps_under_half_a_degree(kin):
    path, segments, speed = _line(kin, (-12.0, 0.0, 0.0), 2.0)  # 12 mm at 2 mm/s: ~60 slots of 100 ms
    slots = int(planner.trapezoid_time(path.length_mm, speed.linear_mm_s, speed.linear_accel_mm_s2)
                / planner.MIN_SEGMENT_S)
    assert 1 < len(segments) < slots  # some slots were merged...
    steps = _steps(segments)
    assert np.all(steps[:-1] >= planner.MIN_CHANGE_DEG)  # ...and every streamed step but the last is big enough
    assert segments[-1].joints_deg == pytest.approx(planner.solve_path(kin, path, START)[0][-1])  # ends on target
    total = sum(s.duration_s for s in segments)  # the merged slots' time is kept, not dropped
    assert total >= slots * planner.MIN_SEGMENT_S - 1e-9


def test_without_the_rule_the_same_move_would_stream_tiny_steps(kin, monkeypatch):
    """The counterfactual: the steps merged above are really under the threshold."""
    monkeypatch.setattr(planner, "MIN_CHANGE_DEG", 0.0)
    _path, segments, _speed = _line(kin, (-12.0, 0.0, 0.0), 2.0)
    assert np.min(_steps(segments)[:-1]) < 0.5


def test_a_move_smaller_than_the_threshold_is_one_segment_to_the_end(kin):
    path, segments, _speed = _line(kin, (0.3, 0.0, 0.0), 0.5)  # 0.3 mm: under half a degree at every joint
    assert len(segments) == 1
    assert _steps(segments)[0] < planner.MIN_CHANGE_DEG
    assert segments[0].joints_deg == pytest.approx(planner.solve_path(kin, path, START)[0][-1])
    assert segments[0].duration_s >= planner.MIN_SEGMENT_S - 1e-9
