"""From a postproc conversion (postproc.convert.Result) to what the preview draws.

The trajectory comes from the RASM the conversion wrote, assembled in memory and run through the real
interpreter and motion gate (runtime.motion.trajectory.simulate): the preview shows what the robot does.
The markers come from the source program: every move's target, labelled with its name (or its source
line), red when validation found an error on that move; a failed move's path is drawn as a red line
from where the move starts to its target.
"""
from __future__ import annotations

import re
from dataclasses import dataclass, replace

import numpy as np

from robot_description import RobotModel
from runtime.errors import UserError
from runtime.gc_pause import no_gc
from runtime.kinematics import Kinematics
from runtime.motion.planner import circle_through
from runtime.motion.trajectory import Trajectory, simulate

from ..program import ERROR, Call, Move, Program, Target
from .overlay import FailedPath, Marker


@dataclass
class PreviewInput:
    trajectory: Trajectory
    markers: list[Marker]
    failed: list[Marker | FailedPath]


def trajectory_of_rasm(rasm: str, model: RobotModel, filename: str = "<rasm>", source: str | None = None,
                       time_limit_s: float | None = None) -> Trajectory:
    """Assemble RASM text in memory and simulate it. A source that does not assemble previews the arm at
    home, with `outcome` saying why. `source`: the program the RASM was converted from, when the RASM
    is not a file of its own (its errors are then told at the source line the RASM comment gives)."""
    from runtime.rasm.assembler import assemble
    from runtime.rasm.binary import load_program

    try:
        program = load_program(assemble(rasm, model, filename=filename, source_name=filename).to_bytes(), model)
    except UserError as exc:
        return Trajectory(model.home_deg, model.home_gripper_deg, outcome=f"not run: {_first_error(exc, rasm, source)}")
    trajectory = simulate(program, model, time_limit_s=time_limit_s)
    if source is None or trajectory.finished:
        return trajectory
    return replace(trajectory, outcome=_at_source_line(trajectory.outcome, rasm, filename, source))


_SOURCE_LINE = re.compile(r";\s*(\d+)\b")


def _source_line(rasm: str, line: int) -> str | None:
    """The converted program's line a RASM line came from (its comment says it), if any."""
    lines = rasm.splitlines()
    found = _SOURCE_LINE.search(lines[line - 1]) if 0 < line <= len(lines) else None
    return found.group(1) if found else None


def _at_source_line(message: str, rasm: str, filename: str, source: str) -> str:
    """A run-time error at `<converted>:N` (RASM held in memory only) told at the input's own line."""
    found = re.match(re.escape(filename) + r":(\d+):\s*", message)
    if not found:
        return message
    line = _source_line(rasm, int(found.group(1)))
    return f"{source}:{line}: {message[found.end():]}" if line else f"{source}: {message[found.end():]}"


def _first_error(exc: UserError, rasm: str, source: str | None) -> str:
    """The first assembly error, at the converted program's line when the RASM is only in memory."""
    diagnostics = getattr(exc, "diagnostics", None)
    if source is None or not diagnostics:
        text = str(exc).strip()
        return text.splitlines()[0] if text else type(exc).__name__
    first = next((d for d in diagnostics if d.severity == "error"), diagnostics[0])
    line = _source_line(rasm, first.line)
    where = f"{source}:{line}" if line else source
    return f"{where}: the converted program does not assemble: {first.message}"


def from_conversion(result, model: RobotModel, kin: Kinematics | None = None,
                    rasm_name: str | None = None, time_limit_s: float | None = None) -> PreviewInput:
    """Trajectory, markers and failures of a postproc conversion result (`rasm_name`: where its RASM went,
    None when it was not written; `time_limit_s`: cut the run after that much robot time)."""
    kin = kin or Kinematics(model)
    with no_gc():  # assembling, the run and the markers of a long program: objects by the hundred thousand
        if rasm_name:
            trajectory = trajectory_of_rasm(result.rasm, model, filename=rasm_name, time_limit_s=time_limit_s)
        else:
            trajectory = trajectory_of_rasm(result.rasm, model, filename="<converted>",
                                            source=result.program.file, time_limit_s=time_limit_s)
        markers, failed = overlay(result.program, result.validation, kin)
    return PreviewInput(trajectory, markers, failed)


def overlay(program: Program, validation, kin: Kinematics) -> tuple[list[Marker], list[Marker | FailedPath]]:
    """Markers for the targets (in execution order, calls followed) and the failed moves in red."""
    markers: list[Marker] = []
    failed: list[Marker | FailedPath] = []
    seen: set[int] = set()
    main = program.main_program
    if main is None:
        return markers, failed
    home = kin.fk(kin.model.home_deg)[:3, 3]
    tool_points = _tool_points(program, validation, kin)

    def point(target: Target) -> np.ndarray | None:
        found = tool_points.get(id(target))
        if found is not None:
            return found
        flange = target.flange_in_base()
        return None if flange is None else np.asarray(flange[:3, 3], dtype=np.float64)

    def run(sub, current: np.ndarray, stack: list[str]) -> np.ndarray:
        for ins in sub.instructions:
            if isinstance(ins, Call):
                callee = program.subprogram(ins.name)
                if callee is not None and callee.name not in stack:
                    current = run(callee, current, stack + [callee.name])
                continue
            if not isinstance(ins, Move):
                continue
            end = point(ins.target)
            if end is None:
                continue
            label = ins.target.name or f"line {ins.line}"
            errors = [d.message for d in validation.of(ins) if d.severity == ERROR]
            if errors:
                failed.append(Marker(label, tuple(end), True, errors[0]))
                via = point(ins.via) if ins.via is not None else None
                failed.append(FailedPath(f"line {ins.line}", _path_points(ins.kind, current, via, end, kin),
                                         errors[0]))
            elif id(ins.target) not in seen:
                markers.append(Marker(label, tuple(end)))
            seen.add(id(ins.target))
            current = end
        return current

    run(main, home, [main.name])
    return _dedupe(markers), failed


def _tool_points(program: Program, validation, kin: Kinematics) -> dict[int, np.ndarray]:
    """The tool point of every move's target (and via point) that has joints, the validated ones or its
    own, by id: FK for all of them in one batch."""
    ids, joints = [], []
    for sub in program.subprograms:
        for ins in sub.instructions:
            if not isinstance(ins, Move):
                continue
            for target in (ins.target, ins.via):
                if target is None:
                    continue
                q = validation.joints.get(id(target))
                if q is None and target.joints is not None and len(target.joints) == 5:
                    q = target.joints
                if q is not None:
                    ids.append(id(target))
                    joints.append(np.asarray(q, dtype=np.float64))
    if not ids:
        return {}
    return dict(zip(ids, kin.positions_batch(np.array(joints))))


def _path_points(kind: str, start: np.ndarray, via: np.ndarray | None, end: np.ndarray, kin) -> np.ndarray:
    """The tool path of a move as drawn: a line, or the arc through the via point."""
    if kind == "C" and via is not None:
        circle = circle_through(np.asarray(start), np.asarray(via), np.asarray(end))
        if circle is not None:
            centre, radius, u, v, _, sweep = circle
            phi = np.linspace(0.0, sweep, 48)
            return centre + radius * (np.cos(phi)[:, None] * u + np.sin(phi)[:, None] * v)
    return np.array([start, end], dtype=np.float64)


def _dedupe(markers: list[Marker]) -> list[Marker]:
    """Markers within 0.5 mm of an earlier one are merged into it (its label gets theirs). The earlier
    markers are found through a grid of 0.5 mm cells, not by comparing every pair (100 000 targets); the
    cells are numbered with numpy once, and distances are compared in plain floats (numpy's norm decides
    only the few within a hair of 0.5 mm, so that the result is the pairwise search's to the last bit)."""
    if not markers:
        return []
    points = np.array([m.position_mm for m in markers], dtype=np.float64).reshape(-1, 3)
    cells = np.floor(points / 0.5).astype(np.int64)
    low = cells.min(axis=0) - 1
    span = cells.max(axis=0) - low + 2
    keys = (((cells[:, 0] - low[0]) * span[1] + (cells[:, 1] - low[1])) * span[2] + (cells[:, 2] - low[2])).tolist()
    steps = (-1, 0, 1)
    around = [(dx * int(span[1]) + dy) * int(span[2]) + dz for dx in steps for dy in steps for dz in steps]
    out: list[Marker] = []
    kept: list[tuple[float, float, float]] = []
    grid: dict[int, list[int]] = {}
    for m, p, key in zip(markers, points.tolist(), keys):
        same = None
        for offset in around:
            for k in grid.get(key + offset, ()):
                if (same is None or k < same) and _within_half_mm(kept[k], p):
                    same = k
        if same is None:
            grid.setdefault(key, []).append(len(out))
            out.append(m)
            kept.append(p)
        elif m.label not in out[same].label.split(", "):
            out[same] = Marker(f"{out[same].label}, {m.label}", out[same].position_mm)
    return out


def _within_half_mm(a, b) -> bool:
    dx, dy, dz = a[0] - b[0], a[1] - b[1], a[2] - b[2]
    d2 = dx * dx + dy * dy + dz * dz
    if abs(d2 - 0.25) > 1e-9:
        return d2 < 0.25
    return bool(np.linalg.norm(np.subtract(a, b)) < 0.5)
