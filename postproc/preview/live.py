"""The preview in a live browser tab: a meshcat server we own on 127.0.0.1.

`serve()` shows a recorded trajectory and blocks until Ctrl-C or SIGTERM, then stops the server (nothing
is left running). `LiveView` shows an arm that is moving now (`armctl run --sim --view`): its
`update(joints, gripper)` moves the drawn arm, and `follow(source)` polls a pose source (the motion gate's
`joints()` and `gripper()`) from a background thread.
"""
from __future__ import annotations

import signal
import sys
import threading
import time
from typing import Callable, Sequence, TextIO

import numpy as np

from robot_description import RobotModel, load
from runtime.kinematics import Kinematics
from runtime.motion.trajectory import Trajectory

from .draw import CAMERA_POSITION, CAMERA_TARGET, PATH_RGBA, ROOT, build, draw_arm, draw_markers, draw_table, pose_arm
from .overlay import FailedPath, Marker
from .visualizer import LiveSink, Scene, ViewerServer

FOLLOW_HZ = 30.0
TRAIL_EVERY_S = 0.2  # the live tool trail is redrawn at most this often
TRAIL_MIN_STEP_MM = 0.5


class _Served:
    """A server plus a scene that sends to it; closing stops the server."""

    def __init__(self, port: int | None):
        self.server = ViewerServer(port)
        self.sink = LiveSink(self.server)
        self.scene = Scene(self.sink)

    @property
    def url(self) -> str:
        return self.server.url

    def close(self) -> None:
        self.sink.close()
        self.server.stop()


def serve(trajectory: Trajectory, markers: Sequence[Marker] = (), failed: Sequence[Marker | FailedPath] = (),
          port: int | None = None, speed_factor: float = 1.0, model: RobotModel | None = None,
          out: TextIO | None = None, ready: Callable[[str], None] | None = None) -> None:
    """Serve the preview at http://127.0.0.1:PORT/static/ until Ctrl-C or SIGTERM.

    The animation starts when a browser opens the page (and again with the viewer's play/reset buttons)."""
    out = out or sys.stdout
    served = _Served(port)
    previous = _interrupt_on_signals()
    try:
        build(served.scene, model or load(), trajectory, markers, failed, speed_factor)
        print(f"preview: open {served.url}  ({trajectory.duration_s / speed_factor:.1f} s; Ctrl-C ends it)",
              file=out, flush=True)
        if ready:
            ready(served.url)
        while served.server.running:
            time.sleep(0.2)
        print("preview: the viewer server stopped", file=out, flush=True)
    except KeyboardInterrupt:
        pass
    finally:
        served.close()
        for signum, handler in previous.items():
            signal.signal(signum, handler)


def _interrupt_on_signals() -> dict:
    """SIGTERM and SIGINT end serve() as Ctrl-C does (also when started in the background, where SIGINT
    is ignored), so that the server is stopped. Signals can be handled from the main thread only."""
    def handler(signum, frame):
        raise KeyboardInterrupt
    if threading.current_thread() is not threading.main_thread():
        return {}
    return {s: signal.signal(s, handler) for s in (signal.SIGINT, signal.SIGTERM)}


class LiveView:
    """A live viewer of the arm. Use as a context manager, or call close(); the server stops with it."""

    def __init__(self, model: RobotModel | None = None, port: int | None = None, trail: bool = True,
                 markers: Sequence[Marker] = (), out: TextIO | None = None):
        self.model = model or load()
        self.kin = Kinematics(self.model)
        self._served = _Served(port)
        self._lock = threading.Lock()
        self._trail_on = trail
        self._trail: list[np.ndarray] = []
        self._trail_sent = 0.0
        self._follow: threading.Thread | None = None
        self._stop = threading.Event()
        scene = self._served.scene
        scene.camera(CAMERA_POSITION, CAMERA_TARGET)
        draw_table(scene)
        self.arm = draw_arm(scene, self.model, self.model.home_deg, self.model.home_gripper_deg)
        draw_markers(scene, markers)
        print(f"live view: open {self.url}", file=out or sys.stdout, flush=True)

    @property
    def url(self) -> str:
        return self._served.url

    def update(self, joints_deg: Sequence[float], gripper_deg: float) -> None:
        """Draw the arm at this pose (about 1 ms: one message per moving link)."""
        joints = np.asarray(joints_deg, dtype=np.float64)
        with self._lock:
            pose_arm(self._served.scene, self.model, self.arm, joints, float(gripper_deg))
            if self._trail_on:
                self._extend_trail(joints)

    def _extend_trail(self, joints: np.ndarray) -> None:
        p = self.kin.fk(joints)[:3, 3]
        if self._trail and np.linalg.norm(p - self._trail[-1]) < TRAIL_MIN_STEP_MM:
            return
        self._trail.append(p)
        now = time.monotonic()
        if len(self._trail) >= 2 and now - self._trail_sent >= TRAIL_EVERY_S:
            self._served.scene.line(ROOT + "/path", np.array(self._trail) / 1000.0, PATH_RGBA)
            self._trail_sent = now

    def follow(self, source, hz: float = FOLLOW_HZ) -> None:
        """Poll `source.joints()` and `source.gripper()` (a MotionGate, or any Motion) in a daemon thread."""
        def loop():
            period = 1.0 / hz
            last = None
            while not self._stop.is_set():
                joints, gripper = np.asarray(source.joints(), dtype=np.float64), float(source.gripper())
                key = (tuple(np.round(joints, 4)), round(gripper, 4))
                if key != last:
                    try:
                        self.update(joints, gripper)
                    except Exception:  # the viewer went away: the run goes on without it
                        return
                    last = key
                self._stop.wait(period)
        self._follow = threading.Thread(target=loop, name="live-view", daemon=True)
        self._follow.start()

    def close(self) -> None:
        self._stop.set()
        if self._follow is not None:
            self._follow.join(2.0)
        with self._lock:
            self._served.close()

    def __enter__(self) -> "LiveView":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
