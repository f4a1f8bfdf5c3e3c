"""Keeping a coloured object centred in the wrist camera's view, and TRACK's side of it.

The controller is incremental: each new frame, the object's offset from the image centre is turned
into angles with the camera's field of view, and the base yaw (J1) and wrist pitch (J4) are moved by
`gain` times the joint motion that would cancel that angle. Which joint moves for which image axis
comes from the arm's pose (the joints' axes seen from the camera), so a rolled wrist or a camera
looking steeply down is handled too; with the image upright, J1 serves horizontal error and J4
vertical error. Each axis has a dead band with hysteresis: it stops correcting inside `dead_band_deg`
and starts again only beyond `resume_deg`, so the arm does not hunt around the centre.

Every command goes through `runtime.robot.Motion.move_joints` (the motion gate's checks apply) and is
first clamped to the robot description's joint limits. Losing the object for `lost_frames` frames in a
row ends a follow; nothing is commanded while it is not seen.

`CameraTracker` is the `runtime.robot.VisionPort` for RASM's TRACK: the video loop (capture into a
one-slot newest-frame holder) and the control loop (detect, decide, command) run in separate threads
with fixed periods.
"""
from __future__ import annotations

import math
import threading
import time
from dataclasses import dataclass, field

import numpy as np

from robot_description import RobotModel
from ..kinematics import Kinematics, default
from ..robot import Motion, MotionRefused, Speed, Stopped, TrackResult
from .camera import Source
from .detector import Detection, Detector
from .loops import LatestFrame, PeriodicThread, VideoLoop
from .pinhole import Mount, Pinhole

CONTINUE_S = 0.5  # a follow starting this soon after the last one of the same colour continues it
YAW_JOINT = 0  # J1
PITCH_JOINT = 3  # J4


@dataclass(frozen=True)
class TrackerSettings:
    gain: float = 0.6  # fraction of the angular error corrected per frame (0 < gain <= 1)
    dead_band_deg: float = 1.0  # an axis inside this is held ...
    resume_deg: float = 2.0  # ... until its error exceeds this (hysteresis)
    max_step_deg: float = 5.0  # largest joint change per control step
    lost_frames: int = 10  # frames in a row without the object that end a follow
    settle_frames: int = 3  # frames in a row centred that count as "centred" for until_centred
    video_hz: float = 30.0  # the camera's frame rate
    control_hz: float = 15.0
    frame_timeout_s: float = 1.0  # no frame for this long: the camera has stopped
    limit_margin_deg: float = 0.5  # stay this far inside the joint limits
    speed: Speed = Speed(joint_deg_s=120.0, joint_accel_deg_s2=600.0)

    def __post_init__(self):
        if not 0 < self.gain <= 1:
            raise ValueError(f"gain {self.gain} outside (0, 1]")
        if not 0 <= self.dead_band_deg <= self.resume_deg:
            raise ValueError("need 0 <= dead_band_deg <= resume_deg")
        if self.lost_frames < 1 or self.settle_frames < 1:
            raise ValueError("lost_frames and settle_frames must be at least 1")
        if not (self.video_hz > 0 and self.control_hz > 0 and self.max_step_deg > 0):
            raise ValueError("rates and max_step_deg must be positive")


@dataclass
class Step:
    """What the controller made of one frame."""

    result: TrackResult
    error_deg: tuple[float, float] | None  # (right of centre, below centre); None when not seen
    command: np.ndarray | None  # joint angles to move to, or None (hold)
    at_limit: bool = False


def _joint_axis_world(index: int, joints_deg, tool_pose: np.ndarray) -> np.ndarray:
    if index == 0:
        return np.array([0.0, 0.0, 1.0])
    if index in (1, 2, 3):
        yaw = math.radians(joints_deg[0])
        return np.array([-math.sin(yaw), math.cos(yaw), 0.0])
    return tool_pose[:3, 0].copy()


class CentringController:
    """The incremental controller with per-axis hysteresis. Holds only the hysteresis and loss counts."""

    DAMPING = 0.05  # damped least squares: a pose where a joint barely moves the image stays calm

    def __init__(self, kinematics: Kinematics | None = None, optics: Pinhole = Pinhole(), mount: Mount = Mount(),
                 settings: TrackerSettings = TrackerSettings(), joints: tuple[int, int] = (YAW_JOINT, PITCH_JOINT)):
        self.kinematics = kinematics or default()
        self.model: RobotModel = self.kinematics.model
        self.optics = optics
        self.mount = mount
        self.settings = settings
        self.joints = joints
        self.lower = np.array(self.model.lower_deg) + settings.limit_margin_deg
        self.upper = np.array(self.model.upper_deg) - settings.limit_margin_deg
        self.reset()

    def reset(self) -> None:
        self.holding = [False, False]
        self.lost = 0  # frames in a row without the object
        self.centred_run = 0  # frames in a row centred
        self.stuck = 0  # frames in a row off centre with no move possible (joint limits)

    def errors_deg(self, detection: Detection, width: int, height: int) -> tuple[float, float]:
        return self.optics.scaled_to(width, height).angles_deg(*detection.center)

    def is_centred(self, error_deg) -> bool:
        return all(abs(e) <= self.settings.dead_band_deg for e in error_deg)

    def step(self, detection: Detection | None, width: int, height: int, joints_deg) -> Step:
        if detection is None:
            self.lost += 1
            self.centred_run = self.stuck = 0
            return Step(TrackResult(found=False), None, None)
        self.lost = 0
        error = self.errors_deg(detection, width, height)
        s = self.settings
        for axis, e in enumerate(error):
            if self.holding[axis] and abs(e) > s.resume_deg:
                self.holding[axis] = False
            elif not self.holding[axis] and abs(e) <= s.dead_band_deg:
                self.holding[axis] = True
        centred = all(self.holding)
        self.centred_run = self.centred_run + 1 if centred else 0
        cx, cy = detection.center
        result = TrackResult(found=True, x=cx, y=cy, area=float(detection.area), centred=centred)
        if centred:
            self.stuck = 0
            return Step(result, error, None)
        active = [0.0 if self.holding[a] else math.radians(e) for a, e in enumerate(error)]
        command, at_limit = self._command(active, np.asarray(joints_deg, dtype=np.float64))
        self.stuck = self.stuck + 1 if command is None else 0
        return Step(result, error, command, at_limit)

    def _command(self, error_rad, joints: np.ndarray) -> tuple[np.ndarray | None, bool]:
        """Joint targets that turn the camera by gain x the error; clamped to the limits."""
        pose = self.kinematics.fk(joints)
        _, cam_rot = self.mount.camera_pose(pose)
        # Camera rotation wanted (camera frame: right, down): tilt down by the vertical angle is a
        # negative turn about "right"; pan right by the horizontal angle is a positive turn about "down".
        wanted = np.array([-error_rad[1], error_rad[0]])
        axes = np.column_stack([(cam_rot.T @ _joint_axis_world(j, joints, pose))[:2] for j in self.joints])
        lam2 = self.DAMPING ** 2
        dq = axes.T @ np.linalg.solve(axes @ axes.T + lam2 * np.eye(2), wanted)
        dq = np.clip(np.degrees(dq) * self.settings.gain, -self.settings.max_step_deg, self.settings.max_step_deg)
        target = joints.copy()
        for j, d in zip(self.joints, dq):
            target[j] = joints[j] + d
        clamped = np.clip(target, np.minimum(self.lower, joints), np.maximum(self.upper, joints))
        at_limit = bool(np.any(np.abs(clamped - target) > 1e-9))
        if np.allclose(clamped, joints, atol=1e-6):
            return None, at_limit
        return clamped, at_limit


@dataclass
class FollowLog:
    """What the last follow did, frame by frame (for tests, the pendant and tuning)."""

    errors_deg: list = field(default_factory=list)  # (right, below) per frame the object was seen
    commands: int = 0
    frames: int = 0
    reason: str = ""  # "centred", "time", "lost", "at limit", "no frames", "refused: ..."


class CameraTracker:
    """The colour tracker as programs use it (implements runtime.robot.VisionPort)."""

    def __init__(self, source: Source, motion: Motion, *, detector: Detector | None = None,
                 kinematics: Kinematics | None = None, optics: Pinhole = Pinhole(), mount: Mount = Mount(),
                 settings: TrackerSettings = TrackerSettings()):
        self.source = source
        self.motion = motion
        self.detector = detector or Detector()
        self.settings = settings
        self.controller = CentringController(kinematics, optics, mount, settings)
        self._video: VideoLoop | None = None
        self._stop = threading.Event()
        self._lock = threading.Lock()
        self.log = FollowLog()
        self._last_color: str | None = None
        self._closed = False
        self._last_end = -math.inf

    # the video loop: started on first use, runs until close()
    def start(self) -> LatestFrame:
        """Start the video loop if it is not running; returns its newest-frame slot."""
        with self._lock:
            if self._video is None:
                self._video = VideoLoop(self.source, 1.0 / self.settings.video_hz)
                if self._closed:
                    self._video.slot.close()  # closed for good: finds and follows see no frames
                else:
                    self._video.start()
            return self._video.slot

    def close(self) -> None:
        with self._lock:
            video, self._video, self._closed = self._video, None, True
        if video is not None:
            video.stop()
        self.source.close()

    def __enter__(self) -> "CameraTracker":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    @property
    def slot(self) -> LatestFrame:
        return self.start()

    def stop(self) -> None:
        """End a follow in progress (from another thread); follow raises Stopped."""
        self._stop.set()

    def _check_color(self, color: str) -> None:
        self.detector.table.get(color)  # UserError naming the colour file for an unknown colour

    def _fresh_frame(self, newer_than: int):
        frame = self.slot.latest(newer_than, timeout=self.settings.frame_timeout_s)
        if frame is None:
            self._raise_camera_error()
        return frame

    def _raise_camera_error(self) -> None:
        """A source that failed (rather than ended) is the program's problem: say what happened."""
        video = self._video
        if video is not None and video.error is not None:
            raise video.error

    # VisionPort
    def find(self, color: str) -> TrackResult:
        """Where `color` is in a frame taken after this call; not found if the camera gives none."""
        self._check_color(color)
        frame = self._fresh_frame(self.slot.seq)
        if frame is None:
            return TrackResult(found=False)
        h, w = frame.image.shape[:2]
        d = self.detector.find(frame.image, color)
        if d is None:
            return TrackResult(found=False)
        cx, cy = d.center
        centred = self.controller.is_centred(self.controller.errors_deg(d, w, h))
        return TrackResult(True, cx, cy, float(d.area), centred)

    def follow(self, color: str, duration_ms: float, until_centred: bool) -> TrackResult:
        """Keep `color` centred for duration_ms (<= 0: no time limit), or until it is centred, or until
        it is lost for lost_frames frames. Returns the last frame's result."""
        self._check_color(color)
        if not math.isfinite(duration_ms):
            raise ValueError(f"duration {duration_ms} ms is not finite")
        if duration_ms <= 0 and not until_centred:
            raise ValueError("a follow needs a duration, or until_centred")
        self._stop.clear()
        # Back-to-back follows of one colour (the pendant follows in short slices) keep the dead band's
        # state, so that slicing does not make the arm hunt; anything else starts afresh.
        continuing = color == self._last_color and time.monotonic() - self._last_end < CONTINUE_S
        if not continuing:
            self.controller.reset()
        self.controller.lost = self.controller.stuck = 0
        self.log = log = FollowLog()
        slot = self.slot
        deadline = time.monotonic() + duration_ms / 1000.0 if duration_ms > 0 else math.inf
        state = {"seq": slot.seq, "result": TrackResult(found=False), "since": time.monotonic()}
        s = self.settings

        def control_step() -> bool:
            if self._stop.is_set():
                raise Stopped("tracking stopped")
            now = time.monotonic()
            if now >= deadline:
                log.reason = "time"
                return False
            frame = slot.latest(state["seq"], timeout=0.0)
            if frame is None:
                if slot.closed or now - state["since"] > s.frame_timeout_s:
                    log.reason = "no frames"
                    state["result"] = TrackResult(found=False)
                    return False
                return True
            state["seq"], state["since"] = frame.seq, now
            log.frames += 1
            h, w = frame.image.shape[:2]
            step = self.controller.step(self.detector.find(frame.image, color), w, h, self.motion.joints())
            state["result"] = step.result
            if step.error_deg is not None:
                log.errors_deg.append(step.error_deg)
            if not step.result.found and self.controller.lost >= s.lost_frames:
                log.reason = "lost"
                return False
            if until_centred and self.controller.centred_run >= s.settle_frames:
                log.reason = "centred"
                return False
            if self.controller.stuck >= s.lost_frames:
                log.reason = "at limit"  # seen, not centred, and the joints can go no further
                state["result"] = _not_centred(step.result)
                return False
            if step.command is not None:
                try:
                    self.motion.move_joints(step.command, s.speed)
                except MotionRefused as exc:
                    log.reason = f"refused: {exc}"
                    state["result"] = _not_centred(step.result)
                    return False
                log.commands += 1
            return True

        loop = PeriodicThread("control loop", 1.0 / s.control_hz, control_step).start()
        while not loop.join(0.05):
            if self._stop.is_set():
                loop.stop()
        loop.join()
        self._last_color, self._last_end = color, time.monotonic()
        if loop.error is not None:
            raise loop.error
        if self._stop.is_set() and not log.reason:
            raise Stopped("tracking stopped")
        if log.reason == "no frames":
            self._raise_camera_error()
        result = state["result"]
        if log.reason == "time" and until_centred:
            result = _not_centred(result) if self.controller.centred_run < s.settle_frames else result
        return result


def _not_centred(r: TrackResult) -> TrackResult:
    return TrackResult(r.found, r.x, r.y, r.area, False)


def open_tracker(motion: Motion, camera: str | None = None, sim: bool = False, scene: str | None = None,
                 settings: TrackerSettings = TrackerSettings(), kinematics: Kinematics | None = None
                 ) -> CameraTracker:
    """The tracker for `armctl` and the pendant: the simulated camera on the simulated arm (sim=True,
    balls from `scene` or the bundled sim_scene.json), else the camera `camera` names ("0", a device,
    a video file, a folder of images; see camera.open_source; default the first USB camera)."""
    if sim:
        from .simcamera import SimCamera, load_scene
        source: Source = SimCamera(motion.joints, load_scene(scene), kinematics=kinematics)
    else:
        from .camera import open_source
        source = open_source(camera or "0")
    return CameraTracker(source, motion, kinematics=kinematics, settings=settings)
