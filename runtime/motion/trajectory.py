"""The timed trajectory of a program, recorded from the real interpreter and the real motion gate.

`simulate(program, model)` runs a loaded program through the interpreter `armctl run` uses (runtime.engines:
the native engine where built) and `MotionGate` on a `VirtualClock`, with a `RecordingDriver` as the servo layer. Every all-servo move the
gate sends is kept with the virtual time it was sent at, so the preview replays exactly the commands,
timing and stops the robot would get. `Trajectory.sample(t)` says where the arm is at time t, using the
planner's own interpolation (the board drives every servo at constant speed).
"""
from __future__ import annotations

import bisect
import re
from dataclasses import dataclass, field
from typing import Callable, NamedTuple, Sequence

import numpy as np

from robot_description import RobotModel

from ..kinematics import Kinematics
from ..errors import UserError
from ..gc_pause import no_gc
from ..rasm.isa import Op
from ..robot import SIGNAL_BUZZER, SIGNAL_GRIPPER, SIGNAL_LED, MotionRefused, RobotFault, Stopped, VirtualClock
from . import planner
from .gate import MotionGate

# No limit on robot time by default (a drawing of 100 000 moves runs for hours): an endless LOOP is cut by
# the interpreter's step budget instead. A time limit, when asked for, cuts the run and says what is left out.
DEFAULT_TIME_LIMIT_S: float | None = None
DEFAULT_STEP_BUDGET = 2_000_000


class TimedSegment(NamedTuple):  # named tuples, not dataclasses: ~10^5 of each in a long program's preview
    """One command as the servos got it: from `start_joints` at `start_s`, a planner Segment."""

    start_s: float
    start_joints: tuple[float, ...]
    start_gripper: float
    segment: planner.Segment

    @property
    def end_s(self) -> float:
        return self.start_s + self.segment.duration_s


class Event(NamedTuple):
    """Something the program did at a time: a finished motion instruction, a signal, the end."""

    time_s: float
    kind: str  # "motion", "signal", "refused", "stopped", "error", "end"
    line: int | None = None
    text: str = ""
    target: str = ""  # the target's name, for a motion instruction with a named target


@dataclass(frozen=True)
class Trajectory:
    """Where the arm is over time: the start pose and every timed segment, in order of start time."""

    start_joints: tuple[float, ...]
    start_gripper: float
    segments: tuple[TimedSegment, ...] = ()
    events: tuple[Event, ...] = ()
    end_s: float = 0.0  # the program's end (waits after the last move included)
    outcome: str = "finished"  # "finished", or why the run ended early
    _starts: tuple[float, ...] = field(default=(), init=False, repr=False, compare=False)

    def __post_init__(self):
        object.__setattr__(self, "_starts", tuple(s.start_s for s in self.segments))

    @property
    def duration_s(self) -> float:
        last = self.segments[-1].end_s if self.segments else 0.0
        return max(self.end_s, last)

    @property
    def finished(self) -> bool:
        return self.outcome == "finished"

    def sample(self, t: float) -> tuple[np.ndarray, float]:
        """Joint angles (deg) and gripper angle at time t (s); before the start and after the end, held."""
        i = bisect.bisect_right(self._starts, t) - 1
        if i < 0:
            return np.asarray(self.start_joints, dtype=np.float64), float(self.start_gripper)
        seg = self.segments[i]
        return planner.interpolate(seg.start_joints, seg.segment, seg.start_gripper, t - seg.start_s)

    def sample_many(self, times: Sequence[float]) -> tuple[np.ndarray, np.ndarray]:
        """Joints (N,5) and gripper (N,) at many times: `sample` on arrays (the same arithmetic as
        planner.interpolate), for the hundreds of thousands of times a long program's preview takes."""
        times = np.asarray(times, dtype=np.float64).reshape(-1)
        if not self.segments:
            return (np.tile(np.asarray(self.start_joints, dtype=np.float64), (len(times), 1)),
                    np.full(len(times), float(self.start_gripper)))
        starts, q0, q1, g0, g1, duration = self.segment_arrays()
        i = np.searchsorted(starts, times, side="right") - 1
        before = i < 0
        i = np.maximum(i, 0)
        d = duration[i]
        f = np.where(d <= 0, 1.0, np.minimum(1.0, np.maximum(0.0, (times - starts[i]) / np.where(d <= 0, 1.0, d))))
        joints = q0[i] + f[:, None] * (q1[i] - q0[i])
        gripper = g0[i] + f * (g1[i] - g0[i])
        if before.any():
            joints[before] = np.asarray(self.start_joints, dtype=np.float64)
            gripper[before] = float(self.start_gripper)
        return joints, gripper

    def segment_arrays(self) -> tuple[np.ndarray, ...]:
        """The segments as arrays, built once: start times (N,), start and end joints (N,5), start and end
        gripper (N,), durations (N,)."""
        cached = self.__dict__.get("_segment_arrays")
        if cached is None:
            segs = self.segments
            cached = (np.array(self._starts, dtype=np.float64),
                      np.array([s.start_joints for s in segs], dtype=np.float64),
                      np.array([s.segment.joints_deg for s in segs], dtype=np.float64),
                      np.array([s.start_gripper for s in segs], dtype=np.float64),
                      np.array([s.segment.gripper_deg for s in segs], dtype=np.float64),
                      np.array([s.segment.duration_s for s in segs], dtype=np.float64))
            object.__setattr__(self, "_segment_arrays", cached)
        return cached

    def knot_times(self) -> np.ndarray:
        """Every time the motion changes: segment starts and ends, the end of the program."""
        if not self.segments:
            return np.unique([0.0, self.duration_s])
        starts, *_, duration = self.segment_arrays()
        return np.unique(np.concatenate([[0.0, self.duration_s], starts, starts + duration]))

    def tool_path(self, kin: Kinematics, max_step_deg: float = 1.0) -> np.ndarray:
        """The tool point (N,3 mm) along the whole trajectory, finely enough to draw it as a line."""
        return kin.positions_batch(self.sample_many(frame_times(self, fps=0.0, max_step_deg=max_step_deg))[0])


def frame_times(trajectory: Trajectory, fps: float = 30.0, max_step_deg: float = 2.0) -> np.ndarray:
    """Times to sample for drawing: every knot, a `fps` grid, and enough points that no joint turns more
    than `max_step_deg` between two of them (so straight-line interpolation in the viewer stays close)."""
    times = [trajectory.knot_times()]
    for s in trajectory.segments:
        change = float(np.max(np.abs(np.subtract(s.segment.joints_deg, s.start_joints)), initial=0.0))
        n = max(int(np.ceil(change / max_step_deg)), int(np.ceil(s.segment.duration_s * fps)), 1)
        times.append(s.start_s + np.linspace(0.0, s.segment.duration_s, n + 1))
    if fps > 0 and trajectory.duration_s > 0:
        times.append(np.arange(0.0, trajectory.duration_s, 1.0 / fps))
    all_times = np.unique(np.round(np.concatenate(times), 9))
    return all_times[all_times <= trajectory.duration_s + 1e-9]


class RecordingDriver:
    """A ServoDriver that keeps every move with the virtual time it was sent, and answers from it."""

    def __init__(self, clock: VirtualClock, start_joints: Sequence[float], start_gripper: float):
        self.clock = clock
        self.start_joints = tuple(float(v) for v in start_joints)
        self.start_gripper = float(start_gripper)
        self.segments: list[TimedSegment] = []
        self.led: list[tuple[float, tuple[int, int, int]]] = []
        self.beeps: list[tuple[float, int]] = []

    def pose_at(self, t: float) -> tuple[np.ndarray, float]:
        """Where the servos are at time t (not before the last command: commands arrive in time order)."""
        if not self.segments:
            return np.asarray(self.start_joints, dtype=np.float64), self.start_gripper
        last = self.segments[-1]
        return planner.interpolate(last.start_joints, last.segment, last.start_gripper, t - last.start_s)

    def move(self, joints_deg: Sequence[float], gripper_deg: float, duration_ms: int) -> None:
        now = self.clock.now()
        if self.segments:  # the board starts from wherever the servos are
            last = self.segments[-1]
            joints, gripper = planner.interpolate_values(last.start_joints, last.segment, last.start_gripper,
                                                         now - last.start_s)
        else:
            joints, gripper = self.start_joints, self.start_gripper
        segment = planner.Segment(tuple(map(float, joints_deg)), float(gripper_deg), duration_ms / 1000.0)
        if self.segments and self.segments[-1].start_s >= now:  # replaced before it began (a hold)
            self.segments.pop()
        self.segments.append(TimedSegment(now, joints, float(gripper), segment))

    def read_joints(self) -> tuple[np.ndarray, float]:
        return self.pose_at(self.clock.now())

    def set_led(self, rgb: tuple[int, int, int]) -> None:
        self.led.append((self.clock.now(), tuple(rgb)))

    def buzzer(self, tenths_of_second: int) -> None:
        self.beeps.append((self.clock.now(), int(tenths_of_second)))

    def torque(self, on: bool) -> None:
        pass


class PreviewIO:
    """The kit's signals for a preview: outputs act as on the robot (signal 0 moves the gripper through the
    gate). An input preset in `inputs` behaves as in `armctl run --sim --input N=V` (it never changes);
    an input not preset is assumed to arrive at once, since nobody presses buttons in a preview."""

    def __init__(self, motion: MotionGate, driver: RecordingDriver, record: Callable[[str], None],
                 inputs: dict[int, int] | None = None):
        self.motion = motion
        self.driver = driver
        self.record = record
        self.inputs = dict(inputs or {})

    def set_signal(self, number: int, value: int) -> None:
        g = self.motion.model.gripper
        if number == SIGNAL_GRIPPER:
            self.motion.grip(g.closed_deg if int(value) else g.open_deg)
        elif number == SIGNAL_LED:
            v = int(value)
            rgb = (0, 0, 0) if v == 0 else (255, 255, 255) if v == 1 else ((v >> 16) & 255, (v >> 8) & 255, v & 255)
            self.driver.set_led(rgb)
        elif number == SIGNAL_BUZZER:
            self.driver.buzzer(int(value))
        self.record(f"signal {number} = {value}")

    def wait_signal(self, number: int, value: int, timeout_ms: float) -> bool:
        if number not in self.inputs or self.inputs[number] == int(value):
            self.record(f"input {number} == {value}" + ("" if number in self.inputs else " (assumed)"))
            return True
        if timeout_ms < 0:
            raise ValueError(f"input {number} is preset to {self.inputs[number]}: waiting for {value} never ends")
        self.motion.wait(timeout_ms)
        self.record(f"input {number} == {value} timed out")
        return False


def record_motion(model: RobotModel, drive: Callable[[MotionGate], None],
                  start_joints: Sequence[float] | None = None, start_gripper: float | None = None,
                  time_limit_s: float | None = DEFAULT_TIME_LIMIT_S) -> Trajectory:
    """Run `drive(gate)` against a real MotionGate on a virtual clock and return what the servos got."""
    return _Recorder(model, start_joints, start_gripper, time_limit_s).run(drive)


def simulate(program, model: RobotModel, *, step_budget: int | None = DEFAULT_STEP_BUDGET,
             time_limit_s: float | None = DEFAULT_TIME_LIMIT_S, start_joints: Sequence[float] | None = None,
             start_gripper: float | None = None, inputs: dict[int, int] | None = None,
             engine: str = "auto") -> Trajectory:
    """The timed trajectory of a loaded program (runtime.rasm.binary.load_program), run as the robot runs it.

    A move the gate refuses ends the run there, as it would on the robot; the trajectory up to it is kept
    and `outcome` says what happened. An endless program is cut by `step_budget` (interpreter steps), or
    after `time_limit_s` of robot time when one is given (`outcome` then names the last motion shown)."""
    from ..engines import interpreter_class  # the interpreter is only needed to simulate a whole program

    Interpreter = interpreter_class(engine)  # the engine armctl run would use

    recorder = _Recorder(model, start_joints, start_gripper, time_limit_s)
    recorder.program = program

    def drive(gate: MotionGate) -> None:
        io = PreviewIO(gate, recorder.driver, lambda text: recorder.event("signal", text), inputs)
        Interpreter(program, gate, io=io, vision=None, on_event=recorder.on_interpreter_event,
                    step_budget=step_budget, preview=True).run()

    with no_gc():  # a long program's run makes a few objects per move, all kept
        return recorder.run(drive)


class _TimeLimit(Exception):
    pass


_TARGET_FIELD = {Op.MOVJ: 2, Op.MOVL: 2, Op.MOVC: 3}  # the record field (x or y) with the target's index


class _Recorder:
    def __init__(self, model, start_joints, start_gripper, time_limit_s):
        self.model = model
        self.kin = Kinematics(model)
        self.clock = _LimitedClock(time_limit_s)
        start_joints = model.home_deg if start_joints is None else start_joints
        start_gripper = model.home_gripper_deg if start_gripper is None else start_gripper
        self.driver = RecordingDriver(self.clock, start_joints, start_gripper)
        self.gate = MotionGate(self.kin, self.driver, self.clock, start_joints, start_gripper)
        self.events: list[Event] = []
        self.program = None

    def event(self, kind: str, text: str = "", line: int | None = None, target: str = "") -> None:
        self.events.append(Event(self.clock.now(), kind, line, text, target))

    def on_interpreter_event(self, event: dict) -> None:
        """The interpreter's on_event, after each motion instruction: {"op", "line", "pc", ...}."""
        self.event("motion", str(event.get("op", "")), event.get("line"), self._target_name(event.get("pc")))

    def _target_name(self, pc) -> str:
        """The name of the target a MOVJ/MOVL (x) or MOVC (end point, y) went to, from the debug section."""
        program = self.program
        debug = getattr(program, "debug", None)
        if debug is None or pc is None or not (0 <= pc < len(program.code)):
            return ""
        record = program.code[pc]
        field = _TARGET_FIELD.get(record[0])
        names = debug.const_names
        return names[record[field]] if field is not None and record[field] < len(names) else ""

    def _left_out(self) -> str:
        """What a time limit leaves out: everything after the last motion instruction shown."""
        last = next((e for e in reversed(self.events) if e.kind == "motion"), None)
        if last is None:
            return "no motion instruction ends by then, the whole program is left out"
        where = f"line {last.line}" if last.line is not None else "the motion instruction"
        name = f" (target {last.target})" if last.target else ""
        shown = sum(1 for e in self.events if e.kind == "motion")
        return f"{shown} motion instructions shown; everything after {where}{name} is left out"

    def run(self, drive: Callable[[MotionGate], None]) -> Trajectory:
        outcome = "finished"
        try:
            drive(self.gate)
        except _TimeLimit:
            outcome = f"cut after {self.clock.limit:g} s of robot time: {self._left_out()}"
        except (MotionRefused, Stopped, RobotFault, UserError) as exc:  # these name the source line
            outcome = str(exc) or type(exc).__name__
        if outcome == "finished":
            self.event("end")
        else:
            self.event("stopped", outcome, _line_in(outcome))
        end = min(self.clock.now(), self.clock.limit)
        return Trajectory(self.driver.start_joints, self.driver.start_gripper, tuple(self.driver.segments),
                          tuple(self.events), end, outcome)


def _line_in(message: str) -> int | None:
    """The source line a runtime error names (`file:LINE: ...` or `line LINE:`), if any."""
    m = re.search(r":(\d+):", message) or re.search(r"\bline (\d+)", message)
    return int(m.group(1)) if m else None


class _LimitedClock(VirtualClock):
    """A virtual clock that ends the simulation once robot time passes the limit."""

    def __init__(self, limit: float | None):
        super().__init__()
        self.limit = float("inf") if limit is None else float(limit)

    def sleep(self, seconds: float) -> bool:
        if self.now() >= self.limit:
            raise _TimeLimit()
        return super().sleep(seconds)
