"""Colour detection speed: three colours per frame, one thread, next to the kit's per-colour pipeline.

    python benchmarks/vision.py [--json] [--quick]

Frames are synthetic 640x480 scenes (a red, a green and a blue object on a textured table, sensor
noise). "ours" prepares each frame once (shrink to the colour file's process_width, one blur, one
HSV conversion) and then thresholds each colour; "naive" is the kit's example done for three colours:
per colour a 5x5 blur, an HSV conversion, inRange (one red band), erode x2, dilate x2, contours and
the largest area, at full size. OpenCV is limited to one thread. Every number is a median over
repeats, the pipelines timed in turns so that both see the same machine load; compare the ratios.
"""
from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from dataclasses import replace
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import cv2  # noqa: E402
import numpy as np  # noqa: E402

from runtime.vision import colors, scenes  # noqa: E402
from runtime.vision.detector import Detector  # noqa: E402

TARGET_FPS_640 = 1000.0
KIT_RANGES = {"red": ((0, 43, 46), (10, 255, 255)), "green": ((35, 43, 46), (77, 255, 255)),
              "blue": ((100, 43, 46), (124, 255, 255))}


def naive_detect(frame: np.ndarray) -> dict:
    """The kit's colour tracking example, once per colour."""
    out = {}
    for name, (lower, upper) in KIT_RANGES.items():
        blurred = cv2.GaussianBlur(frame, (5, 5), 0)
        hsv = cv2.cvtColor(blurred, cv2.COLOR_BGR2HSV)
        mask = cv2.inRange(hsv, lower, upper)
        mask = cv2.erode(mask, None, iterations=2)
        mask = cv2.dilate(mask, None, iterations=2)
        contours, _ = cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
        if contours:
            largest = max(contours, key=cv2.contourArea)
            if cv2.contourArea(largest) > 100:
                out[name] = cv2.boundingRect(largest)
    return out


def frames(n: int, width: int, height: int) -> list[np.ndarray]:
    rng = np.random.default_rng(42)
    out = []
    for _ in range(n):
        f = scenes.add_noise(rng, scenes.make_scene(rng).frame, 6)
        out.append(f if width == 640 else cv2.resize(f, (width, height), interpolation=cv2.INTER_AREA))
    return out


def fps(fn, batch: list[np.ndarray], rounds: int) -> float:
    t0 = time.perf_counter()
    for _ in range(rounds):
        for f in batch:
            fn(f)
    return rounds * len(batch) / (time.perf_counter() - t0)


def measure(quick: bool) -> dict:
    cv2.setNumThreads(1)
    table = colors.load()
    ours = Detector(table)
    full = Detector(replace(table, settings=replace(table.settings, process_width=0)))
    f640, f320 = frames(8, 640, 480), frames(8, 320, 240)
    fns = {
        "fps_640": lambda: fps(ours.detect, f640, 20 if quick else 60),
        "fps_320": lambda: fps(ours.detect, f320, 20 if quick else 60),
        "full_res_fps_640": lambda: fps(full.detect, f640, 3 if quick else 8),
        "naive_fps_640": lambda: fps(naive_detect, f640, 3 if quick else 8),
    }
    for fn in fns.values():  # warm up
        fn()
    samples = {k: [] for k in fns}
    for _ in range(3 if quick else 9):
        for k, fn in fns.items():
            samples[k].append(fn())
    r = {k: round(statistics.median(v), 1) for k, v in samples.items()}
    r.update(colors=3, threads=1, process_width=table.settings.process_width,
             speedup_vs_naive_640=round(r["fps_640"] / r["naive_fps_640"], 2), opencv=cv2.__version__)
    return r


def report(r: dict) -> str:
    lines = [f"colour detection, three colours per frame, one thread (OpenCV {r['opencv']}; medians)", "",
             f"{'pipeline':48s}{'frames/s':>10s}{'vs naive':>10s}"]
    rows = [("ours, 640x480 (shrunk to %d wide first)" % r["process_width"], r["fps_640"]),
            ("ours, 320x240", r["fps_320"]),
            ("ours, 640x480 at full resolution", r["full_res_fps_640"]),
            ("naive (the kit's pipeline per colour), 640x480", r["naive_fps_640"])]
    for name, v in rows:
        lines.append(f"{name:48s}{v:10.0f}{v / r['naive_fps_640']:9.1f}x")
    lines += ["", f"target: > {TARGET_FPS_640:.0f} frames/s at 640x480: "
              + ("met" if r["fps_640"] > TARGET_FPS_640 else "MISSED")]
    return "\n".join(lines)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--quick", action="store_true", help="fewer repeats (a smoke run)")
    args = p.parse_args(argv)
    r = measure(args.quick)
    print(json.dumps(r, indent=2) if args.json else report(r))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
