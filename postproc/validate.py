"""Check every target and every path of a Program against the arm, vectorised over the whole program.

Targets: joint limits, reachability (IK for poses), an orientation the 5-axis arm can hold, and for
RoboDK targets that carry both a pose and joints, that frame * pose * inv(tool) (where the arm's tool
point must be) agrees with FK of the joints: if not, RoboDK's robot model differs from ours.

Paths, as the robot's planner will drive them (runtime.motion.planner):
- MoveJ: every joint moves linearly from start to end; the arm's points are checked along the way.
- MoveL: the tool point moves on the straight line exactly; pitch and roll are interpolated linearly
  from their start values to their end values; the yaw follows the base (a 5-axis arm has no choice).
  IK is solved on the IK branch of the start joints (base front/flipped, elbow sign) at every sample.
- MoveC: the same on the circle through start, via and end (pitch and roll go from start to end).
Samples are `step_mm` apart along the path and `step_deg` apart in pitch/roll, whichever is denser.
Each sample is checked for reach, joint limits, a jump between IK branches, the base-axis singularity,
the table plane (z < 0 for any of the arm's points) and the keep-out cylinder around the base.
"""
from __future__ import annotations

import math
import os
from collections import defaultdict, deque
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from runtime.errors import EXIT_USAGE, UserError
from runtime.kinematics import Kinematics, _radians
from runtime.motion.planner import MAX_PATH_SAMPLES, MAX_STEP_DEG
from runtime.motion.speeds import joint_speed_warning
from runtime.rasm import extensions
from runtime.rasm.isa import INPUT_SIGNALS, SIGNAL_NAMES

from . import poses
from .program import (ERROR, NOTE, WARNING, Call, Diagnostic, Grip, Message, Move, Pause, Program, RawCode,
                      SetOutput, SetSpeed, SetZone, Target, Unsupported, WaitInput, quoted)

POINT_NAMES = ("shoulder", "elbow", "wrist", "tool point", "tool point")  # J5's origin is the tool point
CHUNK_SAMPLES = 32_768  # path samples solved at once: bounds memory, and keeps the arrays in the cache
# threads sampling and solving path chunks ahead of the reports (numpy lets them run at once)
PATH_THREADS = min(4, os.cpu_count() or 1)
CHUNK_TARGETS = 32_768  # targets checked at once (their FK and poses are 4x4 matrices each)
# WAIT's operand is a float64, but the arm's clock sleeps at most threading.TIMEOUT_MAX seconds and a
# pause of weeks is a slip (pause_ms=1e300): allow what a signed 32-bit millisecond count holds
MAX_WAIT_MS = 2**31 - 1
MAX_MOVE_SAMPLES = MAX_PATH_SAMPLES  # the planner refuses a move of more samples
MAX_TOTAL_SAMPLES = 100_000_000  # a few minutes of checking; 100 000 moves at the default steps take 3 million


@dataclass(frozen=True)
class Options:
    step_mm: float = 1.0
    step_deg: float = 1.0
    position_tol_mm: float = 0.5  # pose vs FK(joints) agreement
    orientation_tol_deg: float = 0.5  # pose vs FK(joints), and the orientation the arm can hold
    jump_deg: float = MAX_STEP_DEG  # a joint turning more than this between samples: a branch jump
    singular_mm: float = 2.0  # tool point this close to the base axis: the base angle is undefined
    elbow_singular_deg: float = 0.5  # |J3| below this: the arm is stretched
    tcp_line_tol_mm: float = 1.0  # how far a tool's TCP may leave the straight line of a MoveL


@dataclass
class Validation:
    """What validation found: diagnostics per instruction and the joints chosen for every target."""

    diagnostics: dict = field(default_factory=lambda: defaultdict(list))  # id(instruction) -> [Diagnostic]
    joints: dict = field(default_factory=dict)  # id(Target) -> np.ndarray (5,)
    signals: dict = field(default_factory=dict)  # id(instruction) -> (signal number, value)
    samples: int = 0  # path samples solved

    def add(self, ins, severity: str, message: str, at_mm: float | None = None) -> None:
        self.diagnostics[id(ins)].append(Diagnostic(ins.line, severity, message, at_mm))

    def of(self, ins) -> list[Diagnostic]:
        return self.diagnostics.get(id(ins), [])

    def status(self, ins) -> str:
        sev = {d.severity for d in self.of(ins)}
        return ERROR if ERROR in sev else WARNING if WARNING in sev else "ok"

    def count(self, severity: str) -> int:
        return sum(1 for ds in self.diagnostics.values() for d in ds if d.severity == severity)


Progress = Callable[[str, int, int], None]


def validate(program: Program, kin: Kinematics, options: Options = Options(),
             progress: Progress | None = None) -> Validation:
    v = Validation()
    _check_instructions(program, kin, v)
    _check_targets(program, kin, options, v)
    segments = _walk(program, kin, options, v)
    _check_paths(kin, options, v, segments, progress, program.file)
    return v


# ---------------------------------------------------------------- instructions other than moves
LEVELS = {"true": 1, "on": 1, "high": 1, "false": 0, "off": 0, "low": 0}
OUTPUT_NAMES = {"gripper": 0, "led": 1, "buzzer": 2}


def _number_value(value):
    if isinstance(value, str):
        text = value.strip().lower()
        if text in LEVELS:
            return LEVELS[text]
        try:
            return int(text, 16) if text.startswith("0x") else float(text)
        except ValueError:
            return None
    return value


def output_signal(signal) -> int | None:
    if isinstance(signal, str):
        text = signal.strip()
        if text.lower() in OUTPUT_NAMES:
            return OUTPUT_NAMES[text.lower()]
        try:
            signal = int(text)
        except ValueError:
            return None
    return signal if signal in (0, 1, 2) else None


def input_signal(signal) -> int | None:
    if isinstance(signal, str):
        text = signal.strip().upper()
        if text in SIGNAL_NAMES and SIGNAL_NAMES[text] in INPUT_SIGNALS:
            return SIGNAL_NAMES[text]
        try:
            signal = int(text)
        except ValueError:
            return None
    if signal in INPUT_SIGNALS:
        return signal
    if isinstance(signal, int) and 0 <= signal < len(INPUT_SIGNALS):
        return INPUT_SIGNALS[signal]  # RoboDK DI n -> the kit's input INn
    return None


def _check_instructions(program: Program, kin: Kinematics, v: Validation) -> None:
    for sub, ins in program.instructions():
        if type(ins) is Move:  # nearly all of a long program: checked below
            continue
        if isinstance(ins, Unsupported):
            v.add(ins, ins.severity, ins.reason)
        elif isinstance(ins, SetSpeed):
            if not 1e-4 <= ins.value <= 3.4e38:  # RASM writes 4 decimals and stores float32
                v.add(ins, ERROR, f"speed {ins.value:g} cannot be written in RASM (0.0001 up to 3.4e38)")
            elif ins.quantity == "joint" and (slow := joint_speed_warning(kin.model, ins.value)):
                v.add(ins, WARNING, slow)
        elif isinstance(ins, SetZone):
            if ins.mm > 0:
                v.add(ins, WARNING, f"blending ({ins.mm:g} mm) is not supported: the arm stops at every target")
        elif isinstance(ins, Pause):
            if ins.ms == 0:
                v.add(ins, NOTE, "a pause of 0 ms does nothing and is left out")
            elif ins.ms > MAX_WAIT_MS:
                v.add(ins, ERROR, f"a pause of {ins.ms:.6g} ms is longer than a WAIT may be "
                                  f"({MAX_WAIT_MS} ms, about {MAX_WAIT_MS / 86_400_000:.1f} days)")
        elif isinstance(ins, SetOutput):
            _check_output(ins, v)
        elif isinstance(ins, WaitInput):
            sig = input_signal(ins.signal)
            value = _number_value(ins.value)
            if sig is None:
                v.add(ins, ERROR, f"input {ins.signal!r} is not on this kit (inputs: 8..15, IN0..IN7, "
                                  "or RoboDK DI 0..7)")
            elif not isinstance(value, (int, float)) or value not in (0, 1):
                v.add(ins, ERROR, f"input value {ins.value!r} must be 0 or 1")
            else:
                v.signals[id(ins)] = (sig, int(value))
        elif isinstance(ins, Call):
            if program.subprogram(ins.name) is None:
                v.add(ins, ERROR, f"calls program {ins.name}, which is not in this file")
            if ins.args:
                v.add(ins, WARNING, f"arguments ({ins.args}) are dropped: RASM calls take none")
        elif isinstance(ins, RawCode):
            if extensions.instruction_text(ins.code) is None:
                v.add(ins, WARNING, "robot code is not converted; written as a comment")
        elif isinstance(ins, Message):
            v.add(ins, WARNING, "RASM has no operator message; written as a comment")
        elif isinstance(ins, Grip):
            g = kin.model.gripper
            if ins.angle_deg is not None and not (g.min_deg <= ins.angle_deg <= g.max_deg):
                v.add(ins, ERROR, f"gripper angle {ins.angle_deg:g} deg outside {g.min_deg:g}..{g.max_deg:g}")


def _check_output(ins: SetOutput, v: Validation) -> None:
    if ins.analog:
        v.add(ins, WARNING, "the kit has no analog outputs; ignored")
        return
    sig = output_signal(ins.signal)
    value = _number_value(ins.value)
    if sig is None:
        v.add(ins, ERROR, f"digital output {ins.signal!r} is not on this kit "
                          "(0 or 'gripper', 1 or 'led', 2 or 'buzzer')")
        return
    if not (isinstance(value, int) or isinstance(value, float) and value.is_integer()):  # 10**400: no float
        v.add(ins, ERROR, f"output value {str(ins.value)[:40]!r} is not a whole number")
        return
    value = int(value)
    if sig == 0 and value not in (0, 1):
        v.add(ins, ERROR, f"gripper output takes 1 (close) or 0 (open), not {value}")
    elif sig == 1 and not (0 <= value <= 0xFFFFFF):
        v.add(ins, ERROR, f"LED output takes 0, 1 or a colour 0xRRGGBB, not {value}")
    elif sig == 2 and not (0 <= value <= 50):  # the board's limit (runtime.motor.registers)
        v.add(ins, ERROR, f"buzzer output takes tenths of a second (0..50), not {value}")
    else:
        v.signals[id(ins)] = (sig, value)


# ---------------------------------------------------------------- targets
def _targets(program: Program):
    for _, ins in program.instructions():
        if isinstance(ins, Move):
            if ins.via is not None:
                yield ins, ins.via, "via point"
            yield ins, ins.target, "target"


def _check_targets(program: Program, kin: Kinematics, options: Options, v: Validation) -> None:
    """Targets with joints, a chunk at a time. Pose-only targets are solved during the walk (nearest joints)."""
    rows = []
    dof = kin.model.dof
    for ins, target, role in _targets(program):
        if target.joints is None:
            continue
        if len(target.joints) != dof:
            v.add(ins, ERROR, f"{_label(target, role)} has {len(target.joints)} joint values; this arm has "
                              f"{dof}")
            continue
        rows.append((ins, target, role))
    for first in range(0, len(rows), CHUNK_TARGETS):
        _check_target_rows(kin, options, v, rows[first:first + CHUNK_TARGETS])


def _check_target_rows(kin: Kinematics, options: Options, v: Validation, rows: list) -> None:
    q = np.array([t.joints for _, t, _ in rows], dtype=np.float64)
    lower, upper = np.array(kin.model.lower_deg), np.array(kin.model.upper_deg)
    outside = (q < lower - 1e-9) | (q > upper + 1e-9)
    fk = kin.fk_batch(q)
    targets = [t for _, t, _ in rows]
    has_pose = np.array([t.pose is not None for t in targets])
    idx = np.flatnonzero(has_pose)
    if idx.size == len(rows):
        expected = _flanges(targets)
    else:
        expected = np.repeat(np.eye(4)[None], len(rows), axis=0)
        if idx.size:
            expected[idx] = _flanges([targets[i] for i in idx])
    dpos = np.linalg.norm(fk[:, :3, 3] - expected[:, :3, 3], axis=1)
    drot = poses.rotation_angle_deg(fk[:, :3, :3], expected[:, :3, :3])
    disagree = has_pose & ((dpos > options.position_tol_mm) | (drot > options.orientation_tol_deg))
    point_problems = _point_problems(kin, q, [t.tool for t in targets])
    v.joints.update(zip(map(id, targets), q))  # q's rows
    # messages only for the rows that have one (a loop over every row would cost more than the checks)
    for i in np.flatnonzero(outside.any(axis=1) | disagree | np.array([p is not None for p in point_problems])):
        ins, target, role = rows[i]
        label = _label(target, role)
        if outside[i].any():
            v.add(ins, ERROR, f"{label} is outside the joint limits: " + "; ".join(kin.model.limit_violations(q[i])))
        elif disagree[i]:
            _explain_disagreement(kin, options, v, ins, target, label, expected[i], dpos[i], drot[i])
        if point_problems[i]:
            v.add(ins, ERROR, f"{label}: {point_problems[i]}")


def _explain_disagreement(kin, options, v, ins, target, label, flange, dpos, drot) -> None:
    """The pose and the joints beside it disagree: unreachable, unholdable orientation, or another model."""
    result = kin.ik_pose(flange)
    if not result.valid:
        v.add(ins, ERROR, f"{label} pose is unreachable: {result.reason}")
    elif result.orientation_error_deg > options.orientation_tol_deg:
        v.add(ins, ERROR, f"{label} pose has an orientation this 5-axis arm cannot hold: "
                          f"{result.orientation_error_deg:.1f} deg from the nearest it can")
    else:
        v.add(ins, ERROR, f"{label}: the joints put the tool point {dpos:.2f} mm and {drot:.2f} deg from the pose "
                          "(RoboDK's robot model differs from this arm's)")
        best = result.nearest(target.joints)
        if best is not None:
            v.joints[id(target)] = np.array(best.joints_deg)


def _flanges(targets: list[Target]) -> np.ndarray:
    """frame * pose * inv(tool) for many targets."""
    first = targets[0].frame
    same = all(t.frame is first for t in targets)
    frames = first if same else np.array([t.frame for t in targets])
    pose = np.array([t.pose for t in targets])
    tools_inv = np.array([poses.invert(t.tool) for t in targets]) if any(
        t.tool is not poses.IDENTITY for t in targets) else None
    out = frames @ pose  # one frame: broadcast, not copied (a stack of copies is many times slower)
    return out if tools_inv is None else out @ tools_inv


def _point_problems(kin: Kinematics, q: np.ndarray, tools: list | None = None) -> list[str | None]:
    """Per joint vector: the first point of the arm (or the TCP) below the table or inside the base."""
    bad = _points_bad(kin, q)
    tcp_z = None
    if tools is not None:
        off = [i for i, t in enumerate(tools) if t is not poses.IDENTITY and np.any(t[:3, 3] != 0)]
        if off:
            fk = kin.fk_batch(q[off])
            tcp = fk @ np.array([tools[i] for i in off])
            tcp_z = dict(zip(off, tcp[:, 2, 3]))
    out: list[str | None] = [None] * len(q)
    table = kin.model.table_z_mm
    for i in sorted(set(np.flatnonzero(bad).tolist()) | set(tcp_z or ())):  # the rows that may have one
        msg = _point_message(kin, q[i]) if bad[i] else None
        if msg is None and tcp_z is not None and i in tcp_z and tcp_z[i] < table - 1e-9:
            msg = f"the TCP is {table - tcp_z[i]:.1f} mm below the table plane"
        out[i] = msg
    return out


def _points_bad(kin: Kinematics, q: np.ndarray) -> np.ndarray:
    """(N,) whether any point of the arm is below the table plane or inside the base keep-out.

    The points are those of kin.frame_points_batch, with the same arithmetic (so the same bits), but
    computed one point at a time on flat arrays, and the distance from the base axis only for the points
    low enough to be inside: path checks call this for millions of samples."""
    m, g = kin.model, kin.geometry
    r = _radians(q[:, :4])  # J5 turns no point
    a2 = r[:, 1]
    a3 = a2 + r[:, 2]
    pitch = a3 + r[:, 3]
    table = m.table_z_mm - 1e-9
    u1 = g.upper_arm_mm * np.sin(a2)  # elbow: distance out from the base axis, height
    w1 = g.shoulder_height_mm + g.upper_arm_mm * np.cos(a2)
    u2 = u1 + g.forearm_mm * np.sin(a3)  # wrist
    w2 = w1 + g.forearm_mm * np.cos(a3)
    u3 = u2 + g.tool_mm * np.cos(pitch)  # J5 and the tool point (the same point)
    w3 = w2 - g.tool_mm * np.sin(pitch)
    bad = (w1 < table) | (w2 < table) | (w3 < table)
    if g.shoulder_height_mm < table:
        bad[:] = True
    for u, w in ((u1, w1), (u2, w2), (u3, w3)):  # the shoulder sits on the base: not a keep-out point
        low = np.flatnonzero(w < m.base_keepout_top_mm)
        if low.size:  # the base angle's cosine and sine only there (elementwise: the same bits)
            base = r[low, 0]
            radius = np.hypot(np.cos(base) * u[low], np.sin(base) * u[low])
            bad[low[radius < m.base_keepout_radius_mm]] = True
    return bad


def _point_message(kin: Kinematics, q) -> str | None:
    pts = kin.frame_points_batch(np.asarray(q, dtype=np.float64).reshape(1, 5))[0]
    m = kin.model
    for name, (x, y, z) in zip(POINT_NAMES, pts):
        if z < m.table_z_mm - 1e-9:
            return f"the {name} is {m.table_z_mm - z:.1f} mm below the table plane"
        if name != "shoulder" and z < m.base_keepout_top_mm and math.hypot(x, y) < m.base_keepout_radius_mm:
            return f"the {name} is inside the base ({math.hypot(x, y):.1f} mm from its axis, z {z:.1f} mm)"
    return None


def _label(target: Target, role: str) -> str:
    return f"{role} {quoted(target.name)}" if target.name else role


# ---------------------------------------------------------------- the walk in execution order
@dataclass
class _Segments:
    kind: list = field(default_factory=list)
    ins: list = field(default_factory=list)
    start: list = field(default_factory=list)
    via: list = field(default_factory=list)
    end: list = field(default_factory=list)


def _walk(program: Program, kin: Kinematics, options: Options, v: Validation) -> _Segments:
    """Follow the program as it runs (calls entered) to know where each move starts."""
    segments = _Segments()
    main = program.main_program
    if main is None:
        return segments
    home = np.array(kin.model.home_deg)
    seen_starts: dict = {}
    called: set = {main.name}
    solved = v.joints.get

    def run(sub, current, stack):
        key = (sub.name, None if current is None else tuple(np.round(current, 6)))
        if key in seen_starts:  # same subprogram from the same pose: already checked
            return seen_starts[key]
        first_move = True
        unreachable = None  # the move whose target could not be solved: the next path has no start
        for ins in sub.instructions:
            if isinstance(ins, Call):
                callee = program.subprogram(ins.name)
                if callee is None:
                    continue
                if callee.name in stack:
                    v.add(ins, ERROR, f"calls {callee.name} recursively (" + " -> ".join(stack + [callee.name])
                          + "); it would never end")
                    continue
                called.add(callee.name)
                current = run(callee, current, stack + [callee.name])
            elif isinstance(ins, Move):
                if first_move and sub is main and ins.kind != "J":
                    v.add(ins, WARNING, "the program's first move is not a joint move: it starts wherever the arm "
                                        "is (checked from home)")
                first_move = False
                start = home if current is None and sub is main and unreachable is None else current
                end = solved(id(ins.target))  # checked with the targets already: what _resolve returns, sooner
                if end is None and ins.target.joints is None:
                    end = _resolve(kin, options, v, ins, ins.target, "target", start)
                via = None
                if ins.via is not None:
                    via = solved(id(ins.via))
                    if via is None and ins.via.joints is None:
                        via = _resolve(kin, options, v, ins, ins.via, "via point", start)
                if unreachable is not None and start is None:
                    v.add(ins, WARNING, f"path not checked: it starts at {_label(unreachable.target, 'target')} "
                                     f"(line {unreachable.line}), which is unreachable")
                unreachable = ins if end is None else None
                if start is not None and end is not None and (ins.via is None or via is not None):
                    segments.kind.append(ins.kind)
                    segments.ins.append(ins)
                    segments.start.append(start)
                    segments.via.append(via if via is not None else end)
                    segments.end.append(end)
                current = end
        seen_starts[key] = current
        return current

    run(main, None, [main.name])
    for sub in program.subprograms:
        if sub.name not in called:
            program.diagnostics.append(Diagnostic(sub.line, WARNING, f"program {sub.name} is never called; "
                                                                     "checked from its own first target"))
            called.add(sub.name)
            run(sub, None, [sub.name])
    return segments


def _resolve(kin, options, v, ins, target: Target, role: str, current) -> np.ndarray | None:
    """The joints of a target: its own (already checked), or IK of its pose nearest to the current joints."""
    known = v.joints.get(id(target))
    if known is not None or target.joints is not None:
        return known
    label = _label(target, role)
    result = kin.ik_pose(target.flange_in_base())
    if not result.valid:
        v.add(ins, ERROR, f"{label} is unreachable: {result.reason}")
        v.joints[id(target)] = None
        return None
    if result.orientation_error_deg > options.orientation_tol_deg:
        v.add(ins, ERROR, f"{label} has an orientation this 5-axis arm cannot hold: "
                          f"{result.orientation_error_deg:.1f} deg from the nearest it can")
    best = result.nearest(current if current is not None else kin.model.home_deg)
    q = np.array(best.joints_deg)
    v.joints[id(target)] = q
    problem = _point_problems(kin, q.reshape(1, 5), [target.tool])[0]
    if problem:
        v.add(ins, ERROR, f"{label}: {problem}")
    return q


# ---------------------------------------------------------------- paths
def target_pitch_roll(kin: Kinematics, q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(tool points, pitch, roll) as IK takes them (base facing the point), for joints (N,5)."""
    g = kin.geometry
    r = np.radians(q)
    a2 = r[:, 1]
    a3 = a2 + r[:, 2]
    s = q[:, 1] + q[:, 2] + q[:, 3]
    reach = g.upper_arm_mm * np.sin(a2) + g.forearm_mm * np.sin(a3) + g.tool_mm * np.cos(np.radians(s))
    flipped = reach < 0
    pitch = _wrap180(np.where(flipped, 180.0 - s, s))
    roll = _wrap180(np.where(flipped, q[:, 4] + 180.0, q[:, 4]))
    return kin.positions_batch(q), pitch, roll


def _wrap180(a: np.ndarray) -> np.ndarray:
    """Into (-180, 180], as atan2 gives."""
    return 180.0 - np.mod(180.0 - a, 360.0)


def _check_paths(kin, options, v, seg: _Segments, progress, file: str = "<input>") -> None:
    if not seg.ins:
        return
    kinds = np.array(seg.kind)
    start, via, end = (np.array(x, dtype=np.float64) for x in (seg.start, seg.via, seg.end))
    # joints beyond any limit (j1 = 1e39 in a target list) are an error of the target already; sampling
    # the path to them, a sample per degree, would not end
    sane = np.logical_and.reduce([np.max(np.abs(q), axis=1) <= 720.0 for q in (start, via, end)])
    joint_moves = np.flatnonzero((kinds == "J") & sane)
    cart_moves = np.flatnonzero((kinds != "J") & sane)
    total = len(kinds)
    done = 0
    joint_counts = (np.max(np.abs(end[joint_moves] - start[joint_moves]), axis=1) / options.step_deg
                    if joint_moves.size else np.zeros(0))
    sizes = None  # per linear or circular move: its sample count, and by length and by angle
    if cart_moves.size:
        parts = []  # a slice at a time: the whole geometry of every move is not held at once
        for rows in np.array_split(cart_moves, -(-len(cart_moves) // CHUNK_TARGETS)):
            geo = _cartesian_geometry(kin, options, kinds[rows], start[rows], via[rows], end[rows])[0]
            parts.append({key: geo[key] for key in ("n", "by_mm", "by_deg")})
        sizes = {key: np.concatenate([part[key] for part in parts]) for key in ("n", "by_mm", "by_deg")}
    _refuse_oversampling(file, seg, options, joint_moves, joint_counts, cart_moves, sizes)

    def tasks():  # made as they are taken, so that only the chunks in flight are held
        for chunk in _chunks(joint_moves, joint_counts):
            yield _joint_samples, _joint_report, (kin, options, start[chunk], end[chunk]), chunk
        if sizes is not None:
            for rows in _chunks(np.arange(len(cart_moves)), sizes["n"]):
                moves = cart_moves[rows]
                yield (_cartesian_samples, _cartesian_report,
                       (kin, options, kinds[moves], start[moves], via[moves], end[moves]), moves)

    samples = float(np.sum(joint_counts)) + (float(np.sum(sizes["n"])) if sizes is not None else 0.0)
    for report, args, rows, computed in _computed(tasks(), samples > 2 * CHUNK_SAMPLES):
        report(v, seg, rows, *args, computed)
        done += len(rows)
        if progress:
            progress("paths", done, total)


def _computed(tasks, threaded: bool):
    """(report, args, rows, what compute(*args) gave) of each task in order. `threaded`: the sampling and IK
    of a chunk (numpy, which lets other threads run) is done on a few threads ahead of the reports, which
    are made one chunk at a time in order, so that every message comes out as it would one chunk after
    another."""
    pool = _path_pool() if threaded and PATH_THREADS > 1 else None  # none for a few chunks' worth of samples
    if pool is None:
        for compute, report, args, rows in tasks:
            yield report, args, rows, compute(*args)
        return
    with pool:
        ahead = deque()
        for compute, report, args, rows in tasks:  # a few chunks ahead (each holds its samples)
            ahead.append((report, args, rows, pool.submit(compute, *args)))
            if len(ahead) > PATH_THREADS:
                report_, args_, rows_, future = ahead.popleft()
                yield report_, args_, rows_, future.result()
        while ahead:
            report_, args_, rows_, future = ahead.popleft()
            yield report_, args_, rows_, future.result()


def _path_pool() -> ThreadPoolExecutor | None:
    """Threads for the path chunks, or None where none can be started (a process near its memory limit)."""
    pool = ThreadPoolExecutor(max_workers=PATH_THREADS, thread_name_prefix="paths")
    try:
        pool.submit(int).result()  # starts a thread now, while falling back costs nothing
    except RuntimeError:
        pool.shutdown(wait=False)
        return None
    return pool


def _cartesian_geometry(kin, options, kinds, q0, qv, q1) -> tuple:
    """The geometry of linear and circular moves (_path_geometry) and the pitch and roll at their start, via
    and end. Every row is its own: a chunk's is the same as the whole program's, row for row."""
    p0, pitch0, roll0 = target_pitch_roll(kin, q0)
    p1, pitch1, roll1 = target_pitch_roll(kin, qv)
    p2, pitch2, roll2 = target_pitch_roll(kin, q1)
    return _path_geometry(options, kinds, p0, p1, p2, pitch0, pitch2, roll0, roll2), (pitch0, pitch2, roll0, roll2,
                                                                                   pitch1, roll1)


def _refuse_oversampling(file, seg, options, joint_moves, joint_counts, cart_moves, sizes) -> None:
    """Refuse steps so fine that a move, or the program, would take more path samples than can be checked
    (each sample is solved and held in memory; the robot's planner refuses a move of more samples too)."""
    moves = [(joint_moves, np.zeros(len(joint_moves)), joint_counts)]
    if sizes is not None:
        moves.append((cart_moves, sizes["by_mm"], sizes["by_deg"]))
    total = 0.0
    for rows, by_mm, by_deg in moves:
        if not len(rows):
            continue
        counts = np.maximum(by_mm, by_deg)
        worst = int(np.argmax(counts))
        if counts[worst] > MAX_MOVE_SAMPLES:
            option, step = (("--step-deg", options.step_deg) if by_deg[worst] >= by_mm[worst] else
                            ("--step-mm", options.step_mm))
            raise UserError(f"{option} {step:g}: the move would take {_compact(counts[worst])} path samples "
                            f"(at most {MAX_MOVE_SAMPLES}); give a larger {option}",
                            file=file, line=seg.ins[rows[worst]].line, exit_code=EXIT_USAGE)
        total += float(np.sum(counts))
    if total > MAX_TOTAL_SAMPLES:
        raise UserError(f"--step-mm {options.step_mm:g} / --step-deg {options.step_deg:g}: the program would take "
                        f"{_compact(total)} path samples (at most {MAX_TOTAL_SAMPLES:.0e}); give larger steps",
                        file=file, exit_code=EXIT_USAGE)


def _compact(n: float) -> str:
    return f"{n:.0f}" if n < 1e9 else f"{n:.2g}"


def _chunks(indices: np.ndarray, counts: np.ndarray):
    """Split moves into runs of about CHUNK_SAMPLES path samples."""
    if indices.size == 0:
        return
    cum = np.cumsum(np.asarray(counts, dtype=np.float64) + 2)
    cuts = np.searchsorted(cum, np.arange(CHUNK_SAMPLES, cum[-1], CHUNK_SAMPLES))
    for part in np.split(indices, np.unique(cuts[(cuts > 0) & (cuts < len(indices))])):
        if part.size:
            yield part


def _samples(n: np.ndarray):
    """Per sample of moves with n samples each: (move row, fraction 0..1 along the move)."""
    owner = np.repeat(np.arange(len(n)), n)
    offsets = np.concatenate([[0], np.cumsum(n)[:-1]])
    k = np.arange(owner.size) - np.repeat(offsets, n)
    return owner, k / np.repeat(n - 1, n), offsets


def _spread(per_move: np.ndarray, n: np.ndarray) -> np.ndarray:
    """per_move[owner]: each move's row once per sample (a copy in runs, faster than indexing by owner)."""
    return np.repeat(per_move, n, axis=0)


def _joint_samples(kin, options, q0, q1) -> tuple:
    n = np.maximum(2, np.ceil(np.max(np.abs(q1 - q0), axis=1) / options.step_deg).astype(np.int64) + 1)
    owner, t, _ = _samples(n)
    q = _spread(q0, n) + t[:, None] * _spread(q1 - q0, n)
    return owner, t, q, _points_bad(kin, q)


def _joint_report(v, seg, rows, kin, options, q0, q1, computed) -> None:
    owner, t, q, bad = computed
    v.samples += len(q)
    for i, k in _first_per_move(bad, owner):
        ins = seg.ins[rows[i]]
        msg = _point_message(kin, q[k])
        where = "at the target" if t[k] == 1.0 else f"{100 * t[k]:.0f}% of the way through the joint move"
        if msg and not (t[k] == 1.0 and v.of(ins)):
            v.add(ins, ERROR, f"{msg} {where}")


def _path_geometry(options, kinds, p0, p1, p2, pitch0, pitch2, roll0, roll2) -> dict:
    """Per move: sample count, length and (for arcs) the circle."""
    m = len(kinds)
    length = np.linalg.norm(p2 - p0, axis=1)
    centre = np.zeros((m, 3))
    u = np.zeros((m, 3))
    w = np.zeros((m, 3))
    radius = np.zeros(m)
    sweep = np.zeros(m)
    arc = kinds == "C"
    collinear = np.zeros(m, bool)
    if arc.any():
        a, b = p1[arc] - p0[arc], p2[arc] - p0[arc]
        normal = np.cross(a, b)
        nn = np.einsum("ij,ij->i", normal, normal)
        aa, bb = np.einsum("ij,ij->i", a, a), np.einsum("ij,ij->i", b, b)
        flat = nn < 1e-9 * np.maximum(1.0, aa * bb)
        safe = np.where(flat, 1.0, nn)
        c = p0[arc] + (np.cross(normal, a) * bb[:, None] + np.cross(b, normal) * aa[:, None]) / (2.0 * safe[:, None])
        r = np.linalg.norm(p0[arc] - c, axis=1)
        uu = (p0[arc] - c) / np.where(r > 0, r, 1.0)[:, None]
        ww = np.cross(normal / np.sqrt(safe)[:, None], uu)
        d = p2[arc] - c
        sw = np.mod(np.arctan2(np.einsum("ij,ij->i", d, ww), np.einsum("ij,ij->i", d, uu)), 2 * np.pi)
        centre[arc], u[arc], w[arc], radius[arc], sweep[arc] = c, uu, ww, r, sw
        length[arc] = np.where(flat, length[arc], r * sw)
        collinear[arc] = flat
    angle = np.maximum(np.abs(pitch2 - pitch0), np.abs(roll2 - roll0))
    by_mm, by_deg = length / options.step_mm, angle / options.step_deg
    wanted = np.minimum(np.maximum(by_mm, by_deg), MAX_MOVE_SAMPLES + 1)  # more is refused before sampling
    n = np.maximum(np.where(arc, 3, 2), np.ceil(wanted).astype(np.int64) + 1)
    return {"n": n, "by_mm": by_mm, "by_deg": by_deg, "length": length, "centre": centre, "u": u, "w": w, "radius": radius, "sweep": sweep,
            "arc": arc & ~collinear, "collinear": collinear, "p0": p0, "p2": p2}


def _cartesian_samples(kin, options, kinds, q0, qv, q1) -> dict:
    """The samples of a chunk of linear and circular moves, their IK and what each sample breaks."""
    geo, turns = _cartesian_geometry(kin, options, kinds, q0, qv, q1)
    pitch0, pitch2, roll0, roll2, _, _ = turns
    n = geo["n"]
    owner, t, offsets = _samples(n)
    pts = _spread(geo["p0"], n) + t[:, None] * _spread(geo["p2"] - geo["p0"], n)
    on_arc = np.flatnonzero(_spread(geo["arc"], n))  # the circle's points only where there is one
    if on_arc.size:
        arc_owner = owner[on_arc]
        phi = geo["sweep"][arc_owner] * t[on_arc]
        pts[on_arc] = geo["centre"][arc_owner] + geo["radius"][arc_owner, None] * (
            np.cos(phi)[:, None] * geo["u"][arc_owner] + np.sin(phi)[:, None] * geo["w"][arc_owner])
    pitch = _spread(pitch0, n) + t * _spread(pitch2 - pitch0, n)
    roll = _spread(roll0, n) + t * _spread(roll2 - roll0, n)

    # IK on the branch of each move's start joints
    g = kin.geometry
    r0 = np.radians(q0)
    reach0 = (g.upper_arm_mm * np.sin(r0[:, 1]) + g.forearm_mm * np.sin(r0[:, 1] + r0[:, 2])
              + g.tool_mm * np.cos(r0[:, 1] + r0[:, 2] + r0[:, 3]))
    flipped = _spread(reach0 < 0, n)
    elbow = _spread(np.where(q0[:, 2] < 0, -1, 1), n)
    q = np.full((len(pts), 5), np.nan)
    ok = np.zeros(len(pts), bool)
    for fl in (False, True):
        for el in (1, -1):
            branch = (flipped == fl) & (elbow == el)
            if branch.all():  # nearly always: every move of the chunk on one branch
                q, ok = kin.ik_batch(pts, pitch, roll, fl, el)
                break
            sel = np.flatnonzero(branch)
            if sel.size:
                q[sel], ok[sel] = kin.ik_batch(pts[sel], pitch[sel], roll[sel], fl, el)
        else:
            continue
        break
    lower, upper = np.array(kin.model.lower_deg), np.array(kin.model.upper_deg)
    step = np.zeros(len(q))
    step[1:] = np.max(np.abs(np.diff(q, axis=0)), axis=1)
    step[offsets] = 0.0  # no step across moves
    last = offsets + n - 1
    return {"geo": geo, "via": _via_offsets(kin, geo, qv, *turns), "n": n, "owner": owner, "offsets": offsets,
            "q": q, "ok": ok, "along": t * _spread(geo["length"], n),
            "outside": (ok[:, None] & ((q < lower - 1e-9) | (q > upper + 1e-9))).any(axis=1),
            "axis": ok & (np.hypot(pts[:, 0], pts[:, 1]) < options.singular_mm), "step": step,
            "jump": ok & (step > options.jump_deg),
            "bad": ok & _points_bad(kin, np.where(ok[:, None], q, _spread(q0, n))),
            "stretched": ok & (np.abs(q[:, 2]) < options.elbow_singular_deg),
            "last": last, "gap": np.max(np.abs(q[last] - q1), axis=1)}


def _cartesian_report(v, seg, rows, kin, options, kinds, q0, qv, q1, c: dict) -> None:
    """The messages of a chunk's samples (_cartesian_samples), in the order they have always come."""
    geo = c["geo"]
    n, owner, offsets, q, ok, along, step = c["n"], c["owner"], c["offsets"], c["q"], c["ok"], c["along"], c["step"]
    v.samples += len(q)
    label = np.where(geo["arc"], "arc", "line")

    def report(mask, message):
        for i, k in _first_per_move(mask, owner):
            v.add(seg.ins[rows[i]], ERROR, message(i, k), float(along[k]))

    report(~ok, lambda i, k: f"the {label[i]} leaves the arm's reach")
    report(c["outside"], lambda i, k: f"the {label[i]} leaves the joint limits: "
                                      + "; ".join(kin.model.limit_violations(q[k])))
    report(c["axis"], lambda i, k: f"the {label[i]} passes the base axis (singularity: the base angle is undefined)")
    report(c["jump"], lambda i, k: f"the {label[i]} jumps {step[k]:.1f} deg between IK branches "
                                   "(a linear move cannot change the arm's configuration)")
    report(c["bad"], lambda i, k: f"the {label[i]}: {_point_message(kin, q[k])}")
    for i, k in _first_per_move(c["stretched"], owner):
        v.add(seg.ins[rows[i]], WARNING, f"the {label[i]} passes the elbow singularity (arm stretched)",
              float(along[k]))

    # where the path ends against the joints the program gave for its target
    gap = c["gap"]
    for i in np.flatnonzero(ok[c["last"]] & (gap > 0.5)):
        if v.status(seg.ins[rows[i]]) != ERROR:
            v.add(seg.ins[rows[i]], ERROR, f"the {label[i]} ends {gap[i]:.1f} deg away from the target's joints: "
                                           "they are on another IK branch than the start")
    for i in np.flatnonzero(geo["collinear"]):
        v.add(seg.ins[rows[i]], ERROR, "no circle through start, via and end: the points are collinear "
                                       "(or coincide)")
    _check_via(v, seg, rows, *c["via"])
    _check_tcp_line(kin, options, v, seg, rows, q, ok, owner, offsets, n, along, label)


def _via_offsets(kin, geo, qv, pitch0, pitch2, roll0, roll2, pitch1, roll1) -> tuple[np.ndarray, np.ndarray]:
    """(arcs, degrees): how far the pitch and roll the arm interpolates from start to end are from the via's."""
    arcs = np.flatnonzero(geo["arc"])
    if not arcs.size:
        return arcs, np.zeros(0)
    p1 = kin.positions_batch(np.asarray(qv[arcs], dtype=np.float64).reshape(-1, 5))
    d = p1 - geo["centre"][arcs]
    ang = np.mod(np.arctan2(np.einsum("ij,ij->i", d, geo["w"][arcs]), np.einsum("ij,ij->i", d, geo["u"][arcs])),
                 2 * math.pi)
    sweep = geo["sweep"][arcs]
    f = np.where(sweep > 0, ang / np.where(sweep > 0, sweep, 1.0), 0.0)
    return arcs, np.maximum(np.abs(pitch0[arcs] + f * (pitch2[arcs] - pitch0[arcs]) - pitch1[arcs]),
                            np.abs(roll0[arcs] + f * (roll2[arcs] - roll0[arcs]) - roll1[arcs]))


def _check_via(v, seg, rows, arcs, off) -> None:
    """The arm interpolates pitch and roll from start to end: say how far that is from the via's."""
    for k in np.flatnonzero(off > 1.0):
        ins = seg.ins[rows[arcs[k]]]
        v.add(ins, WARNING, f"the via point's orientation is not kept: the arm turns from the start's pitch and "
                            f"roll to the end's ({off[k]:.1f} deg off at {_label(ins.via, 'the via point')})")


def _check_tcp_line(kin, options, v, seg, rows, q, ok, owner, offsets, n, along, label) -> None:
    """With a tool offset, RoboDK moves the TCP straight; the arm moves its tool point straight."""
    tools = [seg.ins[r].target.tool for r in rows]
    moving = [i for i, tool in enumerate(tools) if tool is not poses.IDENTITY and np.any(tool[:3, 3] != 0)
              and seg.ins[rows[i]].kind == "L"]
    for i in moving:
        sl = slice(offsets[i], offsets[i] + n[i])
        if not ok[sl].all():
            continue
        tcp = (kin.fk_batch(q[sl]) @ tools[i])[:, :3, 3]
        a, b = tcp[0], tcp[-1]
        d = b - a
        dd = float(d @ d)
        t = np.clip(((tcp - a) @ d) / dd, 0, 1) if dd > 0 else np.zeros(len(tcp))
        dev = np.linalg.norm(tcp - (a + t[:, None] * d), axis=1)
        k = int(np.argmax(dev))
        if dev[k] > options.tcp_line_tol_mm:
            v.add(seg.ins[rows[i]], WARNING, f"the TCP leaves the straight line by {dev[k]:.1f} mm: the arm keeps "
                                             "its tool point on the line while pitch and roll turn",
                  float(along[offsets[i] + k]))


def _first_per_move(mask: np.ndarray, owner: np.ndarray):
    """(move row, first sample index) for each move that has a True sample."""
    hits = np.flatnonzero(mask)
    if hits.size == 0:
        return []
    moves = owner[hits]  # in order: owner never decreases
    first = np.flatnonzero(np.diff(moves, prepend=-1))
    return list(zip(moves[first].tolist(), hits[first].tolist()))
