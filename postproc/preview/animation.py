"""Keyframes for the viewer from a recorded trajectory.

The arm is drawn as a tree of nodes like the URDF's link tree, and each moving link is animated by its
joint's rotation. The board drives every servo at constant speed within a segment, so a joint's angle is
linear in time there, and slerp between two rotations about one axis is linear in the angle: with a
keyframe at every segment start and end, the animation is exact at every time, not just at keyframes.
Keyframes are added where a joint turns more than 90 degrees in one segment (slerp takes the short way),
and a few within gripper moves (the finger cue is clipped to the open..closed range).
"""
from __future__ import annotations

import numpy as np

from robot_description import RobotModel
from runtime.motion.trajectory import Trajectory

from .scene import ArmGeometry, gripper_closure, quaternions

MAX_TURN_PER_KEY_DEG = 90.0
GRIPPER_KEYS = 8
MAX_KEYFRAMES = 20_000  # beyond this (hours of motion), keyframes are spread evenly over the time instead


def keyframe_times(trajectory: Trajectory) -> np.ndarray:
    """Robot times (s) at which the animation has a keyframe."""
    times = [trajectory.knot_times()]
    for s in trajectory.segments:
        turn = float(np.max(np.abs(np.subtract(s.segment.joints_deg, s.start_joints)), initial=0.0))
        n = int(np.ceil(turn / MAX_TURN_PER_KEY_DEG))
        if s.segment.gripper_deg != s.start_gripper:
            n = max(n, GRIPPER_KEYS)
        if n > 1:
            times.append(s.start_s + np.linspace(0.0, s.segment.duration_s, n + 1)[1:-1])
    all_times = np.unique(np.concatenate(times))
    if len(all_times) > MAX_KEYFRAMES:
        all_times = np.linspace(0.0, trajectory.duration_s, MAX_KEYFRAMES)
    return all_times


def tracks(model: RobotModel, arm: ArmGeometry, trajectory: Trajectory, speed_factor: float = 1.0,
           root: str = "") -> dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """Per moving node path: (animation times, positions, quaternions w,x,y,z) of its local transform.

    Animation time is robot time divided by `speed_factor` (2 plays twice as fast)."""
    if not speed_factor > 0:
        raise ValueError(f"speed factor must be positive, not {speed_factor}")
    times = keyframe_times(trajectory)
    joints, gripper = trajectory.sample_many(times)
    local = arm.local_poses(joints, gripper_closure(model, gripper))
    out = {}
    for link in arm.links:
        if link.joint_index is None and not link.finger_side:
            continue
        T = local[link.name]
        out[root + arm.path_of(link.name)] = (times / speed_factor, T[:, :3, 3], quaternions(T[:, :3, :3]))
    return out
