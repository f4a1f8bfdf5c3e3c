"""Closed-form inverse kinematics of the 5-axis arm.

A 5-axis arm cannot take every orientation: the tool's yaw is the base angle. So the natural target
is a tool point plus a pitch (q2+q3+q4) and a roll (q5). The base angle follows from the point (front,
or flipped by 180 deg and reaching back over the base); the wrist point is the tool point minus the
tool offset along the pitch; a two-link solve gives the shoulder and elbow (elbow up or down).

The flipped base reaches the same tool pose with the other Euler solution: Rz(q1) Ry(p) Rx(r) equals
Rz(q1+180) Ry(180-p) Rx(r+180), so on that branch the joint-sum pitch is 180-p and the roll r+180.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .euler import euler_zyx
from .fk import ChainGeometry

SINGULAR_MM = 1e-6  # tool point this close to the base axis: the base angle is free
STRAIGHT_TOL = 1e-9  # |cos q3| beyond 1 by more than this: out of reach


@dataclass(frozen=True)
class IKSolution:
    joints_deg: tuple[float, ...]
    within_limits: bool
    base_flipped: bool
    elbow_up: bool
    violations: tuple[str, ...] = ()
    singular: str | None = None  # "base" (point on the base axis) or "elbow" (arm stretched)


@dataclass(frozen=True)
class IKResult:
    solutions: tuple[IKSolution, ...]
    reason: str | None = None  # why there is no solution within limits, for the user
    orientation_error_deg: float = 0.0  # for full poses: angle to the nearest reachable orientation
    pitch_deg: float = 0.0
    roll_deg: float = 0.0

    @property
    def valid(self) -> tuple[IKSolution, ...]:
        return tuple(s for s in self.solutions if s.within_limits)

    def nearest(self, joints_deg) -> IKSolution | None:
        """The valid solution closest to a joint vector (the RoboDK joints given beside a pose)."""
        ref = np.asarray(joints_deg, dtype=np.float64)
        candidates = self.valid or self.solutions
        if not candidates:
            return None
        return min(candidates, key=lambda s: float(np.max(np.abs(np.asarray(s.joints_deg) - ref))))


def _planar(geometry: ChainGeometry, reach: float, height: float, pitch: float):
    """Shoulder/elbow/wrist angles for a tool point at (reach, height) in the arm's plane.

    Returns a list of (q2, q3, q4, elbow_up, stretched) or a string explaining why none exists.
    """
    g = geometry
    wu = reach - g.tool_mm * math.cos(pitch)
    ww = height + g.tool_mm * math.sin(pitch) - g.shoulder_height_mm
    d2 = wu * wu + ww * ww
    c3 = (d2 - g.upper_arm_mm ** 2 - g.forearm_mm ** 2) / (2 * g.upper_arm_mm * g.forearm_mm)
    if c3 > 1 + STRAIGHT_TOL or c3 < -1 - STRAIGHT_TOL:
        far = math.hypot(wu, ww)  # (d2 overflows for a point 1e200 mm away; hypot does not)
        shown = f"{far:.1f}" if far < 1e9 else f"{far:.3g}"
        return (f"out of reach: wrist point {shown} mm from the shoulder, the arm reaches "
                f"{abs(g.upper_arm_mm - g.forearm_mm):.1f}..{g.upper_arm_mm + g.forearm_mm:.1f} mm")
    c3 = max(-1.0, min(1.0, c3))
    stretched = abs(abs(c3) - 1.0) < 1e-9
    alpha = math.atan2(wu, ww)  # direction of the wrist point, measured from vertical
    out = []
    for sign in ((1,) if stretched else (1, -1)):
        q3 = sign * math.acos(c3)
        q2 = alpha - math.atan2(g.forearm_mm * math.sin(q3), g.upper_arm_mm + g.forearm_mm * math.cos(q3))
        q4 = pitch - q2 - q3
        # elbow up: the elbow lies above the straight shoulder-wrist line
        eu, ew = g.upper_arm_mm * math.sin(q2), g.upper_arm_mm * math.cos(q2)
        elbow_up = ew > ww * eu / wu if abs(wu) > 1e-9 else q3 > 0
        out.append((q2, q3, q4, elbow_up, stretched))
    return out


def solve(model, geometry: ChainGeometry, position_mm, pitch_deg: float, roll_deg: float) -> IKResult:
    """Every joint solution for a tool point, pitch and roll, each marked within limits or not."""
    x, y, z = (float(v) for v in position_mm)
    if not all(math.isfinite(v) for v in (x, y, z, pitch_deg, roll_deg)):
        return IKResult((), "target is not a finite number", pitch_deg=pitch_deg, roll_deg=roll_deg)
    r = math.hypot(x, y)
    singular = None
    if r < SINGULAR_MM:
        base = 0.0
        singular = "base"
    else:
        base = math.degrees(math.atan2(y, x))
    solutions: list[IKSolution] = []
    reasons: list[str] = []
    for flipped in (False, True):
        q1 = math.remainder(base + (180.0 if flipped else 0.0), 360.0)
        pitch = math.radians(180.0 - pitch_deg if flipped else pitch_deg)
        roll = roll_deg + 180.0 if flipped else roll_deg
        planar = _planar(geometry, -r if flipped else r, z, pitch)
        if isinstance(planar, str):
            reasons.append(planar)
            continue
        for q2, q3, q4, elbow_up, stretched in planar:
            q = (q1, math.degrees(q2), math.degrees(q3), math.degrees(q4), roll)
            q = tuple(_fold(model, i, math.remainder(v, 360.0)) for i, v in enumerate(q))
            problems = tuple(model.limit_violations(q))
            solutions.append(IKSolution(q, not problems, flipped, elbow_up, problems,
                                        singular or ("elbow" if stretched else None)))
    solutions = _unique(solutions)
    reason = None
    if not solutions:
        reason = reasons[0] if reasons else "no solution"
    elif not any(s.within_limits for s in solutions):
        reason = "joint limit: " + "; ".join(min(solutions, key=lambda s: len(s.violations)).violations)
    return IKResult(tuple(solutions), reason, pitch_deg=pitch_deg, roll_deg=roll_deg)


def _fold(model, index: int, value: float) -> float:
    """Bring a wrapped angle into its limits by a whole turn when that is possible."""
    joint = model.joints[index]
    for k in (0, -1, 1):
        v = value + 360.0 * k
        if joint.within_limits(v):
            return v
    return value


def _unique(solutions: list[IKSolution]) -> list[IKSolution]:
    seen, out = set(), []
    for s in solutions:
        key = tuple(round(v, 9) for v in s.joints_deg)
        if key not in seen:
            seen.add(key)
            out.append(s)
    out.sort(key=lambda s: (not s.within_limits, s.base_flipped, not s.elbow_up))
    return out


def nearest_reachable_orientation(rotation_in_arm_plane: np.ndarray) -> tuple[float, float, float]:
    """(pitch, roll, error) in radians: the Ry(pitch) Rx(roll) closest to a rotation.

    The rotation is the target seen from the arm's plane (Rz(-q1) R). Starts from the Euler split and
    improves it by alternating exact maximisations of trace(M^T Ry(p) Rx(r)), each closed form.
    """
    m = np.asarray(rotation_in_arm_plane, dtype=np.float64)
    best = None
    for _, theta, psi in euler_zyx(m):
        p, r = theta, psi
        for _ in range(50):
            n = _ry(p).T @ m
            r = math.atan2(n[2, 1] - n[1, 2], n[1, 1] + n[2, 2])
            k = m @ _rx(r).T
            p_new = math.atan2(k[0, 2] - k[2, 0], k[0, 0] + k[2, 2])
            if abs(p_new - p) < 1e-14:
                p = p_new
                break
            p = p_new
        err = _rotation_angle(m.T @ _ry(p) @ _rx(r))
        if best is None or err < best[2] - 1e-12:
            best = (p, r, err)
    return best


def solve_pose(model, geometry: ChainGeometry, pose) -> IKResult:
    """IK for a full 4x4 tool pose (mm), with the angle to the nearest orientation the arm can take.

    The base angle follows from the point, so the reachable orientations are Rz(q1) Ry(p) Rx(r);
    the target's rotation seen from the arm's plane gives the nearest p and r.
    """
    t = np.asarray(pose, dtype=np.float64)
    if t.shape != (4, 4) or not np.all(np.isfinite(t)):
        return IKResult((), "target is not a finite 4x4 pose")
    x, y = t[0, 3], t[1, 3]
    base = math.atan2(y, x) if math.hypot(x, y) >= SINGULAR_MM else 0.0
    pitch, roll, err = nearest_reachable_orientation(_rz(-base) @ t[:3, :3])
    result = solve(model, geometry, t[:3, 3], math.degrees(pitch), math.degrees(roll))
    return IKResult(result.solutions, result.reason, orientation_error_deg=math.degrees(err),
                    pitch_deg=result.pitch_deg, roll_deg=result.roll_deg)


def _rotation_angle(r: np.ndarray) -> float:
    """Angle of a rotation matrix; atan2 keeps it accurate near zero, where acos is not."""
    axis = (r[2, 1] - r[1, 2], r[0, 2] - r[2, 0], r[1, 0] - r[0, 1])
    return math.atan2(math.hypot(*axis), float(np.trace(r)) - 1.0)


def _rz(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])


def _ry(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def _rx(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def fold_batch(q_deg: np.ndarray, lower, upper) -> np.ndarray:
    """Per element, the first of q, q-360, q+360 inside the limits (q itself when none is)."""
    lo, hi = np.asarray(lower), np.asarray(upper)
    out = q_deg.copy()
    placed = (q_deg >= lo - 1e-9) & (q_deg <= hi + 1e-9)
    for k in (-360.0, 360.0):
        shifted = q_deg + k
        fits = ~placed & (shifted >= lo - 1e-9) & (shifted <= hi + 1e-9)
        out[fits] = shifted[fits]
        placed |= fits
    return out


def solve_batch(geometry: ChainGeometry, positions_mm: np.ndarray, pitch_deg: np.ndarray,
                roll_deg: np.ndarray, base_flipped: bool, elbow_sign: int,
                lower=None, upper=None) -> tuple[np.ndarray, np.ndarray]:
    """One IK branch for many targets at once (path validation). Returns joints (N,5) deg and reachable (N,).

    `elbow_sign` is the sign of q3 on the branch. Unreachable rows hold NaN.
    """
    p = np.asarray(positions_mm, dtype=np.float64)
    g = geometry
    r = np.hypot(p[:, 0], p[:, 1])
    q1 = np.arctan2(p[:, 1], p[:, 0])
    pitch_deg = np.asarray(pitch_deg, dtype=np.float64)
    roll_deg = np.asarray(roll_deg, dtype=np.float64)
    if base_flipped:
        q1 = q1 + np.pi
        r = -r
        pitch_deg = 180.0 - pitch_deg
        roll_deg = roll_deg + 180.0
    q1 = np.remainder(q1 + np.pi, 2 * np.pi) - np.pi
    pitch = np.radians(pitch_deg)
    wu = r - g.tool_mm * np.cos(pitch)
    ww = p[:, 2] + g.tool_mm * np.sin(pitch) - g.shoulder_height_mm
    c3 = (wu * wu + ww * ww - g.upper_arm_mm ** 2 - g.forearm_mm ** 2) / (2 * g.upper_arm_mm * g.forearm_mm)
    reachable = np.abs(c3) <= 1 + STRAIGHT_TOL
    q3 = elbow_sign * np.arccos(np.clip(c3, -1.0, 1.0))
    q2 = np.arctan2(wu, ww) - np.arctan2(g.forearm_mm * np.sin(q3), g.upper_arm_mm + g.forearm_mm * np.cos(q3))
    q4 = pitch - q2 - q3
    q = np.degrees(np.stack([q1, q2, q3, q4, np.zeros_like(q1)], axis=1))
    q[:, 4] = roll_deg
    q = np.remainder(q + 180.0, 360.0) - 180.0
    if lower is not None:
        q = fold_batch(q, lower, upper)
    q[~reachable] = np.nan
    return q, reachable
