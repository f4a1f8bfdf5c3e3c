"""Euler angles of a rotation matrix, equations (2)-(4): R = Rz(phi) Ry(theta) Rx(psi).

Away from gimbal lock there are two solutions (theta and pi - theta); at R7 = +-1 the paper fixes
phi = 0 and folds the whole rotation about z into psi.
"""
from __future__ import annotations

import math

import numpy as np

GIMBAL_TOL = 1e-9


def rotation_zyx(phi: float, theta: float, psi: float) -> np.ndarray:
    """Equation (3): Rz(phi) Ry(theta) Rx(psi), radians."""
    cf, sf = math.cos(phi), math.sin(phi)
    ct, st = math.cos(theta), math.sin(theta)
    cs, ss = math.cos(psi), math.sin(psi)
    return np.array([
        [ct * cf, st * ss * cf - cs * sf, st * cs * cf + ss * sf],
        [ct * sf, st * ss * sf + cs * cf, st * cs * sf - ss * cf],
        [-st, ct * ss, ct * cs],
    ])


def euler_zyx(rotation) -> list[tuple[float, float, float]]:
    """Every (phi, theta, psi) in radians with Rz(phi) Ry(theta) Rx(psi) = rotation (eq. 4)."""
    r = np.asarray(rotation, dtype=np.float64)
    r1, r2, r3 = r[0, 0], r[0, 1], r[0, 2]
    r4 = r[1, 0]
    r7, r8, r9 = r[2, 0], r[2, 1], r[2, 2]
    if abs(abs(r7) - 1.0) > GIMBAL_TOL:
        solutions = []
        for theta in (-math.asin(r7), math.pi + math.asin(r7)):
            c = math.cos(theta)
            psi = math.atan2(r8 / c, r9 / c)
            phi = math.atan2(r4 / c, r1 / c)
            solutions.append((phi, _wrap(theta), psi))
        return solutions
    phi = 0.0  # any value: the paper's choice
    if r7 < 0:  # R7 = -1
        return [(phi, math.pi / 2, phi + math.atan2(r2, r3))]
    return [(phi, -math.pi / 2, -phi + math.atan2(-r2, -r3))]


def _wrap(angle: float) -> float:
    """Into (-pi, pi]."""
    wrapped = math.remainder(angle, 2 * math.pi)
    return math.pi if wrapped == -math.pi else wrapped
