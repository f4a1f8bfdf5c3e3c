"""Frame sources (video file, image folder, still image, USB camera errors) and the two-loop plumbing."""
from __future__ import annotations

import threading
import time

import cv2
import numpy as np
import pytest

from runtime.vision import camera
from runtime.vision.camera import CameraError, ImageFolder, StillImage, VideoFile, open_source, read_image
from runtime.vision.loops import LatestFrame, PeriodicThread, VideoLoop


def _numbered(i: int, size=(120, 160)) -> np.ndarray:
    frame = np.zeros((*size, 3), np.uint8)
    frame[:, :] = (i * 20 % 256, 100, 200)
    return frame


def test_video_file_frames_in_order_then_none(tmp_path):
    path = tmp_path / "clip.avi"
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 30, (160, 120))
    assert writer.isOpened()
    for i in range(6):
        writer.write(_numbered(i))
    writer.release()
    src = open_source(str(path))
    assert isinstance(src, VideoFile)
    frames = []
    while (f := src.read()) is not None:
        frames.append(f)
    src.close()
    assert len(frames) == 6 and frames[0].shape == (120, 160, 3)
    assert [int(round(f[60, 80, 0] / 20)) for f in frames] == list(range(6))  # MJPG is lossy, not that lossy
    looped = VideoFile(path, loop=True)
    assert sum(looped.read() is not None for _ in range(14)) == 14
    looped.close()


def test_image_folder_in_name_order(tmp_path):
    for i in (2, 0, 1):
        cv2.imwrite(str(tmp_path / f"f{i:03d}.png"), _numbered(i))
    (tmp_path / "notes.txt").write_text("not an image")
    src = open_source(str(tmp_path))
    assert isinstance(src, ImageFolder)
    got = [src.read() for _ in range(4)]
    assert [int(g[0, 0, 0]) for g in got[:3]] == [0, 20, 40] and got[3] is None
    loop = ImageFolder(tmp_path, loop=True)
    assert [int(loop.read()[0, 0, 0]) for _ in range(5)] == [0, 20, 40, 0, 20]
    loop.close()
    assert loop.read() is None


def test_still_image_repeats_until_closed(tmp_path):
    path = tmp_path / "one.png"
    cv2.imwrite(str(path), _numbered(3))
    src = open_source(str(path))
    assert isinstance(src, StillImage)
    assert np.array_equal(src.read(), src.read())
    src.close()
    assert src.read() is None


def test_unreadable_sources_are_one_line_errors(tmp_path):
    (tmp_path / "empty").mkdir()
    (tmp_path / "bad.png").write_bytes(b"\x89PNG not really")
    (tmp_path / "bad.avi").write_bytes(b"not a video")
    cases = {str(tmp_path / "nothing"): "no such", str(tmp_path / "empty"): "no images",
             str(tmp_path / "bad.png"): "not an image", str(tmp_path / "bad.avi"): "not a video"}
    for spec, message in cases.items():
        with pytest.raises(CameraError, match=message) as info:
            open_source(spec)
        assert spec in str(info.value) and "\n" not in str(info.value)


def test_a_missing_usb_camera_says_which_device():
    with pytest.raises(CameraError, match="cannot open camera /dev/video99"):
        open_source("/dev/video99")


def test_read_image_and_encode(tmp_path):
    with pytest.raises(CameraError, match="no such image"):
        read_image(tmp_path / "x.png")
    data = camera.encode_image(_numbered(1), ".png")
    (tmp_path / "y.png").write_bytes(data)
    assert np.array_equal(read_image(tmp_path / "y.png"), _numbered(1))
    with pytest.raises(CameraError, match=r"cannot write \.gif"):
        camera.encode_image(_numbered(1), ".gif")


# the newest-frame holder and the loops
def test_latest_frame_gives_the_newest_and_never_the_same_twice():
    slot = LatestFrame()
    assert slot.latest(timeout=0) is None
    for i in range(3):
        slot.put(_numbered(i))
    f = slot.latest()
    assert f.seq == 3 and int(f.image[0, 0, 0]) == 40
    assert slot.overwritten == 2
    assert slot.latest(newer_than=f.seq, timeout=0.01) is None
    threading.Timer(0.05, slot.put, args=(_numbered(4),)).start()
    assert slot.latest(newer_than=f.seq, timeout=5).seq == 4
    slot.close()
    assert slot.latest(newer_than=4, timeout=None) is None  # closed: no waiting forever


def test_periodic_thread_keeps_its_period_and_reports_errors():
    stamps = []

    def step():
        stamps.append(time.monotonic())
        return len(stamps) < 12

    loop = PeriodicThread("t", 0.02, step).start()
    assert loop.join(5)
    assert len(stamps) == 12
    assert 0.01 < np.median(np.diff(stamps)) < 0.04  # loose: the machine is shared

    def boom():
        raise RuntimeError("camera unplugged")

    failing = PeriodicThread("f", 0.01, boom).start()
    assert failing.join(5) and isinstance(failing.error, RuntimeError)
    with pytest.raises(ValueError):
        PeriodicThread("z", 0, step)


class _Counting:
    """A source whose frames carry their number; reading is cheap and instant."""

    def __init__(self, limit=10**9):
        self.n = 0
        self.limit = limit

    def read(self):
        if self.n >= self.limit:
            return None
        self.n += 1
        frame = np.zeros((4, 4, 3), np.uint8)
        frame[0, 0, 0], frame[0, 0, 1] = self.n % 256, self.n // 256
        return frame

    def close(self):
        pass


def test_a_slow_consumer_gets_the_newest_frame_not_a_backlog():
    src = _Counting()
    video = VideoLoop(src, 0.002).start()
    try:
        first = video.slot.latest(timeout=5)
        time.sleep(0.2)  # a control step that took far longer than a frame
        f = video.slot.latest(newer_than=first.seq, timeout=5)
        produced = src.n
        number = int(f.image[0, 0, 0]) + 256 * int(f.image[0, 0, 1])
        assert number >= produced - 2  # the newest (one may be in flight), not first.seq + 1
        assert number > first.seq + 10 and video.slot.overwritten > 10
    finally:
        video.stop()
    assert not video.running


def test_video_loop_ends_with_its_source():
    video = VideoLoop(_Counting(limit=5), 0.001).start()
    seen = 0
    while (f := video.slot.latest(newer_than=seen, timeout=5)) is not None:
        seen = f.seq
    assert video.slot.closed and seen <= 5 and video.frames == 5
