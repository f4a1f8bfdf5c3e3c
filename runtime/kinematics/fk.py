"""Forward kinematics of the paper's chain, equation (1), as a numpy reference.

Every frame keeps the base orientation at zero ("universal method"), so the chain is
    T = [Rz(q1) | (0,0,d1)] [Ry(q2) | (0,0,d2)] [Ry(q3) | (0,0,d3)] [Ry(q4) | (0,0,d4)] [Rx(q5) | (l5,0,0)]
and it collapses to a closed form: the tool orientation is Rz(q1) Ry(q2+q3+q4) Rx(q5), and the tool point
lies in the vertical plane at yaw q1.  `chain_fk` multiplies the five matrices as the paper does;
`fk`/`fk_batch` evaluate the closed form, which equals the chain to rounding.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from robot_description import RobotModel


@dataclass(frozen=True)
class ChainGeometry:
    """The five offsets of equation (1), in mm, read from the robot description."""

    base_mm: float  # table to J1
    shoulder_mm: float  # J1 to J2 (the shoulder axis)
    upper_arm_mm: float
    forearm_mm: float
    tool_mm: float

    @classmethod
    def of(cls, model: RobotModel) -> "ChainGeometry":
        o = [j.origin_mm for j in model.joints]
        for i in range(4):
            if abs(o[i][0]) > 1e-9 or abs(o[i][1]) > 1e-9:
                raise ValueError(f"{model.joints[i].name}: origin must lie on z for the closed form")
        if abs(o[4][1]) > 1e-9 or abs(o[4][2]) > 1e-9:
            raise ValueError(f"{model.joints[4].name}: origin must lie on x for the closed form")
        return cls(o[0][2], o[1][2], o[2][2], o[3][2], o[4][0])

    @property
    def shoulder_height_mm(self) -> float:
        return self.base_mm + self.shoulder_mm


def reduce_turns(q_deg) -> np.ndarray:
    """Angles in degrees brought into (-360, 360) by whole turns, exactly (fmod does not round), so the
    trigonometry gets a small argument: radians(1e16) has lost every digit of the angle within its turn,
    fmod(1e16, 360) has not. FK(q) then equals FK(q mod 360) for every finite q; inf and NaN give NaN."""
    with np.errstate(invalid="ignore"):
        return np.fmod(np.asarray(q_deg, dtype=np.float64), 360.0)


def joint_matrices(geometry: ChainGeometry, q_rad) -> list[np.ndarray]:
    """The five 4x4 joint matrices of equation (1)."""
    q1, q2, q3, q4, q5 = q_rad
    g = geometry

    def rz(a, t):
        c, s = np.cos(a), np.sin(a)
        return np.array([[c, -s, 0, t[0]], [s, c, 0, t[1]], [0, 0, 1, t[2]], [0, 0, 0, 1.0]])

    def ry(a, t):
        c, s = np.cos(a), np.sin(a)
        return np.array([[c, 0, s, t[0]], [0, 1, 0, t[1]], [-s, 0, c, t[2]], [0, 0, 0, 1.0]])

    def rx(a, t):
        c, s = np.cos(a), np.sin(a)
        return np.array([[1, 0, 0, t[0]], [0, c, -s, t[1]], [0, s, c, t[2]], [0, 0, 0, 1.0]])

    return [rz(q1, (0, 0, g.base_mm)), ry(q2, (0, 0, g.shoulder_mm)), ry(q3, (0, 0, g.upper_arm_mm)),
            ry(q4, (0, 0, g.forearm_mm)), rx(q5, (g.tool_mm, 0, 0))]


def chain_fk(geometry: ChainGeometry, q_rad) -> np.ndarray:
    """Equation (1) as written: the product of the five joint matrices."""
    t = np.eye(4)
    for m in joint_matrices(geometry, q_rad):
        t = t @ m
    return t


def fk_batch(geometry: ChainGeometry, q_rad: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
    """Tool poses (N,4,4) for joint angles (N,5) in radians, by the closed form."""
    q = np.asarray(q_rad, dtype=np.float64)
    n = q.shape[0]
    t = np.empty((n, 4, 4)) if out is None else out
    s1, c1 = np.sin(q[:, 0]), np.cos(q[:, 0])
    a2 = q[:, 1]
    a3 = a2 + q[:, 2]
    pitch = a3 + q[:, 3]
    sp, cp = np.sin(pitch), np.cos(pitch)
    s5, c5 = np.sin(q[:, 4]), np.cos(q[:, 4])
    g = geometry
    reach = g.upper_arm_mm * np.sin(a2) + g.forearm_mm * np.sin(a3) + g.tool_mm * cp
    t[:, 0, 0] = c1 * cp
    t[:, 0, 1] = c1 * sp * s5 - s1 * c5
    t[:, 0, 2] = c1 * sp * c5 + s1 * s5
    t[:, 1, 0] = s1 * cp
    t[:, 1, 1] = s1 * sp * s5 + c1 * c5
    t[:, 1, 2] = s1 * sp * c5 - c1 * s5
    t[:, 2, 0] = -sp
    t[:, 2, 1] = cp * s5
    t[:, 2, 2] = cp * c5
    t[:, 0, 3] = c1 * reach
    t[:, 1, 3] = s1 * reach
    t[:, 2, 3] = g.shoulder_height_mm + g.upper_arm_mm * np.cos(a2) + g.forearm_mm * np.cos(a3) - g.tool_mm * sp
    t[:, 3, :3] = 0.0
    t[:, 3, 3] = 1.0
    return t


def positions_batch(geometry: ChainGeometry, q_rad: np.ndarray) -> np.ndarray:
    """Tool points (N,3) only: what path validation needs, without the rotation."""
    q = np.asarray(q_rad, dtype=np.float64)
    a2 = q[:, 1]
    a3 = a2 + q[:, 2]
    pitch = a3 + q[:, 3]
    g = geometry
    reach = g.upper_arm_mm * np.sin(a2) + g.forearm_mm * np.sin(a3) + g.tool_mm * np.cos(pitch)
    out = np.empty((q.shape[0], 3))
    out[:, 0] = np.cos(q[:, 0]) * reach
    out[:, 1] = np.sin(q[:, 0]) * reach
    out[:, 2] = (g.shoulder_height_mm + g.upper_arm_mm * np.cos(a2) + g.forearm_mm * np.cos(a3)
                 - g.tool_mm * np.sin(pitch))
    return out


def frame_points_batch(geometry: ChainGeometry, q_rad: np.ndarray) -> np.ndarray:
    """World points (N,5,3) of J2 (shoulder), J3 (elbow), J4 (wrist), J5 and the tool point.

    J5's origin is the tool point in equation (1), so the last two coincide; both are kept so that
    callers index frames by joint.
    """
    q = np.asarray(q_rad, dtype=np.float64)
    g = geometry
    c1, s1 = np.cos(q[:, 0]), np.sin(q[:, 0])
    a2 = q[:, 1]
    a3 = a2 + q[:, 2]
    pitch = a3 + q[:, 3]
    u = np.zeros((q.shape[0], 5))
    w = np.empty((q.shape[0], 5))
    w[:, 0] = g.shoulder_height_mm
    u[:, 1] = g.upper_arm_mm * np.sin(a2)
    w[:, 1] = w[:, 0] + g.upper_arm_mm * np.cos(a2)
    u[:, 2] = u[:, 1] + g.forearm_mm * np.sin(a3)
    w[:, 2] = w[:, 1] + g.forearm_mm * np.cos(a3)
    u[:, 3] = u[:, 2] + g.tool_mm * np.cos(pitch)
    w[:, 3] = w[:, 2] - g.tool_mm * np.sin(pitch)
    u[:, 4], w[:, 4] = u[:, 3], w[:, 3]
    return np.stack([c1[:, None] * u, s1[:, None] * u, w], axis=-1)
