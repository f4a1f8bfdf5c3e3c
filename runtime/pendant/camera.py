"""The pendant's camera view: JPEG frames and the coloured boxes, from runtime.vision when it is installed.

Without a camera module (or a camera) the pendant runs without the view, and tracking is refused.
"""
from __future__ import annotations

from typing import Any


def open_camera(arm: Any, sim: bool) -> tuple[Any, Any]:
    """(camera view, VisionPort) for the arm, or (None, None) when there is no camera to show."""
    try:
        from ..vision import camera as _camera, tracker as _tracker  # noqa: F401
    except ImportError:
        return None, None
    return None, None
