"""Frame sources: the one place that opens cameras, video files and images (through `opencv`).

Every source has `read() -> frame or None` (a BGR uint8 array; None when there are no more frames or
the camera stopped delivering) and `close()`. `open_source(spec)` picks one from a string:
"0" or "usb:0" or "/dev/video0" (USB camera), a directory (its images in name order), a video file,
or one image file (the same frame on every read).
"""
from __future__ import annotations

import os
from pathlib import Path
from typing import Protocol, runtime_checkable

import numpy as np

from ..errors import UserError
from . import opencv

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff", ".webp", ".ppm", ".pgm")


class CameraError(UserError):
    """A source cannot be opened or read; the message says which and what to check."""


@runtime_checkable
class Source(Protocol):
    def read(self) -> np.ndarray | None: ...

    def close(self) -> None: ...


def read_image(path: str | os.PathLike) -> np.ndarray:
    """A colour image from a file (BGR); CameraError naming the file if it is missing or not an image."""
    p = Path(path)
    if not p.exists():
        raise CameraError("no such image file", file=str(p))
    if p.is_dir():
        raise CameraError("is a directory, not an image", file=str(p))
    try:
        data = np.fromfile(str(p), dtype=np.uint8)
    except OSError as exc:
        raise CameraError(f"cannot read: {exc.strerror}", file=str(p)) from None
    frame = opencv.decode(data)
    if frame is None:
        raise CameraError("not an image OpenCV can read (PNG, JPEG, BMP, TIFF, WebP, PPM)", file=str(p))
    return frame


def check_image_suffix(path: str | os.PathLike) -> str:
    """The image type a file name asks for (".png", ...); CameraError if OpenCV cannot write it."""
    suffix = Path(path).suffix.lower()
    if suffix not in IMAGE_SUFFIXES:
        raise CameraError(f"cannot write {suffix or 'a file without a suffix'}: name it one of "
                          f"{', '.join(IMAGE_SUFFIXES)}", file=str(path))
    return suffix


def encode_image(frame: np.ndarray, suffix: str) -> bytes:
    """The bytes of an image file of the given type (".png", ".jpg", ...), for atomic writing."""
    suffix = check_image_suffix("image" + suffix)
    data = opencv.encode(frame, suffix)
    if data is None:
        raise CameraError(f"OpenCV could not encode a {suffix} image")
    return data


class UsbCamera:
    """The kit's USB camera (V4L2 on the Pi). A failed grab is retried a few times before giving up."""

    RETRIES = 5

    def __init__(self, device: int | str = 0, width: int = 640, height: int = 480, fps: float = 30.0):
        self.device = device
        cap = opencv.open_capture(device)
        if cap is None:
            name = f"/dev/video{device}" if isinstance(device, int) else device
            raise CameraError(f"cannot open camera {name} (is it plugged in, and is the device readable?)")
        cap.request_format(width, height, fps)
        self._cap = cap

    def read(self) -> np.ndarray | None:
        for _ in range(self.RETRIES):
            frame = self._cap.read()
            if frame is not None:
                return frame
        return None

    def close(self) -> None:
        self._cap.close()


class VideoFile:
    """Frames of a video file in order; None at the end (or from the start again with loop=True)."""

    def __init__(self, path: str | os.PathLike, loop: bool = False):
        self.path = Path(path)
        if not self.path.is_file():
            raise CameraError("no such video file", file=str(self.path))
        self.loop = loop
        cap = opencv.open_capture(str(self.path))
        if cap is None:
            raise CameraError("not a video OpenCV can read", file=str(self.path))
        self._cap = cap

    def read(self) -> np.ndarray | None:
        frame = self._cap.read()
        if frame is None and self.loop:
            self._cap.rewind()
            frame = self._cap.read()
        return frame

    def close(self) -> None:
        self._cap.close()


class ImageFolder:
    """The images of a directory in name order; None after the last (or again from the first with loop)."""

    def __init__(self, path: str | os.PathLike, loop: bool = False):
        self.path = Path(path)
        if not self.path.is_dir():
            raise CameraError("no such directory", file=str(self.path))
        self.files = sorted(p for p in self.path.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES)
        if not self.files:
            raise CameraError(f"no images ({', '.join(IMAGE_SUFFIXES)}) in this directory", file=str(self.path))
        self.loop = loop
        self._next = 0

    def read(self) -> np.ndarray | None:
        if self._next >= len(self.files):
            if not self.loop:
                return None
            self._next = 0
        path = self.files[self._next]
        self._next += 1
        return read_image(path)

    def close(self) -> None:
        self._next = len(self.files)
        self.loop = False


class StillImage:
    """One image, returned on every read: a fixed scene for `find`."""

    def __init__(self, path: str | os.PathLike):
        self.frame = read_image(path)
        self._open = True

    def read(self) -> np.ndarray | None:
        return self.frame if self._open else None

    def close(self) -> None:
        self._open = False


def open_source(spec: str, loop: bool = False) -> Source:
    """A source from a command-line string (see the module docstring)."""
    text = spec.strip()
    if text.startswith("usb:"):
        text = text[4:]
    if text.isdigit():
        return UsbCamera(int(text))
    if text.startswith("/dev/video"):
        return UsbCamera(text)
    p = Path(text)
    if p.is_dir():
        return ImageFolder(p, loop=loop)
    if p.suffix.lower() in IMAGE_SUFFIXES:
        return StillImage(p)
    if not p.exists():
        raise CameraError("no such camera, directory, image or video file", file=text)
    return VideoFile(p, loop=loop)
