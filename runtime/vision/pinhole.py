"""The camera's optics and where it sits on the arm: a pinhole model and a mount on the tool frame.

Mount (the kit's camera rides on the gripper): the optical centre is the tool point (`tool0`, J5's
origin) plus `offset_mm` in the tool frame, and the optical axis is the tool's x axis. With J5 = 0 and
`roll_deg` = 0 the image is upright: image right is the tool's -y, image down the tool's -z. Camera
coordinates follow OpenCV: x right, y down, z forward.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

# The kit's USB camera: 640x480 at 30 frames/s; about 60 degrees across (an assumption: measure yours
# by viewing a ruler at a known distance, and set hfov_deg).
DEFAULT_WIDTH = 640
DEFAULT_HEIGHT = 480
DEFAULT_HFOV_DEG = 60.0


@dataclass(frozen=True)
class Pinhole:
    """A pinhole camera with square pixels and the principal point at the image centre."""

    width: int = DEFAULT_WIDTH
    height: int = DEFAULT_HEIGHT
    hfov_deg: float = DEFAULT_HFOV_DEG

    def __post_init__(self):
        if self.width <= 0 or self.height <= 0:
            raise ValueError(f"camera size must be positive, not {self.width}x{self.height}")
        if not 1.0 <= self.hfov_deg <= 170.0:
            raise ValueError(f"horizontal field of view {self.hfov_deg} deg outside 1..170")

    @property
    def focal_px(self) -> float:
        return (self.width / 2.0) / math.tan(math.radians(self.hfov_deg) / 2.0)

    @property
    def vfov_deg(self) -> float:
        return math.degrees(2.0 * math.atan((self.height / 2.0) / self.focal_px))

    def scaled_to(self, width: int, height: int) -> "Pinhole":
        """The same optics for a frame of another size (the field of view stays)."""
        if (width, height) == (self.width, self.height):
            return self
        return Pinhole(width, height, self.hfov_deg)

    def ray(self, x_px: float, y_px: float) -> np.ndarray:
        """Direction (camera coordinates, not normalised, z = 1) through a pixel position.

        Pixel positions are continuous: pixel i covers [i, i+1), so the image centre is (w/2, h/2).
        """
        f = self.focal_px
        return np.array([(x_px - self.width / 2.0) / f, (y_px - self.height / 2.0) / f, 1.0])

    def angles_deg(self, x_px: float, y_px: float) -> tuple[float, float]:
        """Angles of a pixel off the optical axis: (right of centre, below centre), in degrees."""
        r = self.ray(x_px, y_px)
        return math.degrees(math.atan(r[0])), math.degrees(math.atan(r[1]))


@dataclass(frozen=True)
class Mount:
    """Where the camera sits relative to the tool frame (see the module docstring)."""

    offset_mm: tuple[float, float, float] = (0.0, 0.0, 0.0)
    roll_deg: float = 0.0  # rotation of the image about the optical axis

    def camera_pose(self, tool_pose: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(centre in world mm, 3x3 rotation whose columns are camera right, down, forward in world)."""
        rot = tool_pose[:3, :3]
        centre = tool_pose[:3, 3] + rot @ np.asarray(self.offset_mm, dtype=np.float64)
        right, down, forward = -rot[:, 1], -rot[:, 2], rot[:, 0]
        if self.roll_deg:
            c, s = math.cos(math.radians(self.roll_deg)), math.sin(math.radians(self.roll_deg))
            right, down = c * right + s * down, -s * right + c * down
        return centre, np.column_stack([right, down, forward])
