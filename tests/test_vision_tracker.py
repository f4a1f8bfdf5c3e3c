"""Closed loop: the simulated wrist camera, a kinematic arm and the centring tracker."""
from __future__ import annotations

import math
import threading
import time

import numpy as np
import pytest

from runtime.robot import MotionRefused, Speed, Stopped, VisionPort
from runtime.vision.detector import Detector
from runtime.vision.pinhole import Mount, Pinhole
from runtime.vision.simcamera import Ball, SimCamera
from runtime.vision.tracker import CameraTracker, CentringController, TrackerSettings

START = np.array([0.0, 30.0, 30.0, -20.0, 0.0])  # looking 40 degrees down, in front of the base


class InstantArm:
    """A Motion that moves instantly, within the robot description's limits, refusing anything outside."""

    def __init__(self, model, joints=START):
        self.model = model
        self._q = np.array(joints, dtype=np.float64)
        self.moves = []

    def move_joints(self, joints_deg, speed: Speed) -> None:
        problems = self.model.limit_violations(list(joints_deg))
        if problems:
            raise MotionRefused("; ".join(problems))
        self._q = np.array(joints_deg, dtype=np.float64)
        self.moves.append(self._q.copy())

    def joints(self) -> np.ndarray:
        return self._q.copy()

    def gripper(self) -> float:
        return self.model.home_gripper_deg

    def move_linear(self, target, speed):
        raise NotImplementedError("the tracker commands joint moves only")

    move_circular = grip = wait = move_linear

    def stop(self) -> None:
        pass


def ball_at(kin, joints, right_deg, down_deg, distance=350.0, color="red", roll_deg=0.0):
    """A ball seen right_deg right of and down_deg below the optical axis (image upright at J5 = 0)."""
    pose = kin.fk(joints)
    centre, rot = Mount().camera_pose(pose)
    ray = np.array([math.tan(math.radians(right_deg)), math.tan(math.radians(down_deg)), 1.0])
    return Ball(tuple(centre + distance * rot @ (ray / np.linalg.norm(ray))), color, 20.0)


def optical_axis_error_deg(kin, joints, ball):
    centre, rot = Mount().camera_pose(kin.fk(joints))
    d = np.asarray(ball.position_mm) - centre
    return math.degrees(math.acos(np.clip(rot[:, 2] @ d / np.linalg.norm(d), -1, 1)))


def sign_changes(values):
    signs = [np.sign(v) for v in values if abs(v) > 1e-9]
    return sum(a != b for a, b in zip(signs, signs[1:]))


def run_steps(kin, arm, cam, controller, color="red", frames=40):
    detector = Detector()
    log = []
    for i in range(frames):
        frame = cam.read()
        step = controller.step(detector.find(frame, color), frame.shape[1], frame.shape[0], arm.joints())
        log.append(step)
        if step.command is not None:
            arm.move_joints(step.command, Speed())
        if step.result.centred:
            return i + 1, log
    return None, log


@pytest.mark.parametrize("right, down, roll", [(15, 10, 0), (-20, -12, 0), (12, 14, 40), (-18, 6, -30)])
def test_centres_within_a_few_frames_without_oscillating(kin, model, right, down, roll):
    joints = START.copy()
    joints[4] = roll
    arm = InstantArm(model, joints)
    ball = ball_at(kin, joints, right, down)
    cam = SimCamera(arm.joints, [ball])
    frames, log = run_steps(kin, arm, cam, CentringController())
    assert frames is not None and frames <= 10, [s.error_deg for s in log]
    errors = [s.error_deg for s in log if s.error_deg is not None]
    assert sign_changes([e[0] for e in errors]) <= 1 and sign_changes([e[1] for e in errors]) <= 1, errors
    assert optical_axis_error_deg(kin, arm.joints(), ball) < 1.5
    # Only the base yaw and the wrist pitch moved.
    moved = np.abs(arm.joints() - joints) > 1e-9
    assert list(moved) == [True, False, False, True, False]


def test_upright_image_maps_horizontal_to_base_and_vertical_to_wrist(kin, model):
    arm = InstantArm(model)
    cam = SimCamera(arm.joints, [ball_at(kin, START, 10, 0)])
    c = CentringController()
    d = Detector().find(cam.read(), "red")
    step = c.step(d, 640, 480, arm.joints())
    dq = step.command - START
    assert dq[0] < -3 and abs(dq[3]) < 0.2  # object right of centre: base turns right (negative yaw)
    cam.balls = [ball_at(kin, START, 0, 10)]
    c.reset()
    step = c.step(Detector().find(cam.read(), "red"), 640, 480, arm.joints())
    dq = step.command - START
    assert abs(dq[0]) < 0.2 and dq[3] > 3  # object below centre: the wrist pitches down (J4 up)


def test_dead_band_hysteresis_holds_small_moves_and_follows_large_ones(kin, model):
    arm = InstantArm(model)
    cam = SimCamera(arm.joints, [ball_at(kin, START, 8, 5)])
    controller = CentringController()
    frames, _ = run_steps(kin, arm, cam, controller)
    assert frames is not None
    held = arm.joints()
    # Nudge the ball by 1.5 degrees: outside the 1 degree dead band, inside the 2 degree resume band.
    cam.balls = [ball_at(kin, held, 1.5, 0)]
    _, log = run_steps(kin, arm, cam, controller, frames=5)
    assert np.allclose(arm.joints(), held) and all(s.command is None for s in log)
    cam.balls = [ball_at(kin, held, 4.0, 0)]
    frames, log = run_steps(kin, arm, cam, controller)
    assert frames is not None and log[0].command is not None and not np.allclose(arm.joints(), held)


def test_never_commands_beyond_the_joint_limits(kin, model):
    joints = np.array([85.0, 30.0, 30.0, -20.0, 0.0])
    arm = InstantArm(model, joints)  # refuses any out-of-limit move with MotionRefused
    ball = ball_at(kin, joints, -25, 0)  # left of the view: needs the base beyond +90
    cam = SimCamera(arm.joints, [ball])
    frames, log = run_steps(kin, arm, cam, CentringController(), frames=30)
    assert frames is None
    assert arm.moves and all(not model.limit_violations(list(q)) for q in arm.moves)
    assert arm.joints()[0] == pytest.approx(model.joints[0].upper_deg - 0.5)
    assert log[-1].at_limit and log[-1].command is None  # nothing more to do: no repeated commands


def test_camera_mount_and_optics(kin):
    optics = Pinhole()
    assert optics.focal_px == pytest.approx(320 / math.tan(math.radians(30)))
    assert optics.vfov_deg == pytest.approx(2 * math.degrees(math.atan(240 / optics.focal_px)))
    cam = SimCamera(lambda: START, [ball_at(kin, START, 0, 0)])
    x, y, depth = cam.project(cam.balls[0].position_mm)
    assert (x, y) == pytest.approx((320, 240), abs=1e-6) and depth == pytest.approx(350)
    centre, rot = Mount().camera_pose(kin.fk(START))
    assert np.allclose(rot[:, 2], kin.fk(START)[:3, 0])  # looks along the tool x axis
    assert np.allclose(np.cross(rot[:, 0], rot[:, 1]), rot[:, 2])  # right-handed, OpenCV-style
    assert rot[2, 1] < 0  # image down points downwards in the world when J5 = 0
    # A ball 10 degrees right of the axis is drawn where the pinhole model says.
    cam.balls = [ball_at(kin, START, 10, 0)]
    d = Detector().find(cam.read(), "red")
    assert d.center[0] == pytest.approx(320 + optics.focal_px * math.tan(math.radians(10)), abs=3)


# the threaded tracker (VisionPort)
FAST = TrackerSettings(video_hz=200.0, control_hz=100.0, lost_frames=5)


@pytest.fixture
def rig(kin, model):
    arm = InstantArm(model)
    cam = SimCamera(arm.joints, [ball_at(kin, START, 14, -9)])
    tracker = CameraTracker(cam, arm, settings=FAST)
    yield arm, cam, tracker
    tracker.close()


def test_tracker_is_a_vision_port(rig):
    assert isinstance(rig[2], VisionPort)


def test_follow_until_centred_in_two_loops(kin, rig):
    arm, cam, tracker = rig
    before = tracker.find("red")
    assert before.found and not before.centred and before.x > 320 and before.y < 240
    result = tracker.follow("red", 5000, until_centred=True)
    assert result.found and result.centred and tracker.log.reason == "centred"
    assert tracker.log.frames <= 20
    assert optical_axis_error_deg(kin, arm.joints(), cam.balls[0]) < 1.5
    after = tracker.find("red")
    assert after.centred and abs(after.x - 320) < 15 and abs(after.y - 240) < 15
    assert threading.active_count() >= 2  # the video loop keeps running for the next TRACK


def test_follow_ends_cleanly_when_the_object_is_lost(rig):
    arm, cam, tracker = rig
    tracker.follow("red", 5000, until_centred=True)
    cam.balls = []
    moves = len(arm.moves)
    result = tracker.follow("red", 5000, until_centred=False)
    assert not result.found and tracker.log.reason == "lost"
    assert len(arm.moves) == moves  # nothing commanded without the object
    assert tracker.find("red").found is False


def test_follow_for_a_duration_keeps_following_a_moving_object(kin, rig):
    arm, cam, tracker = rig
    stop = threading.Event()

    def move_ball():  # the ball drifts to the left while the arm follows
        for i in range(30):
            if stop.wait(0.01):
                return
            cam.balls = [ball_at(kin, START, -i * 0.5, 0)]

    mover = threading.Thread(target=move_ball)
    mover.start()
    started = time.monotonic()
    result = tracker.follow("red", 600, until_centred=False)
    stop.set()
    mover.join()
    assert time.monotonic() - started >= 0.55 and tracker.log.reason == "time"
    assert result.found and arm.joints()[0] > 5  # turned left, after the ball


def test_stop_ends_a_follow_with_stopped(rig):
    arm, cam, tracker = rig
    cam.balls = [Ball((1000.0, 0.0, -5000.0), "red")]  # out of view: follow would wait for the loss count
    tracker.settings = TrackerSettings(video_hz=200.0, control_hz=100.0, lost_frames=10**6)
    tracker.controller.settings = tracker.settings
    threading.Timer(0.2, tracker.stop).start()
    with pytest.raises(Stopped):
        tracker.follow("red", 10_000, until_centred=True)


def test_a_refused_move_ends_the_follow_not_centred(kin, model, rig):
    arm, cam, tracker = rig

    def refuse(joints, speed):
        raise MotionRefused("tool below the table plane")

    arm.move_joints = refuse
    result = tracker.follow("red", 5000, until_centred=True)
    assert result.found and not result.centred and tracker.log.reason.startswith("refused")


def test_bad_follow_arguments(rig):
    tracker = rig[2]
    from runtime.errors import UserError
    with pytest.raises(UserError, match="unknown colour"):
        tracker.follow("pink", 100, True)
    with pytest.raises(ValueError):
        tracker.follow("red", 0, until_centred=False)
    with pytest.raises(ValueError):
        tracker.follow("red", float("nan"), until_centred=True)


def test_follow_at_a_joint_limit_ends_instead_of_waiting_forever(kin, model):
    joints = np.array([85.0, 30.0, 30.0, -20.0, 0.0])
    arm = InstantArm(model, joints)
    cam = SimCamera(arm.joints, [ball_at(kin, joints, -25, 0)])
    with CameraTracker(cam, arm, settings=FAST) as tracker:
        result = tracker.follow("red", 0, until_centred=True)  # no time limit
        assert result.found and not result.centred and tracker.log.reason == "at limit"
        assert all(not model.limit_violations(list(q)) for q in arm.moves)


def test_open_tracker_sim_and_the_pendant_view(model):
    import cv2
    from runtime.vision.tracker import open_tracker
    from runtime.vision.view import CameraView
    arm = InstantArm(model)
    tracker = open_tracker(arm, sim=True)
    view = CameraView(tracker)
    try:
        for colour in ("red", "green", "blue"):  # the bundled scene shows all three from START
            assert tracker.find(colour).found, colour
        image = cv2.imdecode(np.frombuffer(view.jpeg(), np.uint8), cv2.IMREAD_COLOR)
        assert image.shape == (480, 640, 3)
        result = tracker.follow("green", 5000, until_centred=True)
        assert result.centred
    finally:
        view.close()
    assert tracker.find("red").found is False  # closed: no more frames


def test_scene_file_errors_name_the_ball(tmp_path):
    import json
    from runtime.errors import UserError
    from runtime.vision.simcamera import load_scene
    path = tmp_path / "scene.json"
    for balls, message in [([{"position_mm": [1, 2], "color": "red"}], r"balls\[0\].position_mm"),
                           ([{"position_mm": [1, 2, 3], "color": "pink"}], r"balls\[0\].color"),
                           ([{"position_mm": [1, 2, 3], "color": "red"}, {"position_mm": [1, 2, 3], "color": "red",
                                                                          "radius_mm": 0}], r"balls\[1\].radius")]:
        path.write_text(json.dumps({"balls": balls}))
        with pytest.raises(UserError, match=message):
            load_scene(path)
    path.write_text(json.dumps({"balls": [{"position_mm": [1, 2, 3], "color": [10, 20, 30]}]}))
    assert load_scene(path)[0].bgr == (10, 20, 30)


def test_a_failing_camera_is_reported_not_hidden(model):
    from runtime.vision.camera import CameraError

    class Unplugged:
        def __init__(self):
            self.reads = 0

        def read(self):
            self.reads += 1
            if self.reads > 3:
                raise CameraError("camera /dev/video0 stopped delivering frames")
            return np.full((480, 640, 3), 128, np.uint8)

        def close(self):
            pass

    arm = InstantArm(model)
    with CameraTracker(Unplugged(), arm, settings=FAST) as tracker:
        with pytest.raises(CameraError, match="stopped delivering"):
            tracker.follow("red", 2000, until_centred=True)
        with pytest.raises(CameraError):
            tracker.find("red")
    assert not arm.moves
