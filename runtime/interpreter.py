"""Run a loaded RASM program against the robot's interfaces (Motion, IOPort, VisionPort).

Each instruction is compiled once, when the interpreter is built, into a small Python closure that does
its work and returns the next program counter: the dispatch table (one builder per opcode, read from
the ISA) runs at load time, so the loop itself is `pc = code[pc]()`. Variables and every immediate
operand live in one flat list, so operands are plain indices whatever their kind.

The loader has verified every operand, so nothing here re-checks ranges. Runtime errors (step budget,
call depth, overflow, a refused move) name the source line from the debug section.
"""
from __future__ import annotations

import logging
import math
import threading
from dataclasses import dataclass, replace
from typing import Callable, Sequence


from .errors import EXIT_INVALID, UserError
from .kinematics import Kinematics
from .motion.planner import targets_of
from .rasm import extensions, isa
from .rasm.binary import LoadedProgram
from .rasm.isa import Cond, ConstKind, GripMode, IOMode, Kind, Op
from .robot import (SIGNAL_GRIPPER, CartesianTarget, IOPort, Motion, MotionRefused, RobotFault, Speed, Stopped,
                    VisionPort)

log = logging.getLogger(__name__)

_HALT = -1
_STOP = -2
LOOKAHEAD_MOVES = 5000  # linear moves a preview plans at once


@dataclass
class RunResult:
    instructions_executed: int
    halted: bool  # reached HALT
    stopped: bool  # a stop request ended the run
    variables: dict[str, float]


class _RuntimeProblem(Exception):
    """Raised inside an instruction; the run loop adds the source line."""


def budget_used_up(budget: int | None) -> Exception:
    return _RuntimeProblem(f"step budget of {budget} instructions used up (an endless loop?)")


class Interpreter:
    engine = "python"  # runtime.engines' name for it (runtime.vm.NativeInterpreter: "native")

    def __init__(self, program: LoadedProgram, motion: Motion, io: IOPort | None = None,
                 vision: VisionPort | None = None, on_event: Callable[[dict], None] | None = None,
                 step_budget: int | None = None, operator_continue: Callable[[], None] | None = None,
                 kinematics: Kinematics | None = None, preview: bool = False):
        self.program = program
        self.preview = preview  # only simulated to show or check the path (extensions see it as ctx.preview)
        self.motion = motion
        self.io = io
        self.vision = vision
        self.on_event = on_event
        self.step_budget = step_budget
        self.operator_continue = operator_continue
        self.model = program.model
        self.kin = kinematics or Kinematics(self.model)
        self.speed = Speed()
        self.flag = 0
        self.stack: list[int] = []
        self.instructions_executed = 0  # by the last run, complete or not
        self._stop = [False]
        self._stop_lock = threading.Lock()
        self._redefined = program.redefined()
        self._build_memory()
        self._targets = self._prepare_targets(program.constants)
        self.code = [self._compile(pc, record) for pc, record in enumerate(program.code)]
        self.code.append(lambda: _HALT)  # running off the end halts

    # ---------------------------------------------------------------- set-up
    def _build_memory(self) -> None:
        """Variables first, then one cell per distinct immediate value; operands become indices."""
        p = self.program
        self.memory: list[float] = [0.0] * p.var_count
        cells: dict[tuple[int, int], int] = {}
        for _op, mode, _x, y, z in p.code:
            _variant, ky, kz = isa.split_mode(mode)
            for kind, value in ((ky, y), (kz, z)):
                if kind in (Kind.INT, Kind.NUM) and (kind, value) not in cells:
                    cells[(kind, value)] = len(self.memory)
                    self.memory.append(float(value - 0x10000 if value >= 0x8000 else value) if kind is Kind.INT
                                       else p.numbers[value])
        self._cells = cells
        self._initial = list(self.memory)

    def _cell(self, kind: Kind, value: int) -> int:
        return value if kind is Kind.VAR else self._cells[(kind, value)]

    def _prepare_targets(self, constants) -> Sequence:
        return self._prepare_block(constants)

    def _prepare_block(self, constants: Sequence) -> list:
        """Joint targets keep their joints and get their Cartesian form (for MOVL/MOVC) by FK, all in one
        batch (runtime.motion.planner.targets_of: the same values as one at a time)."""
        out: list = [None] * len(constants)
        joint_rows = []
        for i, const in enumerate(constants):
            values = tuple(float(v) for v in const.values)
            if const.kind is ConstKind.JOINTS:
                joint_rows.append((i, values))
            elif const.kind is ConstKind.POSE:
                out[i] = None, CartesianTarget(values[:3], values[3], values[4])
            else:
                out[i] = values, None
        if joint_rows:
            carts = targets_of(self.kin, [values for _, values in joint_rows])
            for (i, values), cart in zip(joint_rows, carts):
                out[i] = values, cart
        return out

    def _joints_for(self, index: int) -> tuple[float, ...]:
        joints, cart = self._targets[index]
        if joints is not None:
            return joints
        result = self.kin.ik(cart.position_mm, cart.pitch_deg, cart.roll_deg)
        best = result.nearest(self.motion.joints()) if result.valid else None
        if best is None:
            raise _RuntimeProblem(f"pose {cart.position_mm} pitch {cart.pitch_deg:g} roll {cart.roll_deg:g} "
                                  f"has no solution within the joint limits")
        return best.joints_deg

    def _linear_runs(self, pc: int) -> list[tuple[tuple[float, ...] | None, list[CartesianTarget]]]:
        """The MOVLs that follow one another in the code from pc on, in runs split by MOVJs to joint targets
        (a drawing's pen lifts), at most LOOKAHEAD_MOVES of them: what a preview plans at once
        (MotionGate.plan_linear_runs) when the program gets there. The first run starts where the arm is
        (None), each later one at its MOVJ's joints."""
        runs: list[tuple[tuple[float, ...] | None, list[CartesianTarget]]] = [(None, [])]
        moves = 0
        for record in self.program.code[pc:]:
            op = record[0]
            if op in self._redefined or moves >= LOOKAHEAD_MOVES:
                break
            if op == Op.MOVL:
                runs[-1][1].append(self._targets[record[2]][1])
                moves += 1
            elif op == Op.MOVJ and self._targets[record[2]][0] is not None:  # a joint target: a known end
                runs.append((self._targets[record[2]][0], []))
            else:
                break
        return runs

    # ---------------------------------------------------------------- compiling
    def _compile(self, pc: int, record) -> Callable[[], int]:
        op, mode, x, y, z = record
        variant, ky, kz = isa.split_mode(mode)
        cells = (self._cell(ky, y) if ky else None, self._cell(kz, z) if kz else None)
        if op in isa.EXTENSION_OPCODES or op in self._redefined:
            return _extension(self, pc, variant, x, *cells)
        return _BUILDERS[op](self, pc, variant, x, *cells)

    def _event(self, op: str, pc: int) -> None:
        if self.on_event is not None:
            self.on_event({"op": op, "line": self.program.line_of(pc), "pc": pc,
                           "joints_deg": [float(v) for v in self.motion.joints()],
                           "gripper_deg": float(self.motion.gripper())})

    # ---------------------------------------------------------------- running
    def request_stop(self) -> None:
        """Thread-safe: the run ends before the next instruction; a move or wait under way is interrupted."""
        with self._stop_lock:
            self._stop[0] = True
        self.motion.stop()
        stop_vision = getattr(self.vision, "stop", None)
        if stop_vision is not None:  # a follow that holds still would otherwise run to its time limit
            stop_vision()

    def run(self) -> RunResult:
        self.memory[:] = self._initial
        self.stack.clear()
        self.flag = 0
        code, stop = self.code, self._stop
        budget = self.step_budget if self.step_budget is not None else math.inf
        steps, pc, cur = 0, 0, 0
        try:
            while pc >= 0:
                if stop[0]:
                    pc = _STOP
                    break
                if steps >= budget:
                    raise budget_used_up(self.step_budget)
                cur = pc
                pc = code[cur]()
                steps += 1
        except Stopped:
            pc, steps = _STOP, steps + 1
        except (_RuntimeProblem, MotionRefused, RobotFault, ValueError) as exc:
            raise self._located(cur, exc) from None
        finally:
            self.instructions_executed = steps  # also when a run ends in an error, for the run's summary
        halted = pc == _HALT and not stop[0]
        return RunResult(steps, halted, pc == _STOP or stop[0], self.variables())

    def variables(self) -> dict[str, float]:
        return {self.program.var_name(i): self.memory[i] for i in range(self.program.var_count)}

    def _where(self, pc: int) -> str:
        line, source = self.program.line_of(pc), self.program.source
        op = isa.SPECS[self.program.code[pc][0]].mnemonic if 0 <= pc < len(self.program.code) else "?"
        if line is None:
            return f"instruction {pc} ({op}): "
        return f"{source or 'line'}:{line}: {op}: " if source else f"line {line}: {op}: "

    def _located(self, pc: int, exc: Exception) -> Exception:
        """An instruction's failure, named by its source line: a refused move or a fault keeps its type;
        a runtime problem, or an I/O port refusing a value or a wait that cannot end, is the program's error."""
        for kind in (MotionRefused, RobotFault):
            if isinstance(exc, kind):
                return kind(self._where(pc) + str(exc))
        return self._error(pc, str(exc))

    def _error(self, pc: int, message: str) -> UserError:
        line, source = self.program.line_of(pc), self.program.source
        op = isa.SPECS[self.program.code[pc][0]].mnemonic if 0 <= pc < len(self.program.code) else "?"
        if line is not None and source:
            return UserError(f"{op}: {message}", file=source, line=line, exit_code=EXIT_INVALID)
        return UserError(self._where(pc) + message, exit_code=EXIT_INVALID)


# -------------------------------------------------------------------- one builder per opcode
# Each takes (interpreter, pc, variant, x, y_cell, z_cell) and returns the instruction's closure.

def _halt(it, pc, variant, x, y, z):
    return lambda: _HALT


def _movj(it, pc, variant, x, y, z):
    motion, nxt = it.motion, pc + 1

    def run():
        motion.move_joints(it._joints_for(x), it.speed)
        it._event("MOVJ", pc)
        return nxt
    return run


def _movl(it, pc, variant, x, y, z):
    motion, nxt, target = it.motion, pc + 1, it._targets[x][1]
    plan_ahead = getattr(motion, "plan_linear_runs", None) if it.preview else None

    def run():
        speed = it.speed
        if plan_ahead is not None and not motion.planned_ahead:
            plan_ahead(it._linear_runs(pc), speed)
        motion.move_linear(target, speed)
        it._event("MOVL", pc)
        return nxt
    return run


def _movc(it, pc, variant, x, y_cell, z):
    # MOVC's y field is a target index, not a value cell: read it from the record
    via, end, nxt = it._targets[x][1], it._targets[it.program.code[pc][3]][1], pc + 1
    motion = it.motion

    def run():
        motion.move_circular(via, end, it.speed)
        it._event("MOVC", pc)
        return nxt
    return run


def _speed(it, pc, variant, x, y, z):
    values, nxt = it._targets[x][0], pc + 1
    fields = ("joint_deg_s", "joint_accel_deg_s2", "linear_mm_s", "linear_accel_mm_s2")
    changes = {f: v for f, v in zip(fields, values) if not math.isnan(v)}

    def run():
        it.speed = replace(it.speed, **changes)
        return nxt
    return run


def _grip(it, pc, variant, x, y, z):
    motion, nxt, mem, g = it.motion, pc + 1, it.memory, it.model.gripper
    fixed = {GripMode.OPEN: g.open_deg, GripMode.CLOSE: g.closed_deg}.get(variant)

    def run():
        angle = fixed if fixed is not None else mem[y]
        if not (g.min_deg <= angle <= g.max_deg):
            raise _RuntimeProblem(f"gripper angle {angle:g} outside {g.min_deg:g}..{g.max_deg:g} deg")
        motion.grip(angle)
        it._event("GRIP", pc)
        return nxt
    return run


def _wait(it, pc, variant, x, y, z):
    motion, nxt, mem = it.motion, pc + 1, it.memory

    def run():
        ms = mem[y]
        if ms > 0:
            motion.wait(ms)
        elif it.operator_continue is not None:
            it.operator_continue()
        else:
            log.info("WAIT %g at line %s: pausing for the operator; none attached, continuing",
                     ms, it.program.line_of(pc))
        return nxt
    return run


def _mov(it, pc, variant, x, y, z):
    mem, nxt = it.memory, pc + 1

    def run():
        mem[x] = mem[y]
        return nxt
    return run


def _arith(fn):
    def build(it, pc, variant, x, y, z):
        mem, nxt = it.memory, pc + 1
        isfinite = math.isfinite

        def run():
            r = fn(mem[y], mem[z])
            if not isfinite(r):
                raise _RuntimeProblem(f"arithmetic overflow ({mem[y]:g}, {mem[z]:g})")
            mem[x] = r
            return nxt
        return run
    return build


def _add_fast(it, pc, variant, x, y, z):
    mem, nxt = it.memory, pc + 1

    def run():
        r = mem[y] + mem[z]
        if r - r != 0.0:  # inf or nan, without a call
            raise _RuntimeProblem(f"arithmetic overflow ({mem[y]:g} + {mem[z]:g})")
        mem[x] = r
        return nxt
    return run


def _sub_fast(it, pc, variant, x, y, z):
    mem, nxt = it.memory, pc + 1

    def run():
        r = mem[y] - mem[z]
        if r - r != 0.0:
            raise _RuntimeProblem(f"arithmetic overflow ({mem[y]:g} - {mem[z]:g})")
        mem[x] = r
        return nxt
    return run


def _cmp(it, pc, variant, x, y, z):
    mem, nxt = it.memory, pc + 1

    def run():
        a, b = mem[y], mem[z]
        it.flag = (a > b) - (a < b)
        return nxt
    return run


def _branch(it, pc, variant, x, y, z):
    nxt, target = pc + 1, x
    cond = Cond(variant)
    if cond is Cond.AL:
        return lambda: target
    # The ISA's test, decided here for each flag CMP, IO WAIT and TRACK can leave (-1, 0, 1): running the
    # branch is one tuple lookup, as fast as the comparison it replaces.
    where = tuple(target if isa.CONDITION_TESTS[cond](flag) else nxt for flag in (-1, 0, 1))
    return lambda: where[it.flag + 1]


def _call(it, pc, variant, x, y, z):
    stack, nxt, target = it.stack, pc + 1, x

    def run():
        if len(stack) >= isa.CALL_DEPTH_LIMIT:
            raise _RuntimeProblem(f"calls nested deeper than {isa.CALL_DEPTH_LIMIT} (a subprogram calling "
                                  "itself without end?)")
        stack.append(nxt)
        return target
    return run


def _ret(it, pc, variant, x, y, z):
    stack = it.stack

    def run():
        if not stack:
            raise _RuntimeProblem("RET without a CALL")
        return stack.pop()
    return run


def _integer(value: float, what: str) -> int:
    if not float(value).is_integer():
        raise _RuntimeProblem(f"{what} must be a whole number, not {value:g}")
    return int(value)


def _io(it, pc, variant, x, y, z):
    mem, nxt, motion = it.memory, pc + 1, it.motion
    g = it.model.gripper
    if variant == IOMode.SET:
        def run():
            value = _integer(mem[y], f"the value for signal {x}")
            if it.io is not None:
                it.io.set_signal(x, value)
            elif x == SIGNAL_GRIPPER:
                motion.grip(g.closed_deg if value else g.open_deg)
            else:
                log.info("IO SET %d, %d at line %s: no I/O port attached", x, value, it.program.line_of(pc))
            if x == SIGNAL_GRIPPER:
                it._event("IO", pc)
            return nxt
        return run

    def wait():
        value = _integer(mem[y], f"the value awaited on input {x}")
        timeout = mem[z] if z is not None else -1.0
        if it.io is not None:
            arrived = it.io.wait_signal(x, value, timeout)
        elif value == 0:  # without a port, inputs read 0
            arrived = True
        elif timeout >= 0:
            motion.wait(timeout)
            arrived = False
        else:
            raise _RuntimeProblem(f"waits forever for input {x} = {value}, and no I/O port can change it")
        if it._stop[0]:
            raise Stopped("stop requested")
        it.flag = 0 if arrived else 1
        return nxt
    return wait


def _track(it, pc, variant, x, y, z):
    mem, nxt = it.memory, pc + 1
    colour = isa.COLORS[variant >> 1]
    follow = bool(variant & isa.TRACK_FOLLOW_BIT)

    def run():
        if it.vision is None:
            raise _RuntimeProblem("TRACK needs the camera, and no vision port is attached")
        if follow and not 0 < mem[y] < math.inf:
            raise _RuntimeProblem(f"TRACK FOLLOW needs a time above 0 ms, not {mem[y]:g}")
        result = it.vision.follow(colour, mem[y], True) if follow else it.vision.find(colour)
        mem[x:x + 5] = [1.0 if result.found else 0.0, float(result.x), float(result.y), float(result.area),
                        1.0 if result.centred else 0.0]
        it.flag = 0 if result.found else 1
        if follow:
            it._event("TRACK", pc)
        return nxt
    return run


def _extension(it, pc, variant, x, y, z):
    """An extension's instruction, or a built-in an extension the program records redefines: the
    handler gets its operands decoded by role and a Context; a built-in's own code is ctx.builtin()."""
    op, _mode, _x, ry, rz = it.program.code[pc]
    ext, inst = extensions.instruction_of(op)
    spec = isa.SPECS[op]
    form, nxt = spec.form_of(variant), pc + 1
    mnemonic = isa.mnemonic_of(op, form)
    builtin = _BUILDERS[op](it, pc, variant, x, y, z) if op in _BUILDERS else None
    decoders = [_decoder(it, o, {"x": x, "y": ry, "z": rz, "variant": variant}[o.field],
                         {"y": y, "z": z}.get(o.field)) for o in form.operands]

    def run():
        ctx = extensions.Context(it, pc, mnemonic, builtin)
        try:
            result = inst.handler(ctx, *[decode() for decode in decoders])
        except extensions.InstructionError as exc:
            raise _RuntimeProblem(str(exc)) from None
        except (_RuntimeProblem, MotionRefused, RobotFault, Stopped):
            raise
        except Exception as exc:  # a defect of the extension: stop, hold the arm where it is, name it
            it.motion.stop()
            raise _RuntimeProblem(f"{ext.label} failed: {type(exc).__name__}: {exc}; the run is stopped "
                                  "and the arm holds its pose") from None
        if inst.moves:
            it._event(mnemonic, pc)
        if isinstance(result, extensions.Label):
            return result.pc
        return ctx.next_pc if ctx.next_pc is not None else nxt
    return run


def _decoder(it, o: isa.OperandSpec, field: int, cell: int | None) -> Callable[[], object]:
    """How a handler receives an operand of this role (read at run time for values)."""
    mem, p = it.memory, it.program
    if o.role in isa.VALUE_ROLES:
        return (lambda: None) if cell is None else (lambda: float(mem[cell]))
    if o.role == isa.TARGET:
        joints, pose = it._targets[field]
        name = p.debug.const_names[field] or None if p.debug else None
        target = extensions.Target(field, name, joints, pose)
        return lambda: target
    if o.role in (isa.DEST, isa.RESULTS):
        variable = extensions.Variable(mem, field, p.var_name(field))
        return lambda: variable
    if o.role == isa.LABEL:
        names = [n for pc, n in (p.debug.labels if p.debug else ()) if pc == field]
        label = extensions.Label(field, names[0] if names else None)
        return lambda: label
    if o.role == isa.SPEEDS:
        speeds = tuple(it._targets[field][0][:4])
        return lambda: speeds
    if o.role == isa.COLOUR:
        colour = isa.COLORS[field >> o.shift]
        return lambda: colour
    return lambda: field  # a signal's number


_BUILDERS = {
    Op.HALT: _halt, Op.MOVJ: _movj, Op.MOVL: _movl, Op.MOVC: _movc, Op.SPEED: _speed, Op.GRIP: _grip,
    Op.WAIT: _wait, Op.MOV: _mov, Op.ADD: _add_fast, Op.SUB: _sub_fast, Op.MUL: _arith(lambda a, b: a * b),
    Op.CMP: _cmp, Op.B: _branch, Op.CALL: _call, Op.RET: _ret, Op.IO: _io, Op.TRACK: _track,
}
assert set(_BUILDERS) == set(Op), "every opcode of the ISA needs a builder"
