"""The motion gate: the one place every motion source (program, pendant, tracker) goes through.

It checks each move (joint limits, the table plane, the wrist against the base, along the whole path
the board will drive), times it with the planner, sends it to the servo driver segment by segment, and
enforces stop: a stop request wakes the waiting move at once and holds the pose the arm has reached.
In manual mode, speeds are capped (tool speed and each joint's maximum) whatever the source asks for.
"""
from __future__ import annotations

import threading
from collections import deque
from typing import Callable, Sequence

import numpy as np

from ..kinematics import Kinematics
from ..robot import CartesianTarget, Clock, MotionRefused, ServoDriver, Speed, Stopped
from . import lookahead, planner
from .checks import joint_path_problems, pose_problems

HOLD_MS = 20  # a hold is a move to where the arm is, over the shortest time the board accepts well
END_TOLERANCE_DEG = 0.5  # a Cartesian path's end against the joints the caller gave (as postproc checks it)


class MotionGate:
    """Implements runtime.robot.Motion over a ServoDriver."""

    def __init__(self, kin: Kinematics, driver: ServoDriver, clock: Clock | None = None,
                 start_joints: Sequence[float] | None = None, start_gripper: float | None = None,
                 on_segment: Callable[[planner.Segment], None] | None = None):
        self.kin = kin
        self.model = kin.model
        self.driver = driver
        self.clock = clock or Clock()
        self.manual = False
        self.on_segment = on_segment
        self._stop = threading.Event()
        self._lock = threading.RLock()  # one move at a time
        self._joints = np.asarray(start_joints if start_joints is not None else self.model.home_deg, float)
        self._gripper = float(self.model.home_gripper_deg if start_gripper is None else start_gripper)
        self._moving: tuple[np.ndarray, float, planner.Segment, float] | None = None
        self._planned: deque[lookahead.PlannedMove] = deque()  # linear moves planned ahead (plan_linear_run)
        problems = pose_problems(kin, self._joints)
        if problems:
            raise MotionRefused("start pose: " + "; ".join(problems))

    # state
    def joints(self) -> np.ndarray:
        """Where the arm is now, from the commanded trajectory (no bus round trip)."""
        return self._estimate()[0]

    def gripper(self) -> float:
        return self._estimate()[1]

    def _estimate(self) -> tuple[np.ndarray, float]:
        moving = self._moving
        if moving is None:
            return self._joints.copy(), self._gripper
        start, start_gripper, segment, t0 = moving
        return planner.interpolate(start, segment, start_gripper, self.clock.now() - t0)

    # stop
    def stop(self) -> None:
        """Request a stop: the current move ends at once and the arm holds where it is."""
        self._stop.set()
        self.clock.interrupt()

    def resume(self) -> None:
        """Accept motion again after a stop."""
        self._stop.clear()
        self.clock.clear()

    @property
    def stop_requested(self) -> bool:
        return self._stop.is_set()

    # Motion
    def move_joints(self, joints_deg: Sequence[float], speed: Speed) -> None:
        target = np.asarray(joints_deg, dtype=np.float64)
        if target.shape != (5,):
            raise MotionRefused(f"expected 5 joint angles, got {target.size}")
        with self._lock:
            self._check_running()
            cap = self.model.manual_tool_speed_mm_s if self.manual else None
            self._run(planner.plan_joint_move(self.kin, self._joints, target, self._gripper,
                                              self._capped(speed), cap))

    def move_linear(self, target: CartesianTarget, speed: Speed, end_near: Sequence[float] | None = None) -> None:
        """`end_near`: the joints the caller expects at the end (RoboDK's); a path that ends elsewhere (on
        another IK branch) is refused before it starts."""
        with self._lock:
            self._check_running()
            planned = self._planned_move(target, speed) if end_near is None else None
            if planned is not None:
                self._run(planned.segments, checked=True)
                return
            start = planner.target_of(self.kin, self._joints)
            path = planner.sample_linear(start, target)
            self._run_path(path, speed, end_near)

    def plan_linear_run(self, targets: Sequence[CartesianTarget], speed: Speed) -> int:
        """Plan linear moves to `targets`, one after another from where the arm is, all at once
        (runtime.motion.lookahead); the next move_linear calls to them, in order and at this speed, use the
        plans. Returns how many were planned: the run ends before a move the gate would refuse."""
        return self.plan_linear_runs([(None, targets)], speed)

    def plan_linear_runs(self, runs: Sequence[tuple[Sequence[float] | None, Sequence[CartesianTarget]]],
                         speed: Speed) -> int:
        """plan_linear_run for runs that follow one another, each (start joints, targets): a run starts where
        the arm is (None), or at the joints a joint move before it ends at. A plan is used only when the arm
        is at its start, so a run whose start the arm does not reach is planned for nothing."""
        with self._lock:
            self._planned.clear()
            if self.manual:
                return 0
            runs = [(self._joints if start is None else start, targets) for start, targets in runs]
            self._planned.extend(lookahead.plan_linear_runs(self.kin, self._gripper, runs, self._capped(speed)))
            return len(self._planned)

    @property
    def planned_ahead(self) -> int:
        """How many linear moves are planned ahead."""
        return len(self._planned)

    def next_planned_target(self) -> CartesianTarget | None:
        """The target of the next move planned ahead, if any."""
        return self._planned[0].target if self._planned else None

    def _planned_move(self, target: CartesianTarget, speed: Speed) -> lookahead.PlannedMove | None:
        """The next planned move, if it is this move from here; otherwise the plans are dropped."""
        if not self._planned:
            return None
        move = self._planned.popleft()
        if ((move.target is target or move.target == target) and (move.speed is speed or move.speed == speed)
                and not self.manual
                and move.gripper_deg == self._gripper and move.start_joints == tuple(self._joints.tolist())):
            return move
        self._planned.clear()
        return None

    def move_circular(self, via: CartesianTarget, end: CartesianTarget, speed: Speed,
                      end_near: Sequence[float] | None = None) -> None:
        with self._lock:
            self._check_running()
            start = planner.target_of(self.kin, self._joints)
            self._run_path(planner.sample_circular(start, via, end), speed, end_near)

    def grip(self, angle_deg: float) -> None:
        g = self.model.gripper
        if not (g.min_deg <= angle_deg <= g.max_deg):
            raise MotionRefused(f"gripper {angle_deg:.1f} deg outside {g.min_deg:g}..{g.max_deg:g}")
        with self._lock:
            self._check_running()
            self._run(planner.plan_gripper(self._gripper, float(angle_deg), self._joints))

    def wait(self, ms: float) -> None:
        self._check_running()
        if not self.clock.sleep(ms / 1000.0):
            self._hold()

    # internals
    def _capped(self, speed: Speed) -> Speed:
        if not self.manual:
            return speed
        return Speed(joint_deg_s=min(speed.joint_deg_s, max(j.max_speed_deg_s for j in self.model.joints)),
                     joint_accel_deg_s2=speed.joint_accel_deg_s2,
                     linear_mm_s=min(speed.linear_mm_s, self.model.manual_tool_speed_mm_s),
                     linear_accel_mm_s2=speed.linear_accel_mm_s2)

    def _run_path(self, path: planner.CartesianPath, speed: Speed, end_near: Sequence[float] | None = None) -> None:
        segments = planner.plan_cartesian(self.kin, path, self._joints, self._gripper, self._capped(speed))
        if end_near is not None:
            end = np.asarray(segments[-1].joints_deg if segments else self._joints)
            gap = float(np.max(np.abs(end - np.asarray(end_near, dtype=np.float64))))
            if gap > END_TOLERANCE_DEG:
                raise MotionRefused(f"the path ends {gap:.1f} deg away from the target's joints: they are on "
                                    "another IK branch than the start (a linear move cannot change the arm's "
                                    "configuration)")
        self._run(segments)

    def _check_running(self) -> None:
        if self._stop.is_set():
            raise Stopped("stop requested")

    def _run(self, segments: Sequence[planner.Segment], checked: bool = False) -> None:
        """Send a move's segments; `checked`: the same checks already passed (a plan of plan_linear_run)."""
        start = self._joints
        for seg in () if checked else segments:  # check the whole move before the first byte goes out
            problems = joint_path_problems(self.kin, start, seg.joints_deg)
            if problems:
                raise MotionRefused("; ".join(problems))
            start = np.asarray(seg.joints_deg)
        for seg in segments:
            self._check_running()
            duration_ms = max(1, int(round(seg.duration_s * 1000.0)))
            self.driver.move(seg.joints_deg, seg.gripper_deg, duration_ms)
            self._moving = (self._joints, self._gripper, seg, self.clock.now())
            if self.on_segment:
                self.on_segment(seg)
            finished = self.clock.sleep(seg.duration_s)
            if not finished:
                self._hold()
            self._moving = None
            self._joints = np.asarray(seg.joints_deg, dtype=np.float64)
            self._gripper = seg.gripper_deg

    def _hold(self) -> None:
        """Command the pose reached so far, so the servos stop there, then report the stop."""
        joints, gripper = self._estimate()
        self._moving = None
        self._joints, self._gripper = joints, gripper
        self.driver.move(tuple(float(v) for v in joints), float(gripper), HOLD_MS)
        raise Stopped("stop requested: holding the current pose")
