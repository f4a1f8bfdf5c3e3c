"""Pose conventions of RoboDK programs, as 4x4 numpy matrices (mm, degrees).

`posepp` is the `p(...)` of today's intermediate files and the `Pose([...])` of 2017 ones:
transl(x,y,z) * rotz(a) * roty(b) * rotx(c), the KUKA XYZABC convention.
`pose_xyz` is robomath's six-argument `Pose(x,y,z,rx,ry,rz)`: transl * rotx * roty * rotz.
"""
from __future__ import annotations

import math

import numpy as np

IDENTITY = np.eye(4)
IDENTITY.setflags(write=False)


def _rot(axis: str, deg: float) -> np.ndarray:
    c, s = math.cos(math.radians(deg)), math.sin(math.radians(deg))
    m = np.eye(4)
    if axis == "x":
        m[1:3, 1:3] = [[c, -s], [s, c]]
    elif axis == "y":
        m[0, 0], m[0, 2], m[2, 0], m[2, 2] = c, s, -s, c
    else:
        m[0:2, 0:2] = [[c, -s], [s, c]]
    return m


def transl(x: float, y: float, z: float) -> np.ndarray:
    m = np.eye(4)
    m[:3, 3] = (x, y, z)
    return m


def posepp(x: float, y: float, z: float, a: float, b: float, c: float) -> np.ndarray:
    """RoboDK's PosePP: transl * rotz(a) * roty(b) * rotx(c), in closed form (readers call it per move)."""
    ca, sa = math.cos(math.radians(a)), math.sin(math.radians(a))
    cb, sb = math.cos(math.radians(b)), math.sin(math.radians(b))
    cc, sc = math.cos(math.radians(c)), math.sin(math.radians(c))
    return np.array([
        [ca * cb, ca * sb * sc - sa * cc, ca * sb * cc + sa * sc, x],
        [sa * cb, sa * sb * sc + ca * cc, sa * sb * cc - ca * sc, y],
        [-sb, cb * sc, cb * cc, z],
        [0.0, 0.0, 0.0, 1.0],
    ])


def posepp_batch(rows: np.ndarray) -> np.ndarray:
    """posepp of every row (N,6) as (N,4,4), to the last bit: the same sin and cos (math's) and the same
    products in the same order, only done on arrays."""
    rows = np.asarray(rows, dtype=np.float64).reshape(-1, 6)

    def trig(col: int):
        rad = list(map(math.radians, rows[:, col].tolist()))
        return (np.fromiter(map(math.cos, rad), np.float64, len(rad)),
                np.fromiter(map(math.sin, rad), np.float64, len(rad)))

    (ca, sa), (cb, sb), (cc, sc) = trig(3), trig(4), trig(5)
    m = np.zeros((len(rows), 4, 4))
    m[:, 0, 0], m[:, 0, 1], m[:, 0, 2] = ca * cb, ca * sb * sc - sa * cc, ca * sb * cc + sa * sc
    m[:, 1, 0], m[:, 1, 1], m[:, 1, 2] = sa * cb, sa * sb * sc + ca * cc, sa * sb * cc - ca * sc
    m[:, 2, 0], m[:, 2, 1], m[:, 2, 2] = -sb, cb * sc, cb * cc
    m[:, :3, 3] = rows[:, :3]
    m[:, 3, 3] = 1.0
    return m


def xyzrpw(x: float, y: float, z: float, r: float, p: float, w: float) -> np.ndarray:
    """robomath.xyzrpw_2_pose: transl * rotz(w) * roty(p) * rotx(r)."""
    return posepp(x, y, z, w, p, r)


def pose_xyz(x: float, y: float, z: float, rx: float, ry: float, rz: float) -> np.ndarray:
    """robomath.Pose with six arguments: transl * rotx(rx) * roty(ry) * rotz(rz)."""
    return transl(x, y, z) @ _rot("x", rx) @ _rot("y", ry) @ _rot("z", rz)


def pose_from_pitch_roll(x: float, y: float, z: float, pitch: float, roll: float) -> np.ndarray:
    """The tool pose this arm takes at a point with a pitch and roll: yaw follows the base."""
    yaw = math.degrees(math.atan2(y, x)) if math.hypot(x, y) > 1e-9 else 0.0
    return transl(x, y, z) @ _rot("z", yaw) @ _rot("y", pitch) @ _rot("x", roll)


def to_posepp(pose: np.ndarray) -> tuple[float, float, float, float, float, float]:
    """The six numbers p(x,y,z,a,b,c) of a pose (a, c are chosen with b in [-90, 90])."""
    r = pose[:3, :3]
    b = math.asin(max(-1.0, min(1.0, -r[2, 0])))
    if abs(math.cos(b)) > 1e-9:
        a = math.atan2(r[1, 0], r[0, 0])
        c = math.atan2(r[2, 1], r[2, 2])
    else:  # gimbal lock: fold the rotation about z into c
        a = 0.0
        c = math.atan2(-r[1, 2], r[1, 1]) if b > 0 else math.atan2(-r[1, 2], r[1, 1])
    x, y, z = pose[:3, 3]
    return (float(x), float(y), float(z), math.degrees(a), math.degrees(b), math.degrees(c))


def invert(pose: np.ndarray) -> np.ndarray:
    """Inverse of a rigid transform."""
    out = np.eye(4)
    r = pose[:3, :3]
    out[:3, :3] = r.T
    out[:3, 3] = -r.T @ pose[:3, 3]
    return out


def rotation_angle_deg(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Angle between rotations a (...,3,3) and b (...,3,3), degrees, accurate near zero."""
    m = np.einsum("...ji,...jk->...ik", a, b)
    axis = np.stack([m[..., 2, 1] - m[..., 1, 2], m[..., 0, 2] - m[..., 2, 0], m[..., 1, 0] - m[..., 0, 1]], -1)
    trace = m[..., 0, 0] + m[..., 1, 1] + m[..., 2, 2]
    return np.degrees(np.arctan2(np.linalg.norm(axis, axis=-1), trace - 1.0))
