"""Timing and interpolation of moves: the one planner the robot and the preview share.

The coprocessor takes one all-servo move at a time with a duration and drives every servo at constant
speed to arrive together. So a move is planned as timed segments:
- a joint move is one segment whose duration is that of a trapezoidal profile (programmed speed and
  acceleration, capped by each joint's maximum speed) over the largest joint change;
- a linear or circular move is sampled in Cartesian space (position exactly, pitch and roll interpolated,
  yaw following the base), solved with IK on the branch of the start pose, and cut into segments of at
  least 100 ms, because streaming shorter commands makes the servos pulse.
Segments whose joints change by less than half a degree are merged into the next.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple, Sequence

import numpy as np

from ..kinematics import Kinematics
from ..robot import CartesianTarget, MotionRefused, Speed
from .checks import within_limits

MIN_SEGMENT_S = 0.1
MIN_CHANGE_DEG = 0.5
GRIPPER_SPEED_DEG_S = 180.0
MAX_STEP_DEG = 20.0  # a joint turning more than this between path samples 1 mm apart: a branch jump
MAX_PATH_SAMPLES = 100_000  # far beyond any path in the arm's reach; a target 1e12 mm away must not allocate


class Segment(NamedTuple):  # a named tuple, not a dataclass: a long program's preview makes ~10^5 of them
    """Move every joint linearly to `joints_deg` (and the gripper to `gripper_deg`) in `duration_s`."""

    joints_deg: tuple[float, ...]
    gripper_deg: float
    duration_s: float


def trapezoid_time(distance: float, max_speed: float, accel: float) -> float:
    """Time to cover `distance` from rest to rest with a speed and acceleration bound."""
    if distance <= 0:
        return 0.0
    if accel <= 0 or not math.isfinite(accel):
        return distance / max_speed
    if distance <= max_speed * max_speed / accel:  # never reaches full speed: a triangle
        return 2.0 * math.sqrt(distance / accel)
    return distance / max_speed + max_speed / accel


def trapezoid_times(distance: np.ndarray, max_speed: float, accel: float) -> np.ndarray:
    """trapezoid_time of many distances at once (a positive, finite acceleration)."""
    d = np.asarray(distance, dtype=np.float64)
    triangle = d <= max_speed * max_speed / accel
    times = np.where(triangle, 2.0 * np.sqrt(np.where(triangle, d, 0.0) / accel), d / max_speed + max_speed / accel)
    return np.where(d <= 0, 0.0, times)


def trapezoid_fraction(t: np.ndarray, distance: float, max_speed: float, accel: float) -> np.ndarray:
    """Fraction of the distance covered at times t along the profile that trapezoid_time times."""
    if accel <= 0 or not math.isfinite(accel):
        total = trapezoid_time(distance, max_speed, accel)
        return np.ones_like(t) if total == 0.0 else np.clip(t, 0.0, total) / total
    return trapezoid_fractions(np.asarray(t, dtype=np.float64)[None], np.array([distance]), max_speed, accel)[0]


def trapezoid_fractions(t: np.ndarray, distance: np.ndarray, max_speed: float, accel: float) -> np.ndarray:
    """trapezoid_fraction of many profiles at once: times (N,K), distances (N,), a positive finite
    acceleration; row by row the same values."""
    total = trapezoid_times(distance, max_speed, accel)[:, None]
    d = distance[:, None]
    t = np.clip(t, 0.0, total)
    ramp = np.minimum(max_speed / accel, total / 2.0)
    peak = accel * ramp
    with np.errstate(invalid="ignore", divide="ignore"):
        s = np.where(t < ramp, 0.5 * accel * t * t,
                     np.where(t <= total - ramp, 0.5 * accel * ramp * ramp + peak * (t - ramp),
                              d - 0.5 * accel * (total - t) ** 2))
        return np.where(total == 0.0, 1.0, s / d)


def _positive(value: float, what: str) -> float:
    if not (math.isfinite(value) and value > 0):
        raise MotionRefused(f"{what} must be a positive number, not {value}")
    return value


def joint_move_time(kin: Kinematics, start: Sequence[float], end: Sequence[float], speed: Speed,
                    tool_speed_cap_mm_s: float | None = None) -> float:
    """Duration of a joint move: the slowest joint under its own cap sets the pace for all."""
    v = _positive(speed.joint_deg_s, "joint speed")
    a = _positive(speed.joint_accel_deg_s2, "joint acceleration")
    delta = np.abs(np.asarray(end, dtype=np.float64) - np.asarray(start, dtype=np.float64))
    duration = 0.0
    for change, joint in zip(delta, kin.model.joints):
        duration = max(duration, trapezoid_time(float(change), min(v, joint.max_speed_deg_s), a))
    if tool_speed_cap_mm_s is not None:
        duration = max(duration, _tool_path_length(kin, start, end) / tool_speed_cap_mm_s)
    return duration


def _tool_path_length(kin: Kinematics, start, end, step_deg: float = 1.0) -> float:
    """Length of the tool's path (mm) when every joint moves linearly from start to end."""
    s = np.asarray(start, dtype=np.float64)
    e = np.asarray(end, dtype=np.float64)
    n = max(2, int(np.ceil(np.max(np.abs(e - s)) / step_deg)) + 1)
    pts = kin.positions_batch(s + np.linspace(0.0, 1.0, n)[:, None] * (e - s))
    return float(np.sum(np.linalg.norm(np.diff(pts, axis=0), axis=1)))


def plan_joint_move(kin: Kinematics, start, end, gripper_deg: float, speed: Speed,
                    tool_speed_cap_mm_s: float | None = None) -> list[Segment]:
    duration = joint_move_time(kin, start, end, speed, tool_speed_cap_mm_s)
    if duration == 0.0:
        return []
    return [Segment(tuple(float(v) for v in end), gripper_deg, duration)]


def plan_gripper(current_deg: float, target_deg: float, joints_deg) -> list[Segment]:
    change = abs(target_deg - current_deg)
    if change == 0:
        return []
    return [Segment(tuple(float(v) for v in joints_deg), target_deg,
                    max(MIN_SEGMENT_S, change / GRIPPER_SPEED_DEG_S))]


@dataclass(frozen=True)
class CartesianPath:
    """Points sampled along a linear or circular tool path, with pitch and roll at each."""

    positions: np.ndarray  # (N,3) mm
    pitch_deg: np.ndarray  # (N,)
    roll_deg: np.ndarray  # (N,)

    @property
    def length_mm(self) -> float:
        return float(np.sum(np.linalg.norm(np.diff(self.positions, axis=0), axis=1)))


def target_of(kin: Kinematics, joints_deg) -> CartesianTarget:
    """The Cartesian target a joint vector reaches (front-branch pitch, as IK takes it)."""
    return targets_of(kin, np.asarray(joints_deg, dtype=np.float64).reshape(1, 5))[0]


# Where the closed form of targets_of is left to the full pose IK: the tool point this near the base axis
# (the base angle is then free), or a pitch or roll this near the +-180 deg seam (the side it lands on).
_NEAR_AXIS_MM = 1e-3
_NEAR_SEAM_DEG = 1e-3


def targets_of(kin: Kinematics, joints_deg: np.ndarray) -> list[CartesianTarget]:
    """target_of for many joint vectors (N,5) at once, row by row the same values whatever N is."""
    points, pitch, roll = target_arrays(kin, joints_deg)
    return [CartesianTarget(tuple(p), a, b) for p, a, b in zip(points.tolist(), pitch.tolist(), roll.tolist())]


def target_arrays(kin: Kinematics, joints_deg: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """targets_of as arrays: tool points (N,3), pitch and roll (N,).

    FK gives the orientation Rz(q1) Ry(q2+q3+q4) Rx(q5). With the tool point in front of the base the
    front-branch pitch and roll are J2+J3+J4 and J5; reaching back over the base they are 180-(J2+J3+J4)
    and J5+180 (the other Euler solution). Near the base axis or the +-180 deg seam, the pose IK says."""
    q = np.asarray(joints_deg, dtype=np.float64).reshape(-1, 5)
    points = kin.positions_batch(q)
    q1 = np.radians(q[:, 0])
    radial = points[:, 0] * np.cos(q1) + points[:, 1] * np.sin(q1)
    front = radial > 0
    pitch = _wrap_deg(np.where(front, q[:, 1] + q[:, 2] + q[:, 3], 180.0 - (q[:, 1] + q[:, 2] + q[:, 3])))
    roll = _wrap_deg(np.where(front, q[:, 4], q[:, 4] + 180.0))
    with np.errstate(invalid="ignore"):
        closed = ((np.abs(radial) >= _NEAR_AXIS_MM) & (np.abs(pitch) <= 180.0 - _NEAR_SEAM_DEG)
                  & (np.abs(roll) <= 180.0 - _NEAR_SEAM_DEG))
    for i in np.flatnonzero(~closed).tolist():
        pose = kin.fk(q[i])
        result = kin.ik_pose(pose)
        points[i], pitch[i], roll[i] = pose[:3, 3], result.pitch_deg, result.roll_deg
    return points, pitch, roll


def _wrap_deg(a: np.ndarray) -> np.ndarray:
    return np.remainder(a + 180.0, 360.0) - 180.0


def _angle_path(a: float, b: float, t: np.ndarray) -> np.ndarray:
    return a + (b - a) * t


def sample_linear(start: CartesianTarget, end: CartesianTarget, step_mm: float = 1.0,
                  step_deg: float = 1.0) -> CartesianPath:
    p0, p1 = np.asarray(start.position_mm, float), np.asarray(end.position_mm, float)
    angle_change = max(abs(end.pitch_deg - start.pitch_deg), abs(end.roll_deg - start.roll_deg))
    distance = float(np.sqrt(np.sum((p1 - p0) * (p1 - p0))))  # as sample_counts computes it
    n = _sample_count(max(2, math.ceil(max(distance / step_mm, angle_change / step_deg)) + 1))
    t = np.linspace(0.0, 1.0, n)
    return CartesianPath(p0 + t[:, None] * (p1 - p0), _angle_path(start.pitch_deg, end.pitch_deg, t),
                         _angle_path(start.roll_deg, end.roll_deg, t))


def sample_counts(p0: np.ndarray, p1: np.ndarray, pitch0: np.ndarray, pitch1: np.ndarray, roll0: np.ndarray,
                  roll1: np.ndarray) -> np.ndarray:
    """How many samples sample_linear takes on each of many paths (floats: NaN or beyond MAX_PATH_SAMPLES
    where it refuses), from their start and end points (N,3), pitches and rolls (N,)."""
    d = p1 - p0
    angle_change = np.maximum(np.abs(pitch1 - pitch0), np.abs(roll1 - roll0))
    with np.errstate(invalid="ignore"):
        return np.maximum(2.0, np.ceil(np.maximum(np.sqrt(np.sum(d * d, axis=1)), angle_change)) + 1)


def _sample_count(n: float) -> int:
    if not n <= MAX_PATH_SAMPLES:  # (NaN too)
        raise MotionRefused(f"the path would take {n:.3g} samples: the target is far outside the arm's reach")
    return int(n)


def circle_through(p0: np.ndarray, p1: np.ndarray, p2: np.ndarray):
    """Centre, radius, in-plane axes and the swept angles to the via and end points; None if collinear."""
    a, b = p1 - p0, p2 - p0
    normal = np.cross(a, b)
    nn = float(normal @ normal)
    if nn < 1e-9 * max(1.0, float(a @ a) * float(b @ b)):
        return None
    centre = p0 + (np.cross(normal, a) * float(b @ b) + np.cross(b, normal) * float(a @ a)) / (2.0 * nn)
    radius = float(np.linalg.norm(p0 - centre))
    u = (p0 - centre) / radius
    v = np.cross(normal / math.sqrt(nn), u)

    def angle(p):
        d = p - centre
        return math.atan2(float(d @ v), float(d @ u)) % (2 * math.pi)

    return centre, radius, u, v, angle(p1), angle(p2)


def sample_circular(start: CartesianTarget, via: CartesianTarget, end: CartesianTarget,
                    step_mm: float = 1.0, step_deg: float = 1.0) -> CartesianPath:
    """The arc from start through via to end. Collinear points give a straight line (documented)."""
    p0, p1, p2 = (np.asarray(t.position_mm, float) for t in (start, via, end))
    circle = circle_through(p0, p1, p2)
    if circle is None:
        return sample_linear(start, end, step_mm, step_deg)
    centre, radius, u, v, _, sweep = circle
    angle_change = max(abs(end.pitch_deg - start.pitch_deg), abs(end.roll_deg - start.roll_deg))
    n = _sample_count(max(3, math.ceil(max(radius * sweep / step_mm, angle_change / step_deg)) + 1))
    t = np.linspace(0.0, 1.0, n)
    phi = sweep * t
    pts = centre + radius * (np.cos(phi)[:, None] * u + np.sin(phi)[:, None] * v)
    return CartesianPath(pts, _angle_path(start.pitch_deg, end.pitch_deg, t),
                         _angle_path(start.roll_deg, end.roll_deg, t))


BRANCHES = ((False, 1), (False, -1), (True, 1), (True, -1))  # (base flipped, elbow sign), in the order tried


def path_branch(kin: Kinematics, start: CartesianTarget, start_joints) -> tuple[bool, int] | None:
    """The IK branch a path from `start` takes: the one whose solution there is nearest the start joints
    (the first of BRANCHES on a tie), None when no branch reaches it."""
    p = np.asarray(start.position_mm, dtype=np.float64).reshape(1, 3)
    s = np.asarray(start_joints, dtype=np.float64)
    best = None
    for branch in BRANCHES:
        joints, ok = kin.ik_batch(p, start.pitch_deg, start.roll_deg, *branch)
        if not ok[0]:
            continue
        gap = float(np.max(np.abs(joints[0] - s)))
        if best is None or gap < best[0]:
            best = (gap, branch)
    return None if best is None else best[1]


def solve_path(kin: Kinematics, path: CartesianPath, start_joints) -> tuple[np.ndarray, np.ndarray]:
    """IK along a path on the branch of the start joints: (joints (N,5), reachable (N,))."""
    start = CartesianTarget(tuple(path.positions[0]), float(path.pitch_deg[0]), float(path.roll_deg[0]))
    branch = path_branch(kin, start, start_joints)
    if branch is None:
        return np.full((len(path.positions), 5), np.nan), np.zeros(len(path.positions), bool)
    return kin.ik_batch(path.positions, path.pitch_deg, path.roll_deg, *branch)


def plan_cartesian(kin: Kinematics, path: CartesianPath, start_joints, gripper_deg: float,
                   speed: Speed) -> list[Segment]:
    """Segments of at least 100 ms along a sampled path, timed by the linear speed and acceleration."""
    _positive(speed.linear_mm_s, "linear speed")
    _positive(speed.linear_accel_mm_s2, "linear acceleration")
    joints, ok = solve_path(kin, path, start_joints)
    path_problem = path_joint_problem(kin, path, joints, ok)
    if path_problem:
        raise MotionRefused(path_problem)
    return timed_segments(kin, path, joints, start_joints, gripper_deg, speed)


def _along(path: CartesianPath, i: int) -> float:
    """Distance (mm) along the path to sample i."""
    return float(np.sum(np.linalg.norm(np.diff(path.positions[: i + 1], axis=0), axis=1)))


def path_joint_problem(kin: Kinematics, path: CartesianPath, joints: np.ndarray, ok: np.ndarray) -> str | None:
    """Why the IK along a path cannot be driven (out of reach, out of the joint limits, a branch jump), or None."""
    if not ok.all():
        return f"path unreachable {_along(path, int(np.argmin(ok))):.1f} mm along the move"
    inside = within_limits(kin.model, joints)
    if not inside.all():  # the exact per-pose wording from the first pose the array test flags on
        for i in range(int(np.argmin(inside)), len(joints)):
            problems = kin.model.limit_violations(joints[i])
            if problems:
                return f"path leaves the joint limits {_along(path, i):.1f} mm along the move: {problems[0]}"
    steps = np.max(np.abs(np.diff(joints, axis=0)), axis=1) if len(joints) > 1 else np.zeros(0)
    if steps.size and steps.max() > MAX_STEP_DEG:
        i = int(np.argmax(steps))
        return (f"path jumps {steps[i]:.1f} deg between IK branches {_along(path, i + 1):.1f} mm along the move "
                "(singularity)")
    return None


def timed_segments(kin: Kinematics, path: CartesianPath, joints: np.ndarray, start_joints, gripper_deg: float,
                   speed: Speed) -> list[Segment]:
    """The segments along a path whose IK (`joints`) can be driven: a trapezoidal profile along the arc
    length (the angles ride along), cut into commands of at least MIN_SEGMENT_S."""
    return timed_segments_batch(kin, path.positions[None], path.pitch_deg[None], path.roll_deg[None],
                                np.asarray(joints)[None], np.asarray(start_joints, dtype=np.float64)[None],
                                gripper_deg, speed)[0]


def timed_segments_batch(kin: Kinematics, positions: np.ndarray, pitch: np.ndarray, roll: np.ndarray,
                         joints: np.ndarray, start_joints: np.ndarray, gripper_deg: float,
                         speed: Speed) -> list[list[Segment]]:
    """timed_segments for G paths of N samples each (positions (G,N,3), pitch and roll (G,N), joints
    (G,N,5), start joints (G,5)): every path's segments as if it were planned alone."""
    v, a = speed.linear_mm_s, speed.linear_accel_mm_s2
    groups, n = pitch.shape
    arc = np.zeros((groups, n))
    arc[:, 1:] = np.cumsum(np.linalg.norm(np.diff(positions, axis=1), axis=2), axis=1)
    length = arc[:, -1]
    linear = trapezoid_times(length, v, a)
    on_spot = np.zeros(groups)
    for i in np.flatnonzero(length == 0):  # reorientation on the spot: timed by the joints
        on_spot[i] = joint_move_time(kin, joints[i, 0], joints[i, -1], speed)
    angle_arc = np.maximum(np.abs(pitch[:, -1] - pitch[:, 0]), np.abs(roll[:, -1] - roll[:, 0]))
    total = np.maximum(np.maximum(linear, on_spot), angle_arc / max(speed.joint_deg_s, 1e-9))
    counts = np.maximum(1, np.floor(total / MIN_SEGMENT_S)).astype(int)
    paced = (length > 0) & (total == linear)  # by the linear profile; otherwise in even steps
    max_speeds = np.array([j.max_speed_deg_s for j in kin.model.joints])
    out: list[list[Segment]] = [[] for _ in range(groups)]
    for count in np.unique(counts[total > 0]).tolist():
        rows = np.flatnonzero((counts == count) & (total > 0))
        times = np.linspace(0.0, total[rows], count + 1, axis=1)[:, 1:]
        indices = _sample_indices(times, rows, paced, arc, total, length, v, a) if count > 1 else None
        last = start_joints[rows].copy()
        pending = np.zeros(len(rows))
        for k in range(1, count + 1):
            q = joints[rows, indices[:, k - 1]] if k < count else joints[rows, -1]
            pending = pending + total[rows] / count
            send = np.max(np.abs(q - last), axis=1) >= MIN_CHANGE_DEG if k < count else np.ones(len(rows), bool)
            duration = np.maximum(pending, np.max(np.abs(q - last) / max_speeds, axis=1))
            sent = np.flatnonzero(send)
            for row, joints_sent, seconds in zip(rows[sent].tolist(), q[sent].tolist(), duration[sent].tolist()):
                out[row].append(Segment(tuple(joints_sent), gripper_deg, seconds))
            last[send], pending[send] = q[send], 0.0
    return out


def _sample_indices(times: np.ndarray, rows: np.ndarray, paced: np.ndarray, arc: np.ndarray, total: np.ndarray,
                    length: np.ndarray, v: float, a: float) -> np.ndarray:
    """For each segment's end time, the path sample the arm is due at (rows' paths, times (R,K))."""
    n = arc.shape[1]
    even = np.linspace(0.0, 1.0, n)
    by_profile = paced[rows]
    wanted = times / total[rows][:, None]
    if by_profile.any():
        sel = rows[by_profile]
        wanted[by_profile] = trapezoid_fractions(times[by_profile], length[sel], v, a) * length[sel][:, None]
    progress = np.where(by_profile[:, None], arc[rows], even[None, :])  # (R,N), each row sorted
    wanted = wanted - 1e-12
    if progress.size * wanted.shape[1] <= 4_000_000:  # searchsorted on every row at once: how many are below
        below = np.count_nonzero(progress[:, None, :] < wanted[:, :, None], axis=2)
    else:
        below = np.array([np.searchsorted(p, w) for p, w in zip(progress, wanted)])
    return np.minimum(n - 1, below)


def interpolate(start, segment: Segment, start_gripper: float, elapsed_s: float) -> tuple[np.ndarray, float]:
    """Where a segment has taken the arm after `elapsed_s` (the board moves servos at constant speed)."""
    joints, gripper = interpolate_values(start, segment, start_gripper, elapsed_s)
    return np.array(joints, dtype=np.float64), gripper


def interpolate_values(start, segment: Segment, start_gripper: float,
                       elapsed_s: float) -> tuple[tuple[float, ...], float]:
    """interpolate as plain floats (the same arithmetic), for the recorder that keeps every command."""
    f = 1.0 if segment.duration_s <= 0 else min(1.0, max(0.0, elapsed_s / segment.duration_s))
    start = start.tolist() if isinstance(start, np.ndarray) else start
    joints = tuple([s + f * (e - s) for s, e in zip(start, segment.joints_deg)])
    return joints, start_gripper + f * (segment.gripper_deg - start_gripper)
