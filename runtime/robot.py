"""The two interfaces that the runtime's layers meet at.

    interpreter / pendant / tracker
              │  Motion (joint, linear and circular moves, gripper, I/O, waits, stop)
              ▼
        runtime.motion.MotionGate  ── limits, table plane, speed limits, stop, timing (planner)
              │  ServoDriver (one timed all-joint move at a time, readback, LED, buzzer)
              ▼
     runtime.motor.MotorModule over smbus2 (or over the coprocessor simulator) / KinematicSimDriver

Nothing below the gate ever receives an unchecked command; nothing above it talks to servos.
"""
from __future__ import annotations

import threading
import time
from dataclasses import dataclass
from typing import Protocol, Sequence, runtime_checkable

import numpy as np


class RobotFault(RuntimeError):
    """The arm cannot go on (bus errors after retries, a hung board). The message says what to check."""


class MotionRefused(ValueError):
    """A commanded move fails a check (limits, table plane, self-collision). Nothing was sent."""


class Stopped(Exception):
    """A stop was requested; the arm holds its pose."""


@dataclass(frozen=True)
class Speed:
    """Programmed speeds, as RASM's SPEED sets them (RoboDK's setSpeed/setSpeedJoints/...)."""

    joint_deg_s: float = 60.0
    joint_accel_deg_s2: float = 240.0
    linear_mm_s: float = 50.0
    linear_accel_mm_s2: float = 200.0


@dataclass(frozen=True)
class CartesianTarget:
    """A tool pose for a 5-axis arm: point (mm), pitch and roll (deg). The yaw follows the base."""

    position_mm: tuple[float, float, float]
    pitch_deg: float
    roll_deg: float


@dataclass(frozen=True)
class TrackResult:
    found: bool
    x: float = 0.0  # pixel centre of the object's box
    y: float = 0.0
    area: float = 0.0
    centred: bool = False


@runtime_checkable
class ServoDriver(Protocol):
    """The lowest layer: what the coprocessor can do. Angles are model joint angles in degrees."""

    def move(self, joints_deg: Sequence[float], gripper_deg: float, duration_ms: int) -> None:
        """Start one coordinated move of all joints and the gripper; returns at once."""

    def read_joints(self) -> tuple[np.ndarray, float]:
        """Where the servos are now: (five joint angles, gripper angle)."""

    def set_led(self, rgb: tuple[int, int, int]) -> None: ...

    def buzzer(self, tenths_of_second: int) -> None: ...

    def torque(self, on: bool) -> None: ...


@runtime_checkable
class Motion(Protocol):
    """What programs, the pendant and the tracker command. Every call passes the gate's checks."""

    def move_joints(self, joints_deg: Sequence[float], speed: Speed) -> None: ...

    def move_linear(self, target: CartesianTarget, speed: Speed) -> None: ...

    def move_circular(self, via: CartesianTarget, end: CartesianTarget, speed: Speed) -> None: ...

    def grip(self, angle_deg: float) -> None: ...

    def wait(self, ms: float) -> None: ...

    def joints(self) -> np.ndarray: ...

    def gripper(self) -> float: ...

    def stop(self) -> None: ...


_LONGEST_WAIT_S = 86_400.0  # well inside threading.TIMEOUT_MAX on every platform


class Clock:
    """Wall-clock time. Waits are interruptible, so that a stop takes effect at once."""

    def __init__(self):
        self._wake = threading.Event()

    def now(self) -> float:
        return time.monotonic()

    def sleep(self, seconds: float) -> bool:
        """Sleep; returns False early if interrupted."""
        if seconds <= 0:
            return not self._wake.is_set()
        end = time.monotonic() + seconds
        while True:  # in pieces: Event.wait overflows past threading.TIMEOUT_MAX (a WAIT of centuries)
            left = end - time.monotonic()
            if left <= 0:
                return True
            if self._wake.wait(min(left, _LONGEST_WAIT_S)):
                return False

    def interrupt(self) -> None:
        self._wake.set()

    def clear(self) -> None:
        self._wake.clear()


class VirtualClock(Clock):
    """Simulated time: sleeping advances it at once. Runs a long program in milliseconds."""

    def __init__(self, start: float = 0.0):
        super().__init__()
        self._t = start
        self._lock = threading.Lock()

    def now(self) -> float:
        with self._lock:
            return self._t

    def sleep(self, seconds: float) -> bool:
        if self._wake.is_set():
            return False
        self.advance(seconds)
        return True

    def advance(self, seconds: float) -> None:
        """Let time pass even while interrupted (the bus's own delays still take their time)."""
        with self._lock:
            self._t += max(0.0, seconds)


# Digital signals of the kit, as RASM's IO and RoboDK's setDO/waitDI address them.
SIGNAL_GRIPPER = 0  # 1 closes the gripper, 0 opens it (the robot description's closed/open angles)
SIGNAL_LED = 1  # 0 off, 1 white, or a 0xRRGGBB colour
SIGNAL_BUZZER = 2  # 0 off, n > 0 beeps n tenths of a second
FIRST_INPUT = 8  # 8..15: inputs set by the pendant's buttons or by the simulation
LAST_INPUT = 15


@runtime_checkable
class IOPort(Protocol):
    """Digital outputs (gripper, LED, buzzer) and inputs (pendant buttons, simulated signals)."""

    def set_signal(self, number: int, value: int) -> None: ...

    def wait_signal(self, number: int, value: int, timeout_ms: float) -> bool:
        """Block until input `number` equals `value`; False on timeout (timeout < 0: forever)."""


@runtime_checkable
class VisionPort(Protocol):
    """The colour tracker as programs use it (RASM's TRACK)."""

    def find(self, color: str) -> TrackResult: ...

    def follow(self, color: str, duration_ms: float, until_centred: bool) -> TrackResult: ...
