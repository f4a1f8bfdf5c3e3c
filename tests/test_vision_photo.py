"""The detector on a real photograph: OpenCV's smarties.png (coloured sweets on white), taken from
Debian's opencv-doc package at test time and cached under tests/.cache/ (never committed)."""
from __future__ import annotations

import os
import subprocess
import tarfile
import tempfile
from pathlib import Path

import pytest

from runtime.cliutil import write_atomic
from runtime.vision.camera import read_image
from runtime.vision.detector import Detector

CACHE = Path(__file__).resolve().parent / ".cache"
MEMBER = "./usr/share/doc/opencv-doc/examples/data/smarties.png"


def _unavailable(why: str):
    if os.environ.get("CI"):
        pytest.fail(f"smarties.png is needed in CI: {why}")
    pytest.skip(f"smarties.png not available: {why}")


def _fetch() -> Path:
    target = CACHE / "smarties.png"
    if target.exists():
        return target
    CACHE.mkdir(exist_ok=True)
    (CACHE / ".gitignore").write_text("*\n")
    with tempfile.TemporaryDirectory() as tmp:
        try:
            r = subprocess.run(["apt-get", "download", "opencv-doc"], cwd=tmp, capture_output=True, text=True,
                               timeout=600)
        except (OSError, subprocess.TimeoutExpired) as exc:
            _unavailable(f"apt-get download opencv-doc: {exc}")
        debs = sorted(Path(tmp).glob("opencv-doc_*.deb"))
        if r.returncode != 0 or not debs:
            _unavailable(f"apt-get download opencv-doc failed: {(r.stderr or r.stdout).strip()[-300:]}")
        with subprocess.Popen(["dpkg-deb", "--fsys-tarfile", str(debs[0])], stdout=subprocess.PIPE) as proc:
            data = None
            with tarfile.open(fileobj=proc.stdout, mode="r|") as tar:
                for member in tar:
                    if member.name == MEMBER:
                        data = tar.extractfile(member).read()
                        break
            proc.stdout.close()
            proc.kill()
        if data is None:
            pytest.fail(f"{debs[0].name} has no {MEMBER}")
        write_atomic(target, data)
    return target


@pytest.fixture(scope="module")
def smarties():
    return read_image(_fetch())


def _inside(inner, outer, slack=4):
    x, y, w, h = inner
    return x >= -slack and y >= -slack and x + w <= outer[1] + slack and y + h <= outer[0] + slack


def _detectors():
    from dataclasses import replace
    fast = Detector()
    return {"shrunk first": fast,
            "full resolution": Detector(replace(fast.table, settings=replace(fast.table.settings, process_width=0)))}


@pytest.mark.parametrize("how", ["shrunk first", "full resolution"])
def test_red_green_and_blue_sweets_are_found(smarties, how):
    found = {d.color: d for d in _detectors()[how].detect(smarties)}
    assert set(found) == {"red", "green", "blue"}
    for d in found.values():
        x, y, w, h = d.box
        # One sweet each: about 50-60 px across and round, so the box is nearly square and well filled
        # (the brown sweet touching a red one is not red; the orange ones are not red either).
        assert 40 <= w <= 70 and 40 <= h <= 70, d
        assert 0.8 <= w / h <= 1.25, d
        assert 0.6 <= d.area / (w * h) <= 0.9, d  # a disc fills pi/4 of its box
        assert _inside(d.box, smarties.shape)


@pytest.mark.parametrize("how", ["shrunk first", "full resolution"])
def test_each_box_holds_its_colour(smarties, how):
    import cv2
    for d in _detectors()[how].detect(smarties):
        cx, cy = (int(v) for v in d.center)
        mean_bgr = smarties[cy - 3:cy + 4, cx - 3:cx + 4].reshape(-1, 3).mean(axis=0)  # hue of the mean colour
        h, s, v = (int(c) for c in cv2.cvtColor(mean_bgr.astype("uint8")[None, None], cv2.COLOR_BGR2HSV)[0, 0])
        assert s > 120 and v > 120, d
        if d.color == "red":
            assert h <= 5 or h >= 170, d
        elif d.color == "green":
            assert 40 <= h <= 85, d
        else:
            assert 95 <= h <= 130, d
