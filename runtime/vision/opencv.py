"""The one module that imports OpenCV: the few image operations the vision code uses, on numpy arrays.

Images are uint8 arrays, (H, W, 3) BGR or (H, W) masks (255 = set). Points are (x, y) in pixels with
pixel i's centre at i; boxes are (x, y, w, h). Each function is a thin call: the detector runs them
per frame, so they add nothing but the call.
"""
from __future__ import annotations

from collections.abc import Sequence

import cv2
import numpy as np

Colour = int | Sequence[int]  # a mask value, or a (b, g, r) triple
Box = tuple[int, int, int, int]
FILLED = -1  # as a thickness: fill the shape
_SUBPIXEL_BITS = 4  # fractional points are drawn to 1/16 pixel


# ---------------------------------------------------------------- files and cameras
def decode(data: np.ndarray) -> np.ndarray | None:
    """The colour image in an encoded file's bytes (a uint8 array), or None if it is not one."""
    return cv2.imdecode(data, cv2.IMREAD_COLOR) if data.size else None


def encode(image: np.ndarray, suffix: str, jpeg_quality: int | None = None) -> bytes | None:
    """The bytes of an image file of the type `suffix` names (".png", ".jpg", ...); None if it cannot be."""
    params = [cv2.IMWRITE_JPEG_QUALITY, jpeg_quality] if jpeg_quality is not None else []
    ok, buf = cv2.imencode(suffix.lower(), image, params)
    return buf.tobytes() if ok else None


class Capture:
    """A camera device or a video file, read frame by frame."""

    def __init__(self, capture: cv2.VideoCapture):
        self._cap = capture

    def read(self) -> np.ndarray | None:
        ok, frame = self._cap.read()
        return frame if ok and frame is not None else None

    def request_format(self, width: int, height: int, fps: float) -> None:
        """Ask a camera for a frame size and rate, and for the newest frame rather than a backlog."""
        self._cap.set(cv2.CAP_PROP_FRAME_WIDTH, width)
        self._cap.set(cv2.CAP_PROP_FRAME_HEIGHT, height)
        self._cap.set(cv2.CAP_PROP_FPS, fps)
        self._cap.set(cv2.CAP_PROP_BUFFERSIZE, 1)

    def rewind(self) -> None:
        self._cap.set(cv2.CAP_PROP_POS_FRAMES, 0)

    def close(self) -> None:
        self._cap.release()


def open_capture(target: int | str) -> Capture | None:
    """A camera (its index or device path) or a video file (its path); None if it cannot be opened."""
    cap = cv2.VideoCapture(target)
    if not cap.isOpened():
        cap.release()
        return None
    return Capture(cap)


# ---------------------------------------------------------------- pixels
def blur(image: np.ndarray, size: int, sigma: float = 0.0) -> np.ndarray:
    """Gaussian blur with a size x size kernel (odd; 0: sized from sigma; sigma 0: from the size)."""
    return cv2.GaussianBlur(image, (size, size), sigma)


def bgr_to_hsv(image: np.ndarray) -> np.ndarray:
    """HSV with hue 0..179 (degrees / 2), saturation and value 0..255."""
    return cv2.cvtColor(image, cv2.COLOR_BGR2HSV)


def hsv_to_bgr(image: np.ndarray) -> np.ndarray:
    return cv2.cvtColor(image, cv2.COLOR_HSV2BGR)


def channel_means(image: np.ndarray) -> tuple[float, ...]:
    """The mean of each channel (four numbers; the unused ones are 0)."""
    return cv2.mean(image)


def shrink(image: np.ndarray, width: int, height: int) -> np.ndarray:
    """Resized by averaging the pixels each new one covers (fast for exact halvings)."""
    return cv2.resize(image, (width, height), interpolation=cv2.INTER_AREA)


# ---------------------------------------------------------------- masks
def in_range(image: np.ndarray, lower: Sequence[int], upper: Sequence[int]) -> np.ndarray:
    """255 where every channel is within [lower, upper], else 0."""
    return cv2.inRange(image, lower, upper)


def merge_into(mask: np.ndarray, other: np.ndarray) -> np.ndarray:
    """mask |= other, in place; returns mask."""
    return cv2.bitwise_or(mask, other, dst=mask)


def square_kernel(size: int) -> np.ndarray:
    return cv2.getStructuringElement(cv2.MORPH_RECT, (size, size))


def opened(mask: np.ndarray, kernel: np.ndarray) -> np.ndarray:
    """Erode then dilate: drops specks smaller than the kernel."""
    return cv2.morphologyEx(mask, cv2.MORPH_OPEN, kernel)


def closed(mask: np.ndarray, kernel: np.ndarray) -> np.ndarray:
    """Dilate then erode: joins pieces closer than the kernel."""
    return cv2.morphologyEx(mask, cv2.MORPH_CLOSE, kernel)


def largest_region_box(mask: np.ndarray) -> Box | None:
    """The box of the connected region of the mask with the largest outline area; None if it is empty."""
    # Outer contours are much cheaper than labelling every pixel, and give the same outer regions.
    contours, _ = cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
    if not contours:
        return None
    largest = max(contours, key=cv2.contourArea) if len(contours) > 1 else contours[0]
    return cv2.boundingRect(largest)


def bounding_box(mask: np.ndarray) -> Box:
    """The box of all the mask's set pixels ((0, 0, 0, 0) if none)."""
    return cv2.boundingRect(mask)


def count_set(mask: np.ndarray) -> int:
    return cv2.countNonZero(mask)


# ---------------------------------------------------------------- drawing (in place)
def draw_rectangle(image: np.ndarray, top_left: tuple[int, int], bottom_right: tuple[int, int], colour: Colour,
                   thickness: int = 1) -> None:
    """Corners inclusive; thickness FILLED fills it. Parts outside the image are clipped."""
    cv2.rectangle(image, top_left, bottom_right, colour, thickness)


def fill_ellipse(image: np.ndarray, centre: tuple[int, int], half_axes: tuple[int, int], colour: Colour) -> None:
    cv2.ellipse(image, centre, half_axes, 0, 0, 360, colour, FILLED)


def fill_circle(image: np.ndarray, centre: tuple[float, float], radius: float, colour: Colour,
                smooth: bool = False) -> None:
    """A disc; fractional centres and radii are drawn to 1/16 pixel, and smooth ones with soft edges."""
    if not smooth and all(float(v).is_integer() for v in (*centre, radius)):
        cv2.circle(image, (int(centre[0]), int(centre[1])), int(radius), colour, FILLED)
        return
    one = 1 << _SUBPIXEL_BITS
    point = (int(round(centre[0] * one)), int(round(centre[1] * one)))
    cv2.circle(image, point, max(1, int(round(radius * one))), colour, FILLED,
               cv2.LINE_AA if smooth else cv2.LINE_8, _SUBPIXEL_BITS)


def draw_cross(image: np.ndarray, centre: tuple[int, int], colour: Colour, size: int, thickness: int = 1) -> None:
    """A + marker size pixels across."""
    cv2.drawMarker(image, centre, colour, cv2.MARKER_CROSS, size, thickness)


def draw_text(image: np.ndarray, text: str, origin: tuple[int, int], scale: float, colour: Colour,
              thickness: int = 1, smooth: bool = False) -> None:
    """Text in a plain sans-serif font, its baseline starting at origin; scale 1 is about 22 px high."""
    cv2.putText(image, text, origin, cv2.FONT_HERSHEY_SIMPLEX, scale, colour, thickness,
                cv2.LINE_AA if smooth else cv2.LINE_8)
