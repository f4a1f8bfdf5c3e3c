"""Synthetic scenes with known boxes: coloured objects on a textured table, then the nuisances a
camera meets (light level and colour cast, sensor noise, defocus blur, occluders). The benchmark and
the tests use them; `truth` is the box of each object's visible pixels.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from . import opencv

# Hue ranges (OpenCV 0-180) that real objects of each colour show; red straddles 0.
HUES = {"red": ((0, 4), (171, 179)), "green": ((48, 78),), "blue": ((102, 122),)}


@dataclass
class Scene:
    frame: np.ndarray
    truth: dict[str, tuple[int, int, int, int]] = field(default_factory=dict)  # colour -> x, y, w, h


def _box_of(mask: np.ndarray) -> tuple[int, int, int, int]:
    x, y, w, h = opencv.bounding_box(mask)
    return (x, y, w, h)


def _hsv_to_bgr(h: float, s: float, v: float) -> tuple[int, int, int]:
    px = opencv.hsv_to_bgr(np.uint8([[[h, s, v]]]))[0, 0]
    return tuple(int(c) for c in px)


def table_background(rng: np.random.Generator, width: int, height: int) -> np.ndarray:
    """A low-saturation table: a light gradient, a slight tint and some wood-like texture."""
    yy, xx = np.mgrid[0:height, 0:width].astype(np.float32)
    base = rng.uniform(110, 190) + rng.uniform(-40, 40) * (xx / width - 0.5) + rng.uniform(-30, 30) * (yy / height)
    texture = opencv.blur(rng.normal(0, 12, (height, width)).astype(np.float32), 0, sigma=3)
    tint = rng.uniform(0.95, 1.05, 3).astype(np.float32)
    img = (base + texture)[..., None] * tint
    return np.clip(img, 0, 255).astype(np.uint8)


def _place(rng, width, height, size, taken) -> tuple[int, int] | None:
    for _ in range(200):
        x, y = int(rng.integers(0, width - size[0])), int(rng.integers(0, height - size[1]))
        if all(x + size[0] + 20 < a or a + c + 20 < x or y + size[1] + 20 < b or b + d + 20 < y
               for a, b, c, d in taken):
            return x, y
    return None


def make_scene(rng: np.random.Generator, width: int = 640, height: int = 480, colors=("red", "green", "blue"),
               size_range=(50, 160), occlude: bool = False, distractors: bool = True) -> Scene:
    """One object per colour (ellipse or rectangle, shaded), optionally partly occluded, plus specks."""
    frame = table_background(rng, width, height)
    scene = Scene(frame)
    taken: list[tuple[int, int, int, int]] = []
    for name in colors:
        size = (int(rng.integers(*size_range)), int(rng.integers(*size_range)))
        at = _place(rng, width, height, size, taken)
        if at is None:
            continue
        box = (*at, *size)
        taken.append(box)
        mask = np.zeros((height, width), np.uint8)
        centre = (at[0] + size[0] // 2, at[1] + size[1] // 2)
        if rng.random() < 0.6:
            opencv.fill_ellipse(mask, centre, (size[0] // 2, size[1] // 2), 255)
        else:
            opencv.draw_rectangle(mask, at, (at[0] + size[0] - 1, at[1] + size[1] - 1), 255, opencv.FILLED)
        lo, hi = HUES[name][int(rng.integers(len(HUES[name])))]
        hue, sat, val = rng.uniform(lo, hi), rng.uniform(170, 250), rng.uniform(150, 235)
        # Shading: brighter towards the top left, like a lamp above the table.
        x0, y0 = at
        yy, xx = np.mgrid[0:size[1], 0:size[0]].astype(np.float32)
        shade = 1.0 - 0.25 * ((xx / size[0] + yy / size[1]) / 2.0)
        colour = np.float32(_hsv_to_bgr(hue, sat, val))
        painted = np.clip(colour[None, None, :] * shade[..., None], 0, 255).astype(np.uint8)
        region = frame[y0:y0 + size[1], x0:x0 + size[0]]
        inside = mask[y0:y0 + size[1], x0:x0 + size[0]] > 0
        region[inside] = painted[inside]
        if occlude:
            mask = _occlude(rng, frame, mask, box)
        scene.truth[name] = _box_of(mask)
    if distractors:
        _specks(rng, frame, colors, taken)
    return scene


def _occlude(rng, frame, mask, box) -> np.ndarray:
    """A grey occluder: over one side (the visible box shrinks) or a thin bar across (one object in two)."""
    x, y, w, h = box
    level = rng.uniform(60, 200)
    grey = tuple(int(level * t) for t in rng.uniform(0.95, 1.05, 3))
    occ = np.zeros_like(mask)
    if rng.random() < 0.5:
        cut = int(w * rng.uniform(0.2, 0.4))
        opencv.draw_rectangle(occ, (x + w - cut, y - 10), (x + w + 10, y + h + 10), 255, opencv.FILLED)
    else:
        bar = int(rng.integers(4, 8))
        mid = y + h // 2
        opencv.draw_rectangle(occ, (x - 10, mid - bar // 2), (x + w + 10, mid + bar // 2), 255, opencv.FILLED)
    frame[occ > 0] = grey
    return mask & ~occ


def _specks(rng, frame, colors, objects, clearance: int = 30) -> None:
    """Small spots of each colour (crumbs, reflections) away from the objects: they must not count."""
    height, width = frame.shape[:2]
    for name in colors:
        lo, hi = HUES[name][0]
        bgr = _hsv_to_bgr((lo + hi) / 2, 220, 200)
        for _ in range(6):
            cx, cy = int(rng.integers(0, width)), int(rng.integers(0, height))
            if any(x - clearance < cx < x + w + clearance and y - clearance < cy < y + h + clearance
                   for x, y, w, h in objects):
                continue
            opencv.fill_circle(frame, (cx, cy), int(rng.integers(1, 3)), bgr)


def relight(frame: np.ndarray, gain: float, cast=(1.0, 1.0, 1.0)) -> np.ndarray:
    """Another light level (gain) and colour temperature (per-channel BGR factors), clipped like a sensor."""
    return np.clip(frame.astype(np.float32) * (gain * np.float32(cast)), 0, 255).astype(np.uint8)


def add_noise(rng: np.random.Generator, frame: np.ndarray, sigma: float) -> np.ndarray:
    return np.clip(frame + rng.normal(0, sigma, frame.shape).astype(np.float32), 0, 255).astype(np.uint8)


def defocus(frame: np.ndarray, ksize: int) -> np.ndarray:
    return opencv.blur(frame, ksize)


def iou(a, b) -> float:
    ax, ay, aw, ah = a
    bx, by, bw, bh = b
    ix = max(0, min(ax + aw, bx + bw) - max(ax, bx))
    iy = max(0, min(ay + ah, by + bh) - max(ay, by))
    inter = ix * iy
    union = aw * ah + bw * bh - inter
    return inter / union if union else 0.0
