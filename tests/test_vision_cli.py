"""`armctl detect` as a user runs it."""
from __future__ import annotations

import json

import cv2
import numpy as np

from runtime.vision import scenes


def _scene(tmp_path):
    scene = scenes.make_scene(np.random.default_rng(11))
    path = tmp_path / "scene.png"
    cv2.imwrite(str(path), scene.frame)
    return path, scene


def test_detect_json(cmd, tmp_path):
    path, scene = _scene(tmp_path)
    r = cmd("armctl", "detect", path, "--json")
    assert r.returncode == 0, r.stderr
    objects = json.loads(r.stdout)["objects"]
    assert [o["color"] for o in objects] == ["red", "green", "blue"]
    for o in objects:
        assert set(o) == {"color", "box", "area", "center"}
        assert scenes.iou(o["box"], scene.truth[o["color"]]) > 0.85
        x, y, w, h = o["box"]
        assert o["center"] == [x + w / 2, y + h / 2] and 0 < o["area"] <= w * h


def test_detect_text_and_annotate(cmd, tmp_path):
    path, _ = _scene(tmp_path)
    out = tmp_path / "annotated.png"
    r = cmd("armctl", "detect", path, "--annotate", out, "--color", "green")
    assert r.returncode == 0, r.stderr
    assert r.stdout.startswith("green ") and len(r.stdout.splitlines()) == 1
    drawn, original = cv2.imread(str(out)), cv2.imread(str(path))
    assert drawn.shape == original.shape and (drawn != original).any(axis=2).sum() > 100


def test_detect_with_own_colour_file(cmd, tmp_path):
    path, _ = _scene(tmp_path)
    own = tmp_path / "mine.json"
    own.write_text(json.dumps({"colors": {"red": {"bands": [[[0, 90, 50], [5, 255, 255]],
                                                             [[164, 90, 50], [180, 255, 255]]]}}}))
    r = cmd("armctl", "detect", path, "--json", "--colors", own, "--process-width", "0")
    assert r.returncode == 0, r.stderr
    assert [o["color"] for o in json.loads(r.stdout)["objects"]] == ["red"]


def test_detect_errors_are_one_line_exit_2(cmd, tmp_path):
    (tmp_path / "junk.png").write_bytes(b"junk")
    path, _ = _scene(tmp_path)
    (tmp_path / "bad.json").write_text("{")
    cases = [
        (["detect", tmp_path / "missing.png"], "no such image file"),
        (["detect", tmp_path / "junk.png"], "not an image"),
        (["detect", tmp_path], "directory"),
        (["detect", path, "--annotate", tmp_path / "out.gif"], "cannot write .gif"),
        (["detect", path, "--annotate", tmp_path / "no" / "dir.png"], "cannot write"),
        (["detect", path, "--colors", tmp_path / "bad.json"], "not valid JSON"),
        (["detect", path, "--color", "pink"], "unknown colour"),
        (["detect"], "required"),
    ]
    for argv, message in cases:
        r = cmd("armctl", *argv)
        assert r.returncode == 2, (argv, r.stdout, r.stderr)
        assert len(r.stderr.strip().splitlines()) == 1 and message in r.stderr, (argv, r.stderr)
        assert "Traceback" not in r.stderr
    assert not (tmp_path / "out.gif").exists()
