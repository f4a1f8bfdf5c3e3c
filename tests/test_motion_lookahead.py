"""Runs of linear moves planned at once (runtime.motion.lookahead) are the gate's own plans, bit for bit.

The preview plans a run of MOVLs in one go; the robot plans each move when it gets there. These tests run
the same programs and the same moves both ways and compare every command the servos get, and check that a
move the gate refuses is refused with the same message at the same place.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from runtime import interpreter
from runtime.motion import checks, lookahead, planner
from runtime.motion.gate import MotionGate
from runtime.motion.trajectory import RecordingDriver, simulate
from runtime.rasm.assembler import assemble
from runtime.rasm.binary import load_program
from runtime.robot import CartesianTarget, MotionRefused, Speed, VirtualClock

ENGINES = ["python", "native"]


def program_of(source: str, model):
    return load_program(assemble(source, model, filename="t.rasm", source_name="t.rasm").to_bytes(), model)


def drawing(kin, strokes: int = 6, pieces: int = 60, z: float = 40.0) -> str:
    """Strokes of 1 mm MoveL pieces on a circle at pen height, lifted between strokes (as a RoboDK drawing)."""
    lines = ["SPEED 60, 240, 40, 200", "MOVJ J(0, 30, 40, -70, 0)"]
    for k in range(strokes):
        centre, radius = np.array([135.0 + k, 8.0 * math.sin(k), z]), 8.0 + k
        t = np.arange(pieces + 1) / radius + 0.5 * k
        points = centre + np.column_stack([radius * np.cos(t), radius * np.sin(t), np.zeros_like(t)])
        q, ok = kin.ik_batch(points, np.full(len(points), 90.0), np.zeros(len(points)), False, 1)
        assert ok.all()
        up, _ = kin.ik_batch(points[[0]] + [0, 0, 10], [90.0], [0.0], False, 1)
        lines.append("MOVJ J(%s)" % ", ".join("%.6f" % v for v in up[0]))
        if k == 2:
            lines.append("GRIP 40")  # the gripper moves between two runs
        if k == 4:
            lines.append("SPEED 60, 240, 15, 100")  # and the speed changes
        lines.extend("MOVL J(%s)" % ", ".join("%.6f" % v for v in qi) for qi in q)
    return "\n".join(lines + ["HALT"]) + "\n"


def both_ways(program, model, engine, monkeypatch, **kwargs):
    planned_ahead = simulate(program, model, engine=engine, **kwargs)
    with monkeypatch.context() as m:
        m.setattr(interpreter, "LOOKAHEAD_MOVES", 0)  # every MOVL planned by the gate when it runs
        one_at_a_time = simulate(program, model, engine=engine, **kwargs)
    return planned_ahead, one_at_a_time


@pytest.mark.parametrize("engine", ENGINES)
def test_a_drawing_previews_the_commands_the_gate_plans_one_move_at_a_time(model, kin, engine, monkeypatch):
    program = program_of(drawing(kin), model)
    fast, slow = both_ways(program, model, engine, monkeypatch)
    assert slow.finished, slow.outcome
    assert len(slow.segments) > 300
    assert fast.segments == slow.segments  # every command: start, joints, gripper, duration, exactly
    assert fast.events == slow.events and fast.end_s == slow.end_s and fast.outcome == slow.outcome


@pytest.mark.parametrize("engine", ENGINES)
@pytest.mark.parametrize("bad", ["MOVL P(150, 0, -5, 90, 0)", "MOVL P(-135, 5, 40, 90, 0)"])
def test_a_move_the_gate_refuses_is_refused_alike_in_the_middle_of_a_run(model, kin, engine, bad, monkeypatch):
    """Below the table, past a joint limit on the way: the run stops at the same move, in the same words."""
    lines = drawing(kin, strokes=2).splitlines()
    lines.insert(len(lines) - 30, bad)
    fast, slow = both_ways(program_of("\n".join(lines) + "\n", model), model, engine, monkeypatch)
    assert not slow.finished
    assert fast.outcome == slow.outcome
    assert fast.segments == slow.segments and fast.events == slow.events


def gate_at(model, kin, start):
    clock = VirtualClock()
    driver = RecordingDriver(clock, start, model.home_gripper_deg)
    return MotionGate(kin, driver, clock, start, model.home_gripper_deg), driver


def random_walk(kin, rng, count: int, step_mm: float):
    """Targets of a random walk of linear moves at pen-down pitch, some of them out of reach or below the table."""
    point = np.array([150.0, 0.0, 60.0])
    targets = []
    for _ in range(count):
        point = point + rng.normal(0.0, step_mm, 3)
        targets.append(CartesianTarget(tuple(point), float(90 + rng.normal(0, 3)), float(rng.normal(0, 10))))
    return targets


@pytest.mark.parametrize("seed", range(6))
def test_random_runs_planned_at_once_match_the_gate_move_by_move(model, kin, seed):
    rng = np.random.default_rng(seed)
    start = (0.0, 30.0, 40.0, -70.0, 0.0)
    speed = Speed(60.0, 240.0, float(rng.choice([10.0, 40.0, 120.0])), float(rng.choice([50.0, 200.0, 1e4])))
    targets = random_walk(kin, rng, 80, float(rng.choice([0.7, 3.0, 15.0])))
    ahead, ahead_driver = gate_at(model, kin, start)
    planned = ahead.plan_linear_run(targets, speed)
    alone, alone_driver = gate_at(model, kin, start)
    refused_at = None
    for i, target in enumerate(targets):
        try:
            alone.move_linear(target, speed)
        except MotionRefused:
            refused_at = i
            break
    assert planned == (len(targets) if refused_at is None else refused_at)  # planned up to the refusal
    for target in targets[:planned]:
        ahead.move_linear(target, speed)
    assert ahead.planned_ahead == 0
    if refused_at is not None:
        with pytest.raises(MotionRefused) as refused:
            ahead.move_linear(targets[planned], speed)
        assert "path" in str(refused.value) or "below" in str(refused.value) or "inside" in str(refused.value)
    assert ahead_driver.segments == alone_driver.segments


def test_plans_are_dropped_when_the_arm_has_moved_otherwise(model, kin):
    start = (0.0, 30.0, 40.0, -70.0, 0.0)
    targets = random_walk(kin, np.random.default_rng(7), 10, 1.0)
    speed = Speed()
    gate, driver = gate_at(model, kin, start)
    assert gate.plan_linear_run(targets, speed) == 10
    gate.move_joints([5.0, 30.0, 40.0, -70.0, 0.0], speed)  # not where the plans start
    gate.move_linear(targets[0], speed)
    assert gate.planned_ahead == 0
    fresh, fresh_driver = gate_at(model, kin, start)
    fresh.move_joints([5.0, 30.0, 40.0, -70.0, 0.0], speed)
    fresh.move_linear(targets[0], speed)
    assert driver.segments == fresh_driver.segments
    gate.manual = True  # manual mode caps speeds: nothing is planned ahead
    assert gate.plan_linear_run(targets, speed) == 0


def test_targets_of_agrees_with_the_pose_ik_and_is_the_same_one_at_a_time(model, kin):
    rng = np.random.default_rng(3)
    lo, hi = np.array(model.lower_deg), np.array(model.upper_deg)
    q = lo + rng.random((400, 5)) * (hi - lo)
    q[:5, 4] = [180.0, -180.0, 179.9999, 0.0, 0.0]  # the roll seam
    q[5] = [0.0, 0.0, 0.0, 0.0, 0.0]  # straight up: the tool point on the base axis
    q[6, 1:4] = [90.0, 0.0, 90.0]  # pitch 180
    many = planner.targets_of(kin, q)
    for qi, target in zip(q, many):
        result = kin.ik_pose(kin.fk(qi))
        assert target.position_mm == pytest.approx(kin.fk(qi)[:3, 3], abs=1e-9)
        assert math.remainder(target.pitch_deg - result.pitch_deg, 360.0) == pytest.approx(0.0, abs=1e-9)
        assert math.remainder(target.roll_deg - result.roll_deg, 360.0) == pytest.approx(0.0, abs=1e-9)
        assert planner.target_of(kin, qi) == target


def test_the_array_test_of_frame_points_flags_what_the_per_pose_check_finds(model, kin):
    rng = np.random.default_rng(4)
    lo, hi = np.array(model.lower_deg), np.array(model.upper_deg)
    q = lo + rng.random((3000, 5)) * (hi - lo)
    points = kin.frame_points_batch(q)
    flagged = checks.points_flagged(kin, points)
    assert 0 < flagged.sum() < len(q)
    assert flagged.tolist() == [bool(checks._point_problems(kin, p)) for p in points]


def test_a_run_is_not_planned_at_a_speed_the_gate_refuses(model, kin):
    targets = random_walk(kin, np.random.default_rng(5), 5, 1.0)
    assert lookahead.plan_linear_run(kin, (0.0, 30.0, 40.0, -70.0, 0.0), 30.0, targets, Speed(linear_mm_s=0.0)) == []


@pytest.mark.parametrize("engine", ENGINES)
@pytest.mark.parametrize("budget", [5, 64, 333])
def test_an_endless_loop_of_moves_ends_at_the_same_step_either_way(model, kin, engine, budget, monkeypatch):
    """The native engine performs a planned run without a hand-back per MOVL, counting each as a step: the
    step budget cuts the loop after the same move."""
    moves = [line for line in drawing(kin, strokes=1, pieces=12).splitlines() if line.startswith("MOVL")]
    source = "SPEED 60, 240, 40, 200\nMOVJ J(0, 30, 40, -70, 0)\nLOOP\n" + "\n".join(moves) + "\nENDLOOP\nHALT\n"
    fast, slow = both_ways(program_of(source, model), model, engine, monkeypatch, step_budget=budget)
    assert "step budget" in slow.outcome
    assert fast.outcome == slow.outcome
    assert fast.segments == slow.segments and fast.events == slow.events


def test_runs_split_by_joint_moves_are_planned_together_and_used_after_each_joint_move(model, kin):
    """A drawing's strokes: each run of linear moves starts at the joints of the joint move (a pen lift)
    before it. All are planned at once; each run's plans are used once the joint move has brought the arm to
    their start, and give the commands of the gate alone."""
    rng = np.random.default_rng(11)
    speed = Speed()
    lifts = [(0.0, 30.0, 40.0, -70.0, 0.0), (10.0, 35.0, 35.0, -70.0, 0.0), (-10.0, 30.0, 45.0, -75.0, 0.0)]
    runs = []
    for lift in lifts:
        targets = []
        start = planner.target_of(kin, lift)
        point = np.array(start.position_mm)
        for _ in range(15):
            point = point + rng.normal(0.0, 1.0, 3)
            targets.append(CartesianTarget(tuple(point), start.pitch_deg, start.roll_deg))
        runs.append((lift, targets))
    ahead, ahead_driver = gate_at(model, kin, lifts[0])
    planned = ahead.plan_linear_runs(runs, speed)
    alone, alone_driver = gate_at(model, kin, lifts[0])
    for gate in (ahead, alone):
        for lift, targets in runs:
            gate.move_joints(lift, speed)  # the first one is already there: no command
            for target in targets:
                gate.move_linear(target, speed)
    assert planned == 45 and ahead.planned_ahead == 0  # every plan was used
    assert ahead_driver.segments == alone_driver.segments
