"""The motion gate: checks before sending, timing from the planner, stop that holds the pose."""
from __future__ import annotations

import threading
import time

import numpy as np
import pytest

from runtime.motion import MotionGate, planner
from runtime.motion.checks import pose_problems
from runtime.robot import CartesianTarget, Clock, MotionRefused, Speed, Stopped, VirtualClock


class RecordingDriver:
    """Records what reaches the servo layer (the gate's only way out)."""

    def __init__(self):
        self.moves = []

    def move(self, joints_deg, gripper_deg, duration_ms):
        self.moves.append((tuple(joints_deg), gripper_deg, duration_ms))

    def read_joints(self):
        raise AssertionError("the gate estimates the pose; it must not need a bus read")

    def set_led(self, rgb): pass

    def buzzer(self, n): pass

    def torque(self, on): pass


@pytest.fixture
def gate(kin):
    return MotionGate(kin, RecordingDriver(), VirtualClock())


def test_joint_move_is_one_segment_timed_by_trapezoid(gate, kin):
    speed = Speed(joint_deg_s=60, joint_accel_deg_s2=120)
    t0 = gate.clock.now()
    gate.move_joints([30, 0, 0, -90, 0], speed)
    assert len(gate.driver.moves) == 1
    joints, _, ms = gate.driver.moves[0]
    assert joints == (30, 0, 0, -90, 0)
    # 30 deg at 60 deg/s with 120 deg/s^2: ramp 0.5 s covers 15 deg, so 30 deg is a full trapezoid, 1.0 s
    assert ms == 1000 and gate.clock.now() - t0 == pytest.approx(1.0)
    assert np.allclose(gate.joints(), [30, 0, 0, -90, 0])


def test_out_of_limit_and_below_table_are_refused_and_never_sent(gate):
    with pytest.raises(MotionRefused, match="joint1"):
        gate.move_joints([95, 0, 0, -90, 0], Speed())
    below = [0, 90, 60, -60, 0]
    assert "below the table" in pose_problems(gate.kin, below)[0]
    with pytest.raises(MotionRefused, match="table|base"):
        gate.move_joints(below, Speed())
    assert gate.driver.moves == []


def test_path_through_the_table_is_refused_even_if_ends_are_fine(kin, model):
    from runtime.motion.checks import joint_path_problems
    rng = np.random.default_rng(3)
    lo, hi = np.array(model.lower_deg), np.array(model.upper_deg)
    for _ in range(20000):  # find two safe poses whose straight joint move dips below the table
        start, end = rng.uniform(lo, hi), rng.uniform(lo, hi)
        if not pose_problems(kin, start) and not pose_problems(kin, end) and joint_path_problems(kin, start, end):
            break
    else:
        pytest.fail("no such pair found")
    g = MotionGate(kin, RecordingDriver(), VirtualClock(), start_joints=start)
    with pytest.raises(MotionRefused, match="on the way"):
        g.move_joints(end, Speed())
    assert g.driver.moves == []


def work_pose(kin):
    """A pose in the middle of the workspace: tool at (150, 0, 60) mm, pointing straight down."""
    return kin.ik((150, 0, 60), 90, 0).valid[0].joints_deg


def test_linear_move_keeps_the_tool_on_the_line(gate, kin):
    gate.move_joints(work_pose(kin), Speed())
    start = planner.target_of(kin, gate.joints())
    end = CartesianTarget((start.position_mm[0], 40.0, start.position_mm[2]), start.pitch_deg, start.roll_deg)
    gate.driver.moves.clear()
    gate.move_linear(end, Speed(linear_mm_s=50, linear_accel_mm_s2=500))
    segs = gate.driver.moves
    assert len(segs) > 3 and all(ms >= 100 for _, _, ms in segs)
    p0, p1 = np.array(start.position_mm), np.array(end.position_mm)
    for joints, _, _ in segs:
        p = kin.fk(joints)[:3, 3]
        # distance from the line through p0 and p1
        d = np.linalg.norm(np.cross(p - p0, p1 - p0)) / np.linalg.norm(p1 - p0)
        assert d < 1e-6
    assert np.allclose(kin.fk(segs[-1][0])[:3, 3], p1, atol=1e-6)


def test_circular_move_passes_near_the_via_point(gate, kin):
    gate.move_joints(work_pose(kin), Speed())
    s = planner.target_of(kin, gate.joints())
    x, y, z = s.position_mm
    via = CartesianTarget((x - 10, y + 10, z), s.pitch_deg, s.roll_deg)
    end = CartesianTarget((x - 20, y, z), s.pitch_deg, s.roll_deg)
    gate.move_circular(via, end, Speed(linear_mm_s=20))
    pts = np.array([kin.fk(j)[:3, 3] for j, _, _ in gate.driver.moves[1:]])
    centre = np.array([x - 10, y, z])
    assert np.allclose(np.linalg.norm(pts - centre, axis=1), 10, atol=1e-6)
    assert np.min(np.linalg.norm(pts - via.position_mm, axis=1)) < 3.0


def test_unreachable_linear_move_is_refused_before_any_byte(gate):
    gate.driver.moves.clear()
    with pytest.raises(MotionRefused, match="unreachable"):
        gate.move_linear(CartesianTarget((400, 0, 100), 0, 0), Speed())
    assert gate.driver.moves == []


def test_gripper_range(gate, model):
    gate.grip(model.gripper.closed_deg)
    assert gate.driver.moves[-1][1] == model.gripper.closed_deg
    with pytest.raises(MotionRefused):
        gate.grip(200)


def test_stop_holds_the_pose_within_100_ms(kin):
    driver = RecordingDriver()
    gate = MotionGate(kin, driver, Clock())
    errors = []

    def move():
        try:
            gate.move_joints([80, 0, 0, -90, 0], Speed(joint_deg_s=40, joint_accel_deg_s2=1000))
        except Stopped as exc:
            errors.append(exc)

    worker = threading.Thread(target=move)
    worker.start()
    time.sleep(0.3)
    requested = time.monotonic()
    gate.stop()
    worker.join(1.0)
    held = time.monotonic()
    assert errors and not worker.is_alive()
    assert held - requested < 0.1
    hold_joints, _, hold_ms = driver.moves[-1]
    assert hold_ms <= 50 and 5 < hold_joints[0] < 40  # somewhere along the way, not the target
    with pytest.raises(Stopped):
        gate.move_joints([0, 0, 0, -90, 0], Speed())
    gate.resume()
    gate.move_joints([0, 0, 0, -90, 0], Speed(joint_deg_s=1000, joint_accel_deg_s2=1e5))


def test_manual_mode_caps_tool_speed(gate, kin, model):
    gate.manual = True
    gate.move_joints([0, 60, 0, -60, 0], Speed(joint_deg_s=1000, joint_accel_deg_s2=1e6))
    joints, _, ms = gate.driver.moves[-1]
    length = planner._tool_path_length(kin, model.home_deg, joints)
    assert length / (ms / 1000.0) <= model.manual_tool_speed_mm_s + 1e-6
