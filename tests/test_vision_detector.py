"""The colour detector on synthetic scenes with known boxes, and the colour file's checks."""
from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest

from runtime.errors import UserError
from runtime.vision import colors, scenes
from runtime.vision.detector import Detector, annotate

CONDITIONS = {
    "plain": lambda rng, f: f,
    "dim": lambda rng, f: scenes.relight(f, 0.5),
    "bright": lambda rng, f: scenes.relight(f, 1.4),
    "warm light": lambda rng, f: scenes.relight(f, 1.0, (0.88, 1.0, 1.12)),
    "cool light": lambda rng, f: scenes.relight(f, 0.9, (1.12, 1.0, 0.88)),
    "noise": lambda rng, f: scenes.add_noise(rng, f, 12),
    "defocus": lambda rng, f: scenes.defocus(f, 9),
    "dim, noisy, blurred": lambda rng, f: scenes.add_noise(rng, scenes.defocus(scenes.relight(f, 0.6), 7), 10),
}


def _ious(detector, condition, occlude, n=8, seed=7):
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        scene = scenes.make_scene(rng, occlude=occlude)
        frame = CONDITIONS[condition](rng, scene.frame)
        found = {d.color: d.box for d in detector.detect(frame)}
        out += [scenes.iou(box, found[c]) if c in found else 0.0 for c, box in scene.truth.items()]
    return out


@pytest.fixture(scope="module")
def detector():
    return Detector()


@pytest.mark.parametrize("occlude", [False, True], ids=["whole", "occluded"])
@pytest.mark.parametrize("condition", list(CONDITIONS))
def test_boxes_match_known_boxes(detector, condition, occlude):
    ious = _ious(detector, condition, occlude)
    assert np.mean(ious) >= 0.9, (condition, np.round(ious, 2))
    assert min(ious) >= 0.6, (condition, np.round(ious, 2))  # no colour missed or mistaken for another


def test_full_resolution_is_at_least_as_accurate(detector):
    full = Detector(replace(detector.table, settings=replace(detector.table.settings, process_width=0)))
    a = np.mean(_ious(detector, "noise", True))
    b = np.mean(_ious(full, "noise", True))
    assert b >= a - 0.01 and b >= 0.95


def _frame_with(hsv_colour, box, size=(480, 640)):
    import cv2
    frame = np.full((*size, 3), 150, np.uint8)
    bgr = cv2.cvtColor(np.uint8([[hsv_colour]]), cv2.COLOR_HSV2BGR)[0, 0]
    x, y, w, h = box
    frame[y:y + h, x:x + w] = bgr
    return frame


@pytest.mark.parametrize("hue", [1, 176])
def test_red_is_found_on_both_sides_of_hue_zero(detector, hue):
    frame = _frame_with((hue, 220, 200), (100, 120, 80, 60))
    d = detector.find(frame, "red")
    assert d is not None and scenes.iou(d.box, (100, 120, 80, 60)) > 0.9
    assert d.center == pytest.approx((140, 150), abs=3)
    assert d.area == pytest.approx(80 * 60, rel=0.1)


def test_a_single_hue_band_misses_the_red_near_180(detector):
    table = detector.table
    red = table.get("red")
    low_band_only = replace(table, colors=(replace(red, bands=red.bands[:1]),))
    frame = _frame_with((176, 220, 200), (100, 120, 80, 60))
    assert Detector(low_band_only).find(frame, "red") is None


def test_largest_region_wins_and_specks_are_ignored(detector):
    frame = _frame_with((60, 220, 180), (400, 300, 120, 90))
    frame[50:110, 50:110] = frame[350, 450]  # a smaller green square
    for x in range(10, 600, 37):  # specks a few pixels wide
        frame[20:23, x:x + 3] = frame[350, 450]
    d = detector.find(frame, "green")
    assert scenes.iou(d.box, (400, 300, 120, 90)) > 0.9


def test_nearly_touching_pieces_join_and_separate_ones_do_not(detector):
    frame = _frame_with((110, 220, 180), (100, 100, 60, 80))
    frame[100:180, 166:226] = frame[120, 120]  # a second piece 6 px to the right
    d = detector.find(frame, "blue")
    assert scenes.iou(d.box, (100, 100, 126, 80)) > 0.9
    apart = _frame_with((110, 220, 180), (100, 100, 60, 80))
    apart[100:180, 260:330] = apart[120, 120]  # 100 px away, a bit larger
    d = detector.find(apart, "blue")
    assert scenes.iou(d.box, (260, 100, 70, 80)) > 0.9


def test_nothing_found_on_a_grey_scene(detector):
    rng = np.random.default_rng(3)
    frame = scenes.add_noise(rng, scenes.table_background(rng, 640, 480), 10)
    assert detector.detect(frame) == []


def test_boxes_scale_with_any_frame_size(detector):
    box = (50, 40, 60, 50)
    small = _frame_with((60, 220, 180), box, size=(240, 320))
    d = detector.find(small, "green")
    assert scenes.iou(d.box, box) > 0.85
    x, y, w, h = d.box
    assert 0 <= x and 0 <= y and x + w <= 320 and y + h <= 240


def test_one_colour_only(detector):
    rng = np.random.default_rng(5)
    scene = scenes.make_scene(rng)
    assert [d.color for d in detector.detect(scene.frame, ["blue"])] == ["blue"]
    with pytest.raises(UserError, match="unknown colour 'pink'"):
        detector.detect(scene.frame, ["pink"])


def test_frames_of_the_wrong_kind_are_refused(detector):
    for bad in (np.zeros((10, 10), np.uint8), np.zeros((10, 10, 3), np.float32), np.zeros((0, 5, 3), np.uint8)):
        with pytest.raises(ValueError, match="BGR image"):
            detector.detect(bad)


def test_annotate_draws_in_a_copy(detector):
    rng = np.random.default_rng(2)
    frame = scenes.make_scene(rng).frame
    found = detector.detect(frame)
    out = annotate(frame, found, detector.table)
    assert out.shape == frame.shape and not np.array_equal(out, frame)
    assert np.array_equal(frame, scenes.make_scene(np.random.default_rng(2)).frame)


# the colour file
def test_bundled_colour_file_has_red_green_blue():
    table = colors.load()
    assert table.names() == ("red", "green", "blue")
    assert len(table.get("red").bands) == 2
    assert table.settings.process_width == 160


@pytest.mark.parametrize("data, message", [
    ({}, "non-empty \"colors\""),
    ({"colors": {"red": {"bands": []}}}, "colors.red"),
    ({"colors": {"red": {"bands": [[[0, 0, 0], [181, 255, 255]]]}}}, "bands\\[0\\]"),
    ({"colors": {"red": {"bands": [[[10, 0, 0], [5, 255, 255]]]}}}, "write two bands"),
    ({"colors": {"red": {"bands": [[[0, 0, 0], [5, 255, 255]]], "draw_bgr": [0, 0]}}}, "draw_bgr"),
    ({"colors": {"two words": {"bands": [[[0, 0, 0], [5, 255, 255]]]}}}, "single word"),
    ({"detection": {"join": 3}, "colors": {"red": {"bands": [[[0, 0, 0], [5, 255, 255]]]}}}, "unknown setting"),
    ({"detection": {"open_px": -1}, "colors": {"red": {"bands": [[[0, 0, 0], [5, 255, 255]]]}}}, "open_px"),
])
def test_bad_colour_files_name_the_file_and_entry(tmp_path, data, message):
    path = tmp_path / "c.json"
    path.write_text(json.dumps(data))
    with pytest.raises(UserError, match=message) as info:
        colors.load(path)
    assert str(path) in str(info.value)


def test_colour_file_syntax_error_has_a_line(tmp_path):
    path = tmp_path / "c.json"
    path.write_text('{\n  "colors": {\n    "red": [1, 2,]\n')
    with pytest.raises(UserError) as info:
        colors.load(path)
    assert info.value.line == 3 and str(path) in str(info.value)
    with pytest.raises(UserError, match="not found"):
        colors.load(tmp_path / "missing.json")


def test_one_blur_and_one_hsv_conversion_serve_every_colour(detector, monkeypatch):
    from runtime.vision import opencv
    frame = scenes.make_scene(np.random.default_rng(4)).frame
    calls = {"blur": 0, "bgr_to_hsv": 0}
    for name in calls:
        real = getattr(opencv, name)

        def counting(*a, _real=real, _name=name, **k):
            calls[_name] += 1
            return _real(*a, **k)
        monkeypatch.setattr(opencv, name, counting)
    found = detector.detect(frame)
    assert len(found) == 3 and calls == {"blur": 1, "bgr_to_hsv": 1}


GREEN, RED = ((60, 220, 180), "green"), ((0, 255, 255), "red")


@pytest.mark.parametrize("size, box, colour", [
    ((1080, 1920), (1800, 0, 120, 100), GREEN), ((480, 640), (100, 50, 100, 80), GREEN),
    ((400, 400), (50, 50, 100, 100), GREEN), ((1080, 1920), (37, 611, 301, 97), RED),
    ((200, 200), (50, 50, 100, 100), RED)])  # 200 px wide: the count scales by 1.5625 and was 10500 in 102x102
@pytest.mark.parametrize("width", [160, 0], ids=["processed", "full"])
def test_area_never_exceeds_the_box_and_estimates_the_object(detector, size, box, colour, width):
    from dataclasses import replace
    settings = replace(detector.table.settings, process_width=width)
    hsv, name = colour
    d = Detector(replace(detector.table, settings=settings)).find(_frame_with(hsv, box, size=size), name)
    x, y, w, h = d.box
    assert 0.9 * box[2] * box[3] <= d.area <= w * h  # the widened edge counts too, the box bounds it
    widening = size[1] / 80  # the blur scales with the frame: up to frame width / 80 px per edge
    assert abs(w - box[2]) <= 2 * widening + 1 and abs(h - box[3]) <= 2 * widening + 1
