"""`armctl detect --annotate` never replaces its input, and a failed write changes nothing."""
from __future__ import annotations

import cv2
import numpy as np

from runtime.vision import scenes


def _scene(tmp_path):
    path = tmp_path / "photo.png"
    cv2.imwrite(str(path), scenes.make_scene(np.random.default_rng(5)).frame)
    return path


def test_annotate_onto_the_input_is_refused(cmd, tmp_path):
    photo = _scene(tmp_path)
    before = photo.read_bytes()
    for same in (photo, tmp_path / "." / "photo.png"):
        r = cmd("armctl", "detect", photo, "--annotate", same)
        assert r.returncode == 2 and "Traceback" not in r.stderr
        assert r.stderr.strip() == f"armctl: error: --annotate {same} would overwrite the input"
        assert photo.read_bytes() == before


def test_annotate_into_a_missing_folder_is_one_line_naming_it(cmd, tmp_path):
    photo = _scene(tmp_path)
    out = tmp_path / "no" / "out.png"
    r = cmd("armctl", "detect", photo, "--annotate", out)
    assert r.returncode == 2
    assert r.stderr.strip() == f"armctl: error: cannot write {out}: No such file or directory"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["photo.png"]
