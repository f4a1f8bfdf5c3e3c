"""Colour detection: the largest object of each colour in a frame, with its box, centre and area.

One pass prepares the frame for every colour: shrink (optional), one Gaussian blur, one HSV
conversion. Then per colour: threshold each of its hue bands (red has two, near 0 and near 180),
a small morphological open to drop specks, a closing so that nearly-touching pieces of one object
join, and the largest connected region. Boxes and areas are given in the input frame's pixels.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Iterable, Sequence

import numpy as np

from . import colors as colors_mod
from . import opencv
from .colors import REFERENCE_WIDTH, Color, ColorTable


@dataclass(frozen=True)
class Detection:
    color: str
    box: tuple[int, int, int, int]  # x, y, w, h in frame pixels (pixel i covers [i, i+1))
    area: int  # pixels of the colour inside the box, estimated at the processing resolution

    @property
    def center(self) -> tuple[float, float]:
        x, y, w, h = self.box
        return (x + w / 2.0, y + h / 2.0)

    def as_dict(self) -> dict:
        return {"color": self.color, "box": list(self.box), "area": self.area,
                "center": [round(v, 1) for v in self.center]}


@dataclass
class Prepared:
    """A frame made ready for thresholding: HSV at the processing size, and the way back."""

    hsv: np.ndarray
    scale_x: float  # frame pixels per processing pixel
    scale_y: float
    frame_width: int
    frame_height: int
    value_scale: float = 1.0  # lower value bounds are multiplied by this (exposure compensation)


MIN_VALUE_SCALE = 0.4


def _odd_at_least(size: float, minimum: int = 1) -> int:
    k = max(minimum, int(np.ceil(size)))
    return k if k % 2 else k + 1


class Detector:
    """Finds the colours of a colour table. Reusable across frames; not shared between threads."""

    def __init__(self, table: ColorTable | None = None):
        self.table = table if table is not None else colors_mod.load()
        self._kernels: dict[int, tuple] = {}  # processing width -> (blur ksize, open kernel, join kernel)

    # preparation, shared by every colour
    def prepare(self, frame: np.ndarray) -> Prepared:
        if not (isinstance(frame, np.ndarray) and frame.dtype == np.uint8 and frame.ndim == 3
                and frame.shape[2] == 3 and frame.shape[0] > 0 and frame.shape[1] > 0):
            raise ValueError(f"expected a BGR image (H, W, 3) of uint8, got {getattr(frame, 'shape', frame)!r}")
        height, width = frame.shape[:2]
        small = self._shrink(frame, self.table.settings.process_width)
        h, w = small.shape[:2]
        blur_k, _, _ = self._kernels_for(w)
        small = opencv.blur(small, blur_k)
        hsv = opencv.bgr_to_hsv(small)
        return Prepared(hsv, width / w, height / h, width, height, self._value_scale(hsv))

    def _value_scale(self, hsv: np.ndarray) -> float:
        reference = self.table.settings.exposure_reference
        if not reference:
            return 1.0
        return min(1.0, max(MIN_VALUE_SCALE, opencv.channel_means(hsv)[2] / reference))

    @staticmethod
    def _shrink(frame: np.ndarray, target_width: int) -> np.ndarray:
        """Average down to target_width: halvings (OpenCV's fast 2x2 area path), then one last resize."""
        height, width = frame.shape[:2]
        if not target_width or width <= target_width:
            return frame
        target_height = max(1, round(height * target_width / width))
        small = frame
        while small.shape[1] // 2 >= target_width and small.shape[0] // 2 >= target_height:
            small = opencv.shrink(small, small.shape[1] // 2, small.shape[0] // 2)
        if small.shape[1] != target_width or small.shape[0] != target_height:
            small = opencv.shrink(small, target_width, target_height)
        return small

    def _kernels_for(self, processing_width: int) -> tuple:
        k = self._kernels.get(processing_width)
        if k is None:
            sizes = self.table.settings
            px = processing_width / REFERENCE_WIDTH  # processing pixels per reference pixel
            blur_k = 2 * int(round(sizes.blur_px * px)) + 1
            open_k = _odd_at_least(sizes.open_px * px)  # removes specks narrower than ~open_px
            join_k = _odd_at_least(sizes.join_px * px + 1)  # bridges gaps up to ~join_px
            k = (max(3, blur_k),
                 opencv.square_kernel(open_k) if open_k > 1 else None,
                 opencv.square_kernel(join_k) if join_k > 1 else None)
            self._kernels[processing_width] = k
        return k

    # per colour
    def mask(self, prepared: Prepared, color: Color) -> np.ndarray:
        """The colour's pixels at the processing size, after the open (255 = colour)."""
        hsv, k = prepared.hsv, prepared.value_scale
        mask = None
        for band in color.bands:
            h, s, v = band.lower
            lower = (h, s, int(v * k)) if k != 1.0 else band.lower
            part = opencv.in_range(hsv, lower, band.upper)
            mask = part if mask is None else opencv.merge_into(mask, part)
        _, open_kernel, _ = self._kernels_for(hsv.shape[1])
        if open_kernel is not None:
            mask = opencv.opened(mask, open_kernel)
        return mask

    def find_in(self, prepared: Prepared, color: Color) -> Detection | None:
        mask = self.mask(prepared, color)
        _, _, join_kernel = self._kernels_for(mask.shape[1])
        joined = opencv.closed(mask, join_kernel) if join_kernel is not None else mask
        box = opencv.largest_region_box(joined)
        if box is None:
            return None
        x, y, w, h = box
        sx, sy = prepared.scale_x, prepared.scale_y
        area = int(round(opencv.count_set(mask[y:y + h, x:x + w]) * sx * sy))
        min_area = self.table.settings.min_area_px * (prepared.frame_width / REFERENCE_WIDTH) ** 2
        if area < max(1.0, min_area):
            return None
        x0, y0 = int(round(x * sx)), int(round(y * sy))
        x1 = min(prepared.frame_width, int(round((x + w) * sx)))
        y1 = min(prepared.frame_height, int(round((y + h) * sy)))
        # the count is scaled from the processed image and the box rounded on its own: keep area <= w*h
        return Detection(color.name, (x0, y0, x1 - x0, y1 - y0), min(area, (x1 - x0) * (y1 - y0)))

    # whole frames
    def detect(self, frame: np.ndarray, names: Iterable[str] | None = None) -> list[Detection]:
        """The largest object of each colour (all colours of the table, or `names`), in table order."""
        prepared = self.prepare(frame)
        wanted = self.table.colors if names is None else [self.table.get(n) for n in names]
        found = (self.find_in(prepared, c) for c in wanted)
        return [d for d in found if d is not None]

    def find(self, frame: np.ndarray, name: str) -> Detection | None:
        return self.find_in(self.prepare(frame), self.table.get(name))


def annotate(frame: np.ndarray, detections: Sequence[Detection], table: ColorTable) -> np.ndarray:
    """A copy of the frame with each detection's box, centre and label drawn in its colour."""
    out = frame.copy()
    scale = max(0.4, frame.shape[1] / REFERENCE_WIDTH * 0.6)
    for d in detections:
        bgr = table.get(d.color).draw_bgr
        x, y, w, h = d.box
        opencv.draw_rectangle(out, (x, y), (x + w - 1, y + h - 1), bgr, 2)
        cx, cy = (int(v) for v in d.center)
        opencv.draw_cross(out, (cx, cy), bgr, 10, 2)
        opencv.draw_text(out, d.color, (x, max(12, y - 4)), scale, bgr, 2, smooth=True)
    return out
