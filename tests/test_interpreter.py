"""The interpreter against a recording Motion, and every sample through the real gate and simulated board."""
from __future__ import annotations

import threading
from pathlib import Path

import numpy as np
import pytest

from runtime.errors import UserError
from runtime.interpreter import Interpreter
from runtime.rasm.assembler import assemble
from runtime.rasm.binary import encode, load_program
from runtime.robot import CartesianTarget, MotionRefused, Stopped, TrackResult

ROOT = Path(__file__).resolve().parent.parent


class RecordingMotion:
    """A Motion that records every call and jumps straight to its target."""

    def __init__(self, kin):
        self.kin = kin
        self.calls = []
        self._j = np.asarray(kin.model.home_deg, float)
        self._g = 30.0
        self.stopped = threading.Event()

    def move_joints(self, joints_deg, speed):
        self.calls.append(("joints", tuple(round(v, 6) for v in joints_deg), speed))
        self._j = np.asarray(joints_deg, float)

    def move_linear(self, target, speed):
        self.calls.append(("linear", target, speed))
        best = self.kin.ik(target.position_mm, target.pitch_deg, target.roll_deg).nearest(self._j)
        self._j = np.asarray(best.joints_deg)

    def move_circular(self, via, end, speed):
        self.calls.append(("circular", via, end, speed))

    def grip(self, angle_deg):
        self.calls.append(("grip", angle_deg))
        self._g = angle_deg

    def wait(self, ms):
        self.calls.append(("wait", ms))
        if self.stopped.is_set():
            raise Stopped("stop requested")

    def joints(self):
        return self._j.copy()

    def gripper(self):
        return self._g

    def stop(self):
        self.stopped.set()


def run(src, model, kin, **kw):
    program = load_program(assemble(src, model, kin, filename="t.rasm").to_bytes(), model)
    motion = kw.pop("motion", None) or RecordingMotion(kin)
    interp = Interpreter(program, motion, **kw)
    return interp.run(), motion, interp


def test_arithmetic_and_loops(model, kin):
    result, _, _ = run("""
        MOV i, 1
top:    ADD sum, sum, i
        MUL sq, i, i
        ADD i, 1
        CMP i, 5
        BLE top
        SUB d, sum, 15.5
        LOOP 4
            ADD n, 1
        ENDLOOP
        LOOP zero
            ADD never, 1
        ENDLOOP
""", model, kin)
    v = result.variables
    assert result.halted and not result.stopped
    assert (v["sum"], v["sq"], v["i"], v["d"], v["n"], v["never"]) == (15, 25, 6, -0.5, 4, 0)


@pytest.mark.parametrize("x,expected", [(1, 10), (3, 20), (2, 30)])
def test_if_else(model, kin, x, expected):
    result, _, _ = run(f"""
        MOV x, {x}
        IF x < 2
            MOV r, 10
        ELSE
            IF x != 2
                MOV r, 20
            ELSE
                MOV r, 30
            ENDIF
        ENDIF
""", model, kin)
    assert result.variables["r"] == expected


def test_motion_speed_grip_and_events(model, kin):
    events = []
    result, motion, _ = run("""
        SPEED 45, *, 20, *
        MOVJ J(10, 0, 0, -90, 0)
        GRIP CLOSE
        MOVL P(150, 0, 80, 90, 0)
        MOVL J(0, 0, 0, -90, 0)
        GRIP 50
        IO SET GRIPPER, 0
        WAIT 120
""", model, kin, on_event=events.append)
    kinds = [c[0] for c in motion.calls]
    assert kinds == ["joints", "grip", "linear", "linear", "grip", "grip", "wait"]
    speed = motion.calls[0][2]
    assert (speed.joint_deg_s, speed.linear_mm_s) == (45, 20) and speed.joint_accel_deg_s2 == 240
    assert motion.calls[1][1] == model.gripper.closed_deg and motion.calls[5][1] == model.gripper.open_deg
    fk_target = motion.calls[3][1]  # the joint target, converted with FK for MOVL
    assert isinstance(fk_target, CartesianTarget)
    assert np.allclose(fk_target.position_mm, kin.fk(model.home_deg)[:3, 3])
    assert [e["op"] for e in events] == ["MOVJ", "GRIP", "MOVL", "MOVL", "GRIP", "IO"]
    assert [e["line"] for e in events] == [3, 4, 5, 6, 7, 8]
    assert events[0]["joints_deg"] == [10, 0, 0, -90, 0] and events[1]["gripper_deg"] == model.gripper.closed_deg


def test_movj_to_a_pose_solves_ik_nearest(model, kin):
    _, motion, _ = run("        MOVJ P(0, 150, 30, 90, 0)\n", model, kin)
    joints = motion.calls[0][1]
    assert joints[0] == pytest.approx(90)  # the front solution, nearest to home
    assert np.allclose(kin.fk(joints)[:3, 3], (0, 150, 30), atol=1e-3)


def test_subprograms_and_call_depth(model, kin):
    result, _, _ = run("        CALL a\n        CALL a\n.sub a\n        ADD n, 1\n        CALL b\n.sub b\n"
                       "        ADD m, 2\n", model, kin)
    assert (result.variables["n"], result.variables["m"]) == (2, 4)
    with pytest.raises(UserError) as info:
        run("        CALL deep\n.sub deep\n        CALL deep\n", model, kin)
    assert str(info.value).startswith("t.rasm:3: error: CALL: calls nested deeper than 64")


def test_main_code_after_a_subprogram_runs(model, kin):
    result, _, _ = run(".sub twice\n        MUL n, n, 2\n.endsub\n        MOV n, 3\n        CALL twice\n"
                       "        CALL twice\n", model, kin)
    assert result.halted and result.variables["n"] == 12 and result.instructions_executed == 8


def test_step_budget_names_the_line(model, kin):
    with pytest.raises(UserError) as info:
        run("spin:\n        ADD x, 1\n        B spin\n", model, kin, step_budget=1000)
    message = str(info.value)
    assert "step budget of 1000" in message and message.startswith("t.rasm:")


def test_stripped_program_errors_name_the_instruction(model, kin):
    program = assemble("        MOV x, 1e300\n        MUL x, x, x\n", model).program
    program.debug = None
    with pytest.raises(UserError) as info:
        Interpreter(load_program(encode(program), model), RecordingMotion(kin)).run()
    assert "instruction 1 (MUL): arithmetic overflow" in str(info.value)


def test_refused_move_keeps_its_type_and_gets_the_line(model, kin):
    class Refusing(RecordingMotion):
        def move_joints(self, joints_deg, speed):
            raise MotionRefused("below the table")
    with pytest.raises(MotionRefused) as info:
        run("        MOV a, 1\n        MOVJ J(0, 0, 0, -90, 0)\n", model, kin, motion=Refusing(kin))
    assert str(info.value) == "t.rasm:2: MOVJ: below the table"


def test_stop_request_takes_effect_between_instructions(model, kin):
    program = load_program(assemble("top:\n        ADD x, 1\n        B top\n", model).to_bytes(), model)
    interp = Interpreter(program, RecordingMotion(kin))
    timer = threading.Timer(0.05, interp.request_stop)
    timer.start()
    result = interp.run()
    assert result.stopped and not result.halted and result.instructions_executed > 100


def test_stop_interrupts_a_wait(model, kin):
    motion = RecordingMotion(kin)
    program = load_program(assemble("        WAIT 100\n        WAIT 100\n        MOV x, 1\n", model).to_bytes(), model)
    interp = Interpreter(program, motion)
    motion.stop()  # as if requested while the first wait runs
    result = interp.run()
    assert result.stopped and result.variables["x"] == 0


def test_operator_pause(model, kin):
    called = []
    result, motion, _ = run("        WAIT 0\n        WAIT -1\n", model, kin, operator_continue=lambda: called.append(1))
    assert called == [1, 1] and not motion.calls
    result, _, _ = run("        WAIT 0\n", model, kin)  # no pendant: logs and continues
    assert result.halted


class FakeIO:
    def __init__(self, arrives):
        self.arrives, self.sets, self.waits = arrives, [], []

    def set_signal(self, number, value):
        self.sets.append((number, value))

    def wait_signal(self, number, value, timeout_ms):
        self.waits.append((number, value, timeout_ms))
        return self.arrives


@pytest.mark.parametrize("arrives,expected", [(True, 1), (False, 2)])
def test_io_wait_sets_the_flag(model, kin, arrives, expected):
    io = FakeIO(arrives)
    result, _, _ = run("""
        IO SET LED, 0xFF0000
        IO WAIT IN2, 1, 300
        BNE late
        MOV r, 1
        HALT
late:   MOV r, 2
""", model, kin, io=io)
    assert io.sets == [(1, 0xFF0000)] and io.waits == [(10, 1, 300)]
    assert result.variables["r"] == expected


def test_track_writes_its_variables(model, kin):
    class Vision:
        def find(self, colour):
            return TrackResult(colour == "green", 320, 240, 1500, False)

        def follow(self, colour, duration_ms, until_centred):
            return TrackResult(True, 318, 241, 1600, True)

    result, _, _ = run("        TRACK FIND green, obj\n        TRACK FOLLOW red, f, 2000\n", model, kin,
                       vision=Vision())
    v = result.variables
    assert (v["obj"], v["obj.x"], v["obj.y"], v["obj.area"], v["obj.centred"]) == (1, 320, 240, 1500, 0)
    assert v["f.centred"] == 1
    with pytest.raises(UserError) as info:
        run("        TRACK FIND red, obj\n", model, kin)
    assert "no vision port" in str(info.value)
    with pytest.raises(UserError) as info:  # a time from a variable is checked when the follow starts
        run("        MOV t, -5\n        TRACK FOLLOW red, f, t\n", model, kin, vision=Vision())
    assert str(info.value) == "t.rasm:2: error: TRACK: TRACK FOLLOW needs a time above 0 ms, not -5"


SAMPLES = sorted((ROOT / "samples").glob("*.rasm"))


class CentredVision:
    """A camera that always sees the part, centred (the colour tracker comes with its own tests)."""

    def find(self, colour):
        return TrackResult(True, 320, 240, 900, True)

    def follow(self, colour, duration_ms, until_centred):
        return TrackResult(True, 320, 240, 900, True)


@pytest.mark.parametrize("path", SAMPLES, ids=lambda p: p.stem)
def test_samples_run_through_the_gate_on_the_simulated_board(path, model, kin):
    from runtime.arm import open_arm
    program = load_program(assemble(path.read_text(), model, kin).to_bytes(), model)
    arm = open_arm(sim=True, realtime=False, inputs={8: 1}, model=model)
    events = []
    try:
        result = Interpreter(program, arm.gate, io=arm.io, vision=CentredVision(), on_event=events.append,
                             step_budget=100_000).run()
    finally:
        arm.close()
    assert result.halted and events
    lines = path.read_text().splitlines()
    for event in events:  # every event points at the source line of its instruction
        assert event["op"] in lines[event["line"] - 1].upper()  # MOVJ, GRIP, IO SET GRIPPER, TRACK FOLLOW
        assert len(event["joints_deg"]) == 5 and not model.limit_violations(event["joints_deg"])
