"""The pendant's session: what the arm is doing (idle, jogging, tracking, running, fault) and why.

One motion job runs at a time, on its own thread, and every job commands the arm through the motion gate:
- manual jobs (jog, slider or numeric moves, teach playback) run with the gate in manual mode (tool speed
  and per-joint speed capped), step by step, one control period at a time, so a new slider value or a
  released jog button takes effect within one period;
- automatic jobs (a loaded program, tracking an object) run at their own speeds, with manual input refused.
Jogging is hold-to-run: the page repeats the jog while the button is held, and a release stops the arm.
While jogging, moving manually or tracking, the page that started the motion must send heartbeats: a
watchdog holds the pose when none has arrived for `watchdog_s`, and the state says so. Stop always works:
it never waits for the job, it interrupts the gate, which commands the pose reached at once.
"""
from __future__ import annotations

import itertools
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np

from ..errors import UserError
from ..motion import planner
from ..robot import FIRST_INPUT, LAST_INPUT, MotionRefused, RobotFault, Speed, Stopped
from . import view3d
from .arm import PendantArm
from .targets import TeachStore, TargetError, check_name, to_rasm

IDLE, JOGGING, TRACKING, RUNNING, FAULT = "idle", "jogging", "tracking", "running", "fault"
STOPPING = "stopping"  # shown while a stopped job comes to rest (the job's own state until it has)
MANUAL, AUTOMATIC = "manual", "automatic"
GRIPPER_AXIS = 5
LIMIT_MARGIN_DEG = 0.5  # jogging stops this short of a joint limit
FAST_ACCEL = 1e5  # steps are short constant-speed moves, as the board drives them
COLOURS = ("red", "green", "blue")
OPERATOR_WAIT = "waiting for the operator (WAIT 0): press Continue"


class Busy(RuntimeError):
    """The request conflicts with what the arm is doing (say, a slider move while a program runs)."""


@dataclass
class _Jog:
    axis: int
    direction: int
    speed: float  # deg/s


class Session:
    """The arm as the pendant sees it. Thread-safe; the web layer calls it from its event loop."""

    def __init__(self, arm: PendantArm, store: TeachStore, programs_dir: str | Path, *, period_s: float = 0.1,
                 watchdog_s: float = 0.3, vision: Any = None, camera: Any = None, engine: str = "auto"):
        from ..engines import interpreter_class
        self.interpreter_class = interpreter_class(engine)  # runtime.engines: native where built
        self.arm = arm
        self.gate = arm.gate
        self.kin = arm.kin
        self.model = arm.model
        self.store = store
        self.programs_dir = Path(programs_dir)
        self.period_s = period_s
        self.watchdog_s = watchdog_s
        self.vision = vision  # a runtime.robot.VisionPort, or None without a camera
        self.camera = camera
        self.state = IDLE
        self.mode = MANUAL
        self.reason = "ready"
        self.last_stop: dict | None = None
        self.program: Any = None
        self.program_name: str | None = None
        self.program_runs = 0
        self.looping = False
        self.track_colour: str | None = None
        self.track_result: Any = None
        self._lock = threading.RLock()
        self._snapshots = itertools.count(1)  # numbers the snapshots in the order they are taken
        self._job: threading.Thread | None = None
        self._owner: str | None = None
        self._needs_heartbeat = False
        self._alive_t = 0.0
        self._halt_reason: str | None = None
        self._jog: _Jog | None = None
        self._goal: tuple[np.ndarray, float] | None = None
        self._interpreter: Any = None
        self._continue = threading.Event()  # the operator pressed Continue at a WAIT <= 0 (RoboDK's Pause(-1))
        self.paused = False
        self.popup: dict | None = None  # the last operator message from another program (RoboDK's POPUP)
        self._owner_name = "the pendant"  # who must send heartbeats, as the messages name it
        self.program_path: dict | None = None  # the loaded program's planned tool path, for the 3-D view
        self._path_id = 0
        self._closed = threading.Event()
        self.gate.manual = True
        self._watchdog = threading.Thread(target=self._watch, name="pendant-watchdog", daemon=True)
        self._watchdog.start()

    # ------------------------------------------------------------------ state
    def snapshot(self) -> dict:
        """Everything the page shows, as plain JSON values."""
        joints = self.gate.joints()
        pose = self.kin.fk(joints)
        euler = self.kin.euler_deg(pose[:3, :3])[0]
        with self._lock:
            stopping = self._halt_reason is not None and self._busy()
            waiting = self._waiting() if self.state == RUNNING and not stopping else None
            snap = {
                "seq": next(self._snapshots),  # the page shows no snapshot older than one it has shown
                "state": STOPPING if stopping else self.state, "mode": self.mode,
                "reason": (f"stopping: {self._halt_reason}" if stopping
                           else waiting["text"] if waiting else self.reason),
                "manual_input": self.state in (IDLE, JOGGING) or (self.state == RUNNING and self.mode == MANUAL),
                "joints": [round(float(v), 3) for v in joints],
                "gripper": round(float(self.gate.gripper()), 3),
                "tool_mm": [round(float(v), 2) for v in pose[:3, 3]],
                "euler_deg": [round(float(v), 2) for v in euler],
                "program": self.program_name, "program_runs": self.program_runs, "looping": self.looping,
                "track_colour": self.track_colour,
                "paused": self.paused,
                "popup": self.popup,
                "program_path_id": self.program_path["id"] if self.program_path else 0,
                "waiting": waiting,
                "inputs": self.arm.io.inputs(),
                "last_stop": self.last_stop,
                "servo_commands": self.arm.driver.moves,
                "last_servo_command_t": self.arm.driver.last_move_t,
                "t": time.monotonic(),
            }
        board = self.arm.board_joints()
        if board is not None:
            snap["board_joints"] = [round(v, 3) for v in board]
        result = self.track_result
        if result is not None:
            snap["track"] = {"found": bool(result.found), "x": float(result.x), "y": float(result.y),
                             "centred": bool(result.centred)}
        return snap

    def _waiting(self) -> dict | None:
        """What a running program waits for: an input (IO WAIT) or the operator (WAIT 0), or None."""
        awaited = self.arm.io.awaited
        if awaited is not None:
            return {"input": awaited.number - FIRST_INPUT, "name": awaited.name, "value": awaited.value,
                    "timeout_ms": None if awaited.timeout_ms < 0 else awaited.timeout_ms, "text": awaited.text()}
        if self.paused:
            return {"operator": True, "text": OPERATOR_WAIT}
        return None

    def set_input(self, index: int, value: int) -> None:
        """The pendant's IN0..IN7 toggles: set input `index` (0..7) to 0 or 1, whatever the arm is doing
        (a program waiting for it goes on)."""
        if index not in range(LAST_INPUT - FIRST_INPUT + 1):
            raise ValueError(f"inputs are IN0..IN{LAST_INPUT - FIRST_INPUT} (0..{LAST_INPUT - FIRST_INPUT}), "
                             f"not {index}")
        if value not in (0, 1):
            raise ValueError(f"an input is 0 or 1, not {value}")
        self.arm.io.set_input(FIRST_INPUT + index, value)

    def limits(self) -> dict:
        g = self.model.gripper
        return {"joints": [{"name": j.name, "lower": j.lower_deg, "upper": j.upper_deg,
                            "max_speed": j.max_speed_deg_s} for j in self.model.joints],
                "gripper": {"lower": g.min_deg, "upper": g.max_deg, "open": g.open_deg, "closed": g.closed_deg},
                "manual_tool_speed_mm_s": self.model.manual_tool_speed_mm_s,
                "watchdog_ms": round(self.watchdog_s * 1000), "period_ms": round(self.period_s * 1000),
                "colours": list(COLOURS), "camera": self.camera is not None}

    # ------------------------------------------------------------------ heartbeats and the watchdog
    def heartbeat(self, client: str) -> None:
        with self._lock:
            if client == self._owner:
                self._alive_t = time.monotonic()

    def disconnected(self, client: str, reason: str | None = None) -> None:
        """The page that owns the motion went away: hold at once rather than wait for the watchdog."""
        with self._lock:
            if client == self._owner and self._needs_heartbeat and self._busy():
                self._halt(reason or f"{self._owner_name} disconnected: holding the pose")

    def _watch(self) -> None:
        tick = min(0.02, self.period_s / 5)
        while not self._closed.wait(tick):
            with self._lock:
                if self._needs_heartbeat and self._busy() and self._halt_reason is None:
                    silent = time.monotonic() - self._alive_t
                    if silent > self.watchdog_s:
                        self._halt(f"no heartbeat from {self._owner_name} for {silent * 1000:.0f} ms "
                                   f"(limit {self.watchdog_s * 1000:.0f} ms): holding the pose")

    # ------------------------------------------------------------------ stop
    def stop(self, reason: str = "Stop pressed") -> None:
        """Stop whatever moves, now. Never blocks on the moving job."""
        with self._lock:
            self._halt(reason)

    def wait_stopped(self, timeout: float) -> bool:
        """Wait up to `timeout` for the moving job to come to rest after a stop; True once it has."""
        job = self._job
        if job is not None:
            job.join(timeout)
        return not self._busy()

    def _halt(self, reason: str) -> None:
        # called with the lock held
        self._jog = None
        self._goal = None
        if self._halt_reason is None:
            self._halt_reason = reason
        self.last_stop = {"reason": reason, "t": time.monotonic(), "state": self.state}
        interpreter = self._interpreter
        if interpreter is not None:
            interpreter.request_stop()
        stop_tracking = getattr(self.vision, "stop", None)
        if stop_tracking is not None:
            stop_tracking()
        self.gate.stop()
        if not self._busy():
            self.reason = reason

    def reset_fault(self) -> None:
        with self._lock:
            if self._busy():
                raise Busy("the arm is still stopping")
            clear = getattr(self.arm.driver, "clear_fault", None)
            if clear:
                clear()
            self.state, self.reason = IDLE, "fault cleared"

    def close(self) -> None:
        self.stop("pendant shutting down")
        job = self._job
        if job is not None:
            job.join(2.0)
        self._closed.set()

    # ------------------------------------------------------------------ manual motion
    def jog(self, client: str, axis: int, direction: int, speed_fraction: float = 0.3) -> None:
        """Start or keep up a hold-to-run jog of one joint (0..4) or the gripper (5)."""
        if axis not in range(GRIPPER_AXIS + 1) or direction not in (-1, 1):
            raise ValueError("jog takes an axis 0..5 and a direction of -1 or 1")
        if not 0.0 < speed_fraction <= 1.0:
            raise ValueError("jog speed is a fraction of the joint's maximum, 0..1")
        if axis == GRIPPER_AXIS:
            speed = planner.GRIPPER_SPEED_DEG_S * speed_fraction
        else:
            speed = self.model.joints[axis].max_speed_deg_s * speed_fraction
        jog = _Jog(axis, direction, speed)
        with self._lock:
            if self._jog is not None and self._owner == client and self._halt_reason is None:
                self._jog = jog  # still held (or another button while held): keep going
                self._alive_t = time.monotonic()
                return
            self._start_manual(client, JOGGING, jog=jog)

    def release(self, client: str) -> None:
        """The jog button was let go: stop now."""
        with self._lock:
            if self._jog is not None and client == self._owner:
                self._halt("jog released")

    def move_to(self, client: str, joints: Sequence[float] | None = None, gripper: float | None = None) -> None:
        """A slider or numeric entry: move there at the reduced speed (a new value replaces the goal)."""
        with self._lock:
            base_joints, base_gripper = (self._goal if self._goal is not None
                                         else (self.gate.joints(), self.gate.gripper()))
            q = np.array(base_joints if joints is None else joints, dtype=np.float64)
            g = float(base_gripper if gripper is None else gripper)
            self._check_goal(q, g)
            if self._goal is not None and self._owner == client and self._halt_reason is None:
                self._goal = (q, g)
                self._alive_t = time.monotonic()
                return
            self._start_manual(client, JOGGING, goal=(q, g))

    def move_axis(self, client: str, axis: int, value: float) -> None:
        """One slider: move joint `axis` (0..4) or the gripper (5) to `value`, the others staying put."""
        if axis not in range(GRIPPER_AXIS + 1):
            raise ValueError("axis is 0..4 for the joints, 5 for the gripper")
        with self._lock:
            if self._goal is not None and self._owner == client and self._halt_reason is None:
                q, g = self._goal[0].copy(), self._goal[1]
            else:
                q, g = self.gate.joints(), self.gate.gripper()
            if axis == GRIPPER_AXIS:
                g = float(value)
            else:
                q[axis] = float(value)
            self.move_to(client, q, g)

    def play_targets(self, client: str) -> None:
        """Teach playback: visit every recorded target in order, at the reduced speed."""
        targets = self.store.list()
        if not targets:
            raise TargetError("no targets recorded")
        for t in targets:
            self._check_goal(np.array(t.joints), t.gripper)

        def body():
            for t in targets:
                with self._lock:
                    self.reason = f"playing back: {t.name}"
                self._manual_goto(np.array(t.joints), t.gripper)

        self._start(RUNNING, MANUAL, body, owner=client, heartbeat=True)

    def _check_goal(self, q: np.ndarray, g: float) -> None:
        if q.shape != (self.model.dof,) or not np.all(np.isfinite(q)) or not np.isfinite(g):
            raise ValueError(f"expected {self.model.dof} joint angles and a gripper angle")
        problems = self.model.limit_violations(q)
        gr = self.model.gripper
        if not gr.min_deg <= g <= gr.max_deg:
            problems.append(f"gripper {g:g} deg outside {gr.min_deg:g}..{gr.max_deg:g}")
        if problems:
            raise MotionRefused("; ".join(problems))

    def _start_manual(self, client: str, state: str, jog: _Jog | None = None,
                      goal: tuple[np.ndarray, float] | None = None) -> None:
        def setup():
            self._jog, self._goal = jog, goal
        self._start(state, MANUAL, self._manual_loop, owner=client, heartbeat=True, setup=setup)

    def _manual_loop(self) -> None:
        while True:
            with self._lock:
                jog, goal = self._jog, self._goal
            if self._halt_reason is not None:
                raise Stopped(self._halt_reason)
            if jog is None and goal is None:
                return
            joints, gripper = self.gate.joints(), self.gate.gripper()
            if jog is not None:
                moved = self._jog_step(jog, joints, gripper)
                if not moved and not self.gate.clock.sleep(self.period_s):  # at the limit: wait for release
                    raise Stopped(self._halt_reason or "stopped")
            else:
                q, g = goal
                if not self._step_toward(q, g, joints, gripper, self.model.joints[0].max_speed_deg_s):
                    with self._lock:
                        if self._goal is goal:
                            self._goal = None

    def _manual_goto(self, q: np.ndarray, g: float) -> None:
        while self._step_toward(q, g, self.gate.joints(), self.gate.gripper(),
                                max(j.max_speed_deg_s for j in self.model.joints)):
            if self._halt_reason is not None:
                raise Stopped(self._halt_reason)

    def _jog_step(self, jog: _Jog, joints: np.ndarray, gripper: float) -> bool:
        if jog.axis == GRIPPER_AXIS:
            gr = self.model.gripper
            end = gr.max_deg if jog.direction > 0 else gr.min_deg
            return self._step_toward(joints, end, joints, gripper, jog.speed)
        j = self.model.joints[jog.axis]
        target = joints.copy()
        target[jog.axis] = (j.upper_deg - LIMIT_MARGIN_DEG) if jog.direction > 0 else (j.lower_deg + LIMIT_MARGIN_DEG)
        if jog.direction * (target[jog.axis] - joints[jog.axis]) <= 0:
            return False
        return self._step_toward(target, gripper, joints, gripper, jog.speed)

    def _step_toward(self, q: np.ndarray, g: float, joints: np.ndarray, gripper: float, speed: float) -> bool:
        """One control period's worth of motion toward (q, g) through the gate; False when already there."""
        if np.max(np.abs(q - joints)) > 1e-3:
            spd = Speed(joint_deg_s=speed, joint_accel_deg_s2=FAST_ACCEL)
            whole = planner.joint_move_time(self.kin, joints, q, spd, self.model.manual_tool_speed_mm_s)
            step = q if whole <= 1.5 * self.period_s else joints + (q - joints) * (self.period_s / whole)
            self.gate.move_joints(step, spd)  # the gate applies the manual caps again, whatever we ask
            return True
        if abs(g - gripper) > 1e-3:
            reach = planner.GRIPPER_SPEED_DEG_S * self.period_s
            self.gate.grip(g if abs(g - gripper) <= 1.5 * reach else gripper + np.sign(g - gripper) * reach)
            return True
        return False

    # ------------------------------------------------------------------ teach targets and programs
    def record(self, name: str | None = None):
        with self._lock:
            if self.state not in (IDLE,):
                raise Busy(f"the arm is {self.state}: record a target when it stands still")
        return self.store.record(self.gate.joints(), self.gate.gripper(), name)

    def save_program(self, name: str) -> dict:
        """Write the targets as <name>.rasm, assemble it to <name>.rbin, and load it."""
        check_name(name, what="program name")
        self.refuse_while_running("stop it before saving the targets as a program")
        source = to_rasm(self.store.list(), name, self.model)
        rasm_path, rbin_path = self.programs_dir / f"{name}.rasm", self.programs_dir / f"{name}.rbin"
        data = assemble_source(source, str(rasm_path), self.model)
        from ..cliutil import write_outputs
        with self._lock:  # a program started meanwhile must not see its files replaced
            self.refuse_while_running("stop it before saving the targets as a program")
            try:
                self.programs_dir.mkdir(parents=True, exist_ok=True)
            except OSError as exc:
                raise UserError(f"cannot create {self.programs_dir}: {exc.strerror or exc}") from None
            write_outputs([(rasm_path, source), (rbin_path, data)])
            info = self.load_program(data, f"{name}.rbin")
        return {"rasm": str(rasm_path), "rbin": str(rbin_path), "bytes": len(data), "source": source, **info}

    def load_program(self, data: bytes, name: str) -> dict:
        """Read and verify a compiled program (not run until confirmed)."""
        from ..rasm.binary import load_program
        program = load_program(bytes(data), self.model)
        with self._lock:
            self.refuse_while_running("stop it before loading another")
            self.program, self.program_name, self.program_runs = program, name, 0
            self.reason = f"loaded {name}: confirm to run"
        self._plan_path(program, name)
        code = getattr(program, "code", None)
        return {"name": name, "instructions": len(code) if code is not None else None}

    def refuse_while_running(self, what_to_do: str) -> None:
        with self._lock:
            if self.state == RUNNING and self.mode == AUTOMATIC:
                raise Busy(f"a program is running: {what_to_do}")

    def run_program(self, client: str, loop: bool = False) -> None:
        program = self.program
        if program is None:
            raise Busy("load a program first")
        Interpreter = self.interpreter_class

        def body():
            while True:
                interpreter = Interpreter(program, self.gate, io=self.arm.io, vision=self.vision,
                                          on_event=None, operator_continue=self._wait_for_continue)
                with self._lock:
                    self._interpreter = interpreter
                    if self._halt_reason is not None:
                        raise Stopped(self._halt_reason)
                result = interpreter.run()
                with self._lock:
                    if self._halt_reason is not None or result.stopped:
                        raise Stopped(self._halt_reason or "stopped")
                    self.program_runs += 1
                    self.reason = f"{self.program_name}: run {self.program_runs} done"
                if not loop:
                    return

        def setup():
            self.looping = loop
        self._start(RUNNING, AUTOMATIC, body, owner=client, heartbeat=False, setup=setup)
        self._plan_path(program, self.program_name)  # from where it starts, which may not be where it was loaded

    def _plan_path(self, program: Any, name: str | None) -> None:
        """Work out the program's planned tool path for the 3-D view on a thread of its own (a few ms of
        simulation): loading or starting a program never waits for it."""
        joints, gripper = self.gate.joints(), self.gate.gripper()

        def work():
            try:
                path = view3d.program_tool_path(program, self.model, self.kin, joints, gripper)
            except Exception as exc:  # the view goes without it; running the program says what is wrong
                path = {"points_mm": [], "outcome": f"no path: {exc}"}
            with self._lock:
                if self.program is program:
                    self._path_id += 1
                    self.program_path = {"id": self._path_id, "program": name, **path}
        threading.Thread(target=work, name="pendant-path", daemon=True).start()

    def drive_remotely(self, client: str, body: Callable[[], None], reason: str,
                       who: str = "RoboDK's driver") -> None:
        """An automatic job another program drives command by command (RoboDK's driver, runtime.pendant.remote):
        its heartbeats keep it going, and Stop or the watchdog ends it like any other job."""
        def setup():
            self.reason, self._owner_name = reason, who
        if self._halt_reason is not None:  # a job is stopping (RoboDK reconnecting): let it end, unlocked,
            self.wait_stopped(1.0)         # since its last step takes the lock _start holds while it waits
        self._start(RUNNING, AUTOMATIC, body, owner=client, heartbeat=True, setup=setup)

    def halting(self) -> str | None:
        """Why the current job is being stopped (Stop, the watchdog), or None."""
        return self._halt_reason

    def resume_motion(self) -> bool:
        """Accept motion again after a remote driver's own stop, unless the session is stopping the job."""
        with self._lock:
            if self._halt_reason is not None:
                return False
            self.gate.resume()
            return True

    def watch_interpreter(self, interpreter: Any) -> None:
        """A program the current job runs (RoboDK's RUNPROG): Stop ends it as it ends the pendant's own."""
        with self._lock:
            self._interpreter = interpreter
            if interpreter is not None and self._halt_reason is not None:
                interpreter.request_stop()

    def show_popup(self, text: str, source: str) -> None:
        """An operator message for the page (RoboDK's POPUP)."""
        self.popup = {"text": text[:500], "from": source, "t": time.monotonic()}

    def wait_for_continue(self, cancelled: Callable[[], bool] | None = None) -> None:
        """As a program's WAIT <= 0, for a remote driver: `cancelled` (its own STOP) ends the wait too."""
        self._wait_for_continue(cancelled)

    def _wait_for_continue(self, cancelled: Callable[[], bool] | None = None) -> None:
        """A program's WAIT <= 0: hold still until the operator presses Continue (or Stop)."""
        with self._lock:
            self._continue.clear()
            self.paused, before = True, self.reason
            self.reason = OPERATOR_WAIT
        try:
            while not self._continue.wait(0.02):
                if self._halt_reason is not None:
                    raise Stopped(self._halt_reason)
                if cancelled is not None and cancelled():
                    raise Stopped("stop requested")
        finally:
            with self._lock:
                self.paused = False
                if self.reason == OPERATOR_WAIT:
                    self.reason = before

    def continue_program(self) -> None:
        """The operator's Continue for a paused program."""
        with self._lock:
            if not self.paused:
                raise Busy("no program is waiting for the operator")
            self._continue.set()

    # ------------------------------------------------------------------ tracking
    def track(self, client: str, colour: str) -> None:
        """Follow an object of one colour with the camera (automatic mode) until stopped."""
        if colour not in COLOURS:
            raise ValueError(f"track colour is one of {', '.join(COLOURS)}, not {colour!r}")
        vision = self.vision
        if vision is None:
            raise Busy("no camera: tracking needs the vision module and a camera")

        def body():
            while self._halt_reason is None:
                self.track_result = vision.follow(colour, self.period_s * 1000.0 * 2, False)
                if not self.track_result.found and not self.gate.clock.sleep(self.period_s):
                    break
            raise Stopped(self._halt_reason or "stopped")

        def setup():
            self.track_colour, self.track_result = colour, None
        self._start(TRACKING, AUTOMATIC, body, owner=client, heartbeat=True, setup=setup)

    # ------------------------------------------------------------------ jobs
    def _busy(self) -> bool:
        return self._job is not None and self._job.is_alive()

    def _start(self, state: str, mode: str, body: Callable[[], None], owner: str | None, heartbeat: bool,
               setup: Callable[[], None] | None = None) -> None:
        with self._lock:
            if self.state == FAULT:
                raise Busy(f"fault: {self.reason} (reset the fault first)")
            job = self._job
            if job is not None and job.is_alive():
                if self._halt_reason is None:
                    raise Busy(f"the arm is {self.state} ({self.mode}): stop it first")
                job.join(1.0)  # a stop is under way: it ends within a control period
                if job.is_alive():
                    raise Busy("the arm is still stopping")
            self.gate.resume()
            self.gate.manual = mode == MANUAL
            self.state, self.mode, self.reason = state, mode, state
            self._owner, self._needs_heartbeat = owner, heartbeat
            self._owner_name = "the pendant"
            self._alive_t = time.monotonic()
            self._halt_reason = None
            self._interpreter = None
            if setup:
                setup()
            self._job = threading.Thread(target=self._run_job, args=(body,), name=f"pendant-{state}", daemon=True)
            self._job.start()

    def _run_job(self, body: Callable[[], None]) -> None:
        state, reason = IDLE, "done"
        try:
            body()
        except Stopped as exc:
            reason = self._halt_reason or str(exc)
        except MotionRefused as exc:
            reason = f"refused: {exc}"
        except RobotFault as exc:
            state, reason = FAULT, str(exc)
        except (UserError, ValueError, TargetError) as exc:
            reason = str(exc)
        except Exception as exc:  # a bug: hold the arm and say what happened
            self.gate.stop()
            state, reason = FAULT, f"internal error: {type(exc).__name__}: {exc}"
        with self._lock:
            if self._halt_reason is not None and state != FAULT:
                reason = self._halt_reason
            self.state, self.reason = state, reason
            self.mode = MANUAL
            self.gate.manual = True
            self._jog = self._goal = None
            self._needs_heartbeat = False
            self._interpreter = None
            self.track_colour = None
            self.looping = False


def assemble_source(source: str, filename: str, model) -> bytes:
    """RASM text to a binary with the project's assembler (AssemblyError names the file and line)."""
    from ..rasm.assembler import assemble
    return assemble(source, model, filename=filename).to_bytes()
