"""The pose checks every command passes before a byte reaches a servo.

One function per question, shared by the motion gate and the motor module, so that both layers
refuse exactly the same commands.
"""
from __future__ import annotations

from typing import Sequence

import numpy as np

from ..kinematics import Kinematics

# frame_points_batch order: shoulder (J2), elbow (J3), wrist (J4), J5, tool point
# (J5's origin is the tool point, so it is checked once)
_POINT_NAMES = ("shoulder", "elbow", "wrist", None, "tool point")
JOINT_PATH_STEP_DEG = 2.0


def within_limits(model, joints_deg: np.ndarray) -> np.ndarray:
    """Whether every joint of each pose (rows of the last axis) is within its limits, by Joint.within_limits'
    tolerance, on arrays (a NaN is outside)."""
    q = np.asarray(joints_deg, dtype=np.float64)
    with np.errstate(invalid="ignore"):
        return np.all((q >= np.asarray(model.lower_deg) - 1e-9) & (q <= np.asarray(model.upper_deg) + 1e-9),
                      axis=-1)


def pose_problems(kin: Kinematics, joints_deg: Sequence[float]) -> list[str]:
    """Why a joint vector is not a safe pose: limits, the table plane, the wrist against the base."""
    problems = kin.model.limit_violations(joints_deg)
    if problems:
        return problems
    points = kin.frame_points_batch(np.asarray(joints_deg, dtype=np.float64).reshape(1, 5))[0]
    return _point_problems(kin, points)


def _point_problems(kin: Kinematics, points: np.ndarray) -> list[str]:
    model = kin.model
    problems = []
    for name, (x, y, z) in zip(_POINT_NAMES, points):
        if name is None:
            continue
        if z < model.table_z_mm - 1e-9:
            problems.append(f"{name} {model.table_z_mm - z:.1f} mm below the table plane")
        elif name != "shoulder" and z < model.base_keepout_top_mm and \
                np.hypot(x, y) < model.base_keepout_radius_mm:
            problems.append(f"{name} inside the base (at {np.hypot(x, y):.1f} mm from its axis, z {z:.1f} mm)")
    return problems


def points_flagged(kin: Kinematics, points: np.ndarray) -> np.ndarray:
    """Which poses' frame points (N,5,3) _point_problems finds a problem with: the same tests on arrays."""
    model = kin.model
    checked = points[:, [0, 1, 2, 4], :]  # J5 is the tool point
    z = checked[:, :, 2]
    below = z < model.table_z_mm - 1e-9
    inside = (z < model.base_keepout_top_mm) & (np.hypot(checked[:, :, 0], checked[:, :, 1]) <
                                                model.base_keepout_radius_mm)
    inside[:, 0] = False  # the shoulder sits on the base
    return np.any(below | inside, axis=1)


def joint_path_sample_counts(start: np.ndarray, end: np.ndarray) -> np.ndarray:
    """How many poses each joint path (rows of start and end) is checked at: at most JOINT_PATH_STEP_DEG apart."""
    return np.maximum(2, np.ceil(np.max(np.abs(end - start), axis=-1) / JOINT_PATH_STEP_DEG) + 1).astype(int)


def joint_path_samples(start: np.ndarray, end: np.ndarray, n: int) -> np.ndarray:
    """n poses (..., n, 5) evenly along each joint path from start to end (rows (..., 5))."""
    return start[..., None, :] + np.linspace(0.0, 1.0, n)[:, None] * (end - start)[..., None, :]


def joint_path_problems(kin: Kinematics, start: Sequence[float], end: Sequence[float]) -> list[str]:
    """Problems anywhere on the straight joint-space move the board makes from start to end."""
    s = np.asarray(start, dtype=np.float64)
    e = np.asarray(end, dtype=np.float64)
    problems = kin.model.limit_violations(e)
    if problems:
        return problems
    qs = joint_path_samples(s, e, int(joint_path_sample_counts(s, e)))
    points = kin.frame_points_batch(qs)
    flagged = points_flagged(kin, points)
    if not flagged.any():
        return []
    k = int(np.argmax(flagged))
    where = "at the target" if k == len(qs) - 1 else "on the way to the target"
    return [f"{_point_problems(kin, points[k])[0]} {where}"]
