"""RASM's TRACK end to end: an assembled program, the interpreter, the tracker, the simulated camera."""
from __future__ import annotations

import numpy as np
import pytest

from runtime.vision.simcamera import SimCamera, load_scene
from runtime.vision.tracker import CameraTracker, TrackerSettings

from test_vision_tracker import START, InstantArm, optical_axis_error_deg

pytest.importorskip("runtime.rasm.assembler")

PROGRAM = """\
.target look   J(0, 30, 30, -20, 0)    ; the camera looks 40 degrees down at the table in front
        MOVJ look
        TRACK FIND {colour}, part
        BNE nothing
        TRACK FOLLOW {colour}, part, 3000
        HALT
nothing:
        HALT
"""


def _run(model, colour, balls=None):
    from runtime.interpreter import Interpreter
    from runtime.rasm.assembler import assemble
    from runtime.rasm.binary import load_program

    program = load_program(assemble(PROGRAM.format(colour=colour), model).to_bytes(), model)
    arm = InstantArm(model, model.home_deg)
    cam = SimCamera(arm.joints, load_scene() if balls is None else balls)
    with CameraTracker(cam, arm, settings=TrackerSettings(video_hz=200.0, control_hz=100.0)) as tracker:
        result = Interpreter(program, arm, vision=tracker).run()
    return result, arm, cam


@pytest.mark.parametrize("colour", ["red", "green", "blue"])
def test_track_follow_centres_the_object_and_fills_the_variables(model, kin, colour):
    result, arm, cam = _run(model, colour)
    v = result.variables
    assert result.halted
    assert v["part"] == 1 and v["part.centred"] == 1, v
    assert abs(v["part.x"] - 320) < 15 and abs(v["part.y"] - 240) < 15 and v["part.area"] > 500
    ball = next(b for b in cam.balls if b.color == colour)
    assert optical_axis_error_deg(kin, arm.joints(), ball) < 1.5
    assert np.allclose(arm.moves[0], START)  # the MOVJ; then only J1 and J4 moved
    assert np.allclose(arm.joints()[[1, 2, 4]], START[[1, 2, 4]])


def test_track_find_without_the_object(model):
    result, arm, _ = _run(model, "red", balls=[])
    assert result.halted and result.variables["part"] == 0 and len(arm.moves) == 1


def test_follow_through_the_motion_gate_and_the_simulated_board(kin):
    """The tracker on the runtime's own stack: motion gate, planner, motor module, coprocessor simulator."""
    from runtime.arm import open_arm
    from runtime.robot import Speed

    arm = open_arm(sim=True, realtime=True)
    try:
        arm.gate.move_joints(START, Speed(joint_deg_s=180.0, joint_accel_deg_s2=900.0))
        cam = SimCamera(arm.gate.joints, load_scene())
        settings = TrackerSettings(video_hz=60.0, control_hz=30.0)
        with CameraTracker(cam, arm.gate, settings=settings) as tracker:
            result = tracker.follow("red", 5000, until_centred=True)
        assert result.centred and tracker.log.reason == "centred", tracker.log
        red = next(b for b in cam.balls if b.color == "red")
        assert optical_axis_error_deg(kin, arm.gate.joints(), red) < 1.5
        servo_joints, _ = arm.driver.read_joints()  # what the board's servos report
        assert np.allclose(servo_joints, arm.gate.joints(), atol=0.5)
    finally:
        arm.close()
