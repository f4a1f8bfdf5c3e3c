"""The two loops of the camera module: a video loop that keeps the newest frame, and fixed-period threads.

The video loop reads the camera at its own period and puts each frame into a one-slot holder; the
control loop, in another thread at its own period, always takes the newest frame. A slow consumer
therefore never works through a backlog of old frames: frames it had no time for are overwritten.
"""
from __future__ import annotations

import threading
import time
from dataclasses import dataclass
from typing import Callable

import numpy as np

from .camera import Source


@dataclass(frozen=True)
class Frame:
    seq: int  # 1, 2, 3, ... in capture order
    stamp: float  # time.monotonic() when captured
    image: np.ndarray


class LatestFrame:
    """One slot holding the newest frame. put() replaces; latest() never returns an older frame twice."""

    def __init__(self):
        self._cond = threading.Condition()
        self._frame: Frame | None = None
        self._taken = 0  # seq of the last frame a reader took
        self._closed = False
        self.overwritten = 0  # frames replaced before anyone took them

    def put(self, image: np.ndarray, stamp: float | None = None) -> None:
        with self._cond:
            seq = 1 if self._frame is None else self._frame.seq + 1
            if self._frame is not None and self._frame.seq > self._taken:
                self.overwritten += 1
            self._frame = Frame(seq, time.monotonic() if stamp is None else stamp, image)
            self._cond.notify_all()

    def latest(self, newer_than: int = 0, timeout: float | None = 0.0) -> Frame | None:
        """The newest frame if its seq > newer_than; waits up to timeout (None: forever) for one."""
        deadline = None if timeout is None else time.monotonic() + timeout
        with self._cond:
            while self._frame is None or self._frame.seq <= newer_than:
                if self._closed:
                    return None
                remaining = None if deadline is None else deadline - time.monotonic()
                if remaining is not None and remaining <= 0:
                    return None
                self._cond.wait(remaining)
            self._taken = max(self._taken, self._frame.seq)
            return self._frame

    @property
    def seq(self) -> int:
        with self._cond:
            return 0 if self._frame is None else self._frame.seq

    def close(self) -> None:
        with self._cond:
            self._closed = True
            self._cond.notify_all()

    @property
    def closed(self) -> bool:
        return self._closed


class PeriodicThread:
    """Calls step() every period seconds on a fixed schedule, in its own thread, until step() returns
    False, stop() is called, or step() raises (the exception is kept in `error`). A late step does not
    shift the schedule; ticks missed entirely are skipped and counted in `overruns`."""

    def __init__(self, name: str, period_s: float, step: Callable[[], bool]):
        if not period_s > 0:
            raise ValueError(f"{name}: period must be positive, not {period_s}")
        self.name = name
        self.period_s = period_s
        self._step = step
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name=name, daemon=True)
        self.error: BaseException | None = None
        self.ticks = 0
        self.overruns = 0

    def start(self) -> "PeriodicThread":
        self._thread.start()
        return self

    def _run(self) -> None:
        next_tick = time.monotonic()
        try:
            while not self._stop.is_set():
                self.ticks += 1
                if not self._step():
                    break
                next_tick += self.period_s
                delay = next_tick - time.monotonic()
                if delay < 0:
                    self.overruns += int(-delay // self.period_s) + 1
                    next_tick = time.monotonic()
                elif self._stop.wait(delay):
                    break
        except BaseException as exc:  # handed to whoever waits on this loop
            self.error = exc

    def stop(self) -> None:
        self._stop.set()

    def join(self, timeout: float | None = None) -> bool:
        if self._thread.ident is None:
            return True  # never started
        self._thread.join(timeout)
        return not self._thread.is_alive()

    @property
    def running(self) -> bool:
        return self._thread.is_alive()


class VideoLoop:
    """Reads a source at a fixed period into a LatestFrame. The slot closes when the source ends."""

    def __init__(self, source: Source, period_s: float, slot: LatestFrame | None = None):
        self.source = source
        self.slot = slot or LatestFrame()
        self.frames = 0
        self._thread = PeriodicThread("video loop", period_s, self._step)

    def _step(self) -> bool:
        try:
            image = self.source.read()
        except BaseException:
            self.slot.close()
            raise
        if image is None:
            self.slot.close()
            return False
        self.frames += 1
        self.slot.put(image)
        return True

    def start(self) -> "VideoLoop":
        self._thread.start()
        return self

    def stop(self, timeout: float = 2.0) -> None:
        self._thread.stop()
        self._thread.join(timeout)
        self.slot.close()

    @property
    def error(self) -> BaseException | None:
        return self._thread.error

    @property
    def running(self) -> bool:
        return self._thread.running
