"""The native engine: the C virtual machine of native/ (runtime._rasm_vm) behind the Interpreter's interface.

The VM executes the program's records itself for control and arithmetic (MOV ADD SUB MUL CMP B CALL RET
HALT SPEED). Any other opcode comes back here as a hand-back with its operands decoded; the handler of its
opcode performs it and the VM resumes. The moves, GRIP, WAIT, IO and TRACK are performed by the Python
engine's own code for that instruction (runtime.interpreter), reading and writing the VM's variables, so
both engines go through the same Motion (the motion gate), IOPort and VisionPort in the same way.

Extension instructions (runtime.rasm.extensions) and the built-ins an extension the program records
redefines are handed back too: the VM is given a WAIT record (an opcode it always hands back, whose
fields it never dereferences) in their place, and the hand-back runs the Python engine's code for the
program's own record at that pc, which calls the extension's handler.

Errors are the Python engine's too: the VM stops at the failing instruction and says why (overflow, call
depth, RET without CALL, step budget), and the Python engine's code for that instruction words the message.

When the extension was not built (no C compiler at install time), or was built from an older ISA table,
importing this module warns once and `AVAILABLE` is False; runtime.engines then picks the Python engine.
"""
from __future__ import annotations

import struct
import warnings
from typing import Callable

from .installed_native import installed_extension
from .interpreter import Interpreter, RunResult, _RuntimeProblem, budget_used_up
from .rasm import c_header
from .rasm.binary import CONSTANT, LoadedProgram, encode_records, is_wide
from .rasm.isa import EXTENSION_OPCODES, Op, record_struct
from .robot import MotionRefused, RobotFault, Speed, Stopped

try:
    from . import _rasm_vm
except ImportError as exc:  # built without a compiler: programs run on the Python engine
    _rasm_vm, NOT_BUILT_REASON = installed_extension(__name__.rpartition(".")[0] + "._rasm_vm"), str(exc)
if _rasm_vm is not None:
    _built = _rasm_vm.ffi.string(_rasm_vm.lib.rasm_vm_isa_digest()).decode()
    NOT_BUILT_REASON = "" if _built == c_header.digest() else (
        f"built from another ISA table ({_built}, the table is {c_header.digest()}): reinstall (pip install -e .)")
    if NOT_BUILT_REASON:
        _rasm_vm = None
if _rasm_vm is None:
    warnings.warn(f"runtime.vm: the native RASM virtual machine is not available in this installation "
                  f"({NOT_BUILT_REASON}); using the Python engine", RuntimeWarning, stacklevel=2)

AVAILABLE = _rasm_vm is not None
SLICE = 1 << 20  # instructions per call into C: the VM comes back this often so that signals are seen
_NO_BUDGET = 2 ** 64 - 1

def dispatch() -> str:
    """How the VM dispatches: "computed goto" (GCC, clang) or "switch"."""
    return _rasm_vm.ffi.string(_rasm_vm.lib.rasm_vm_dispatch()).decode()


# A handler performs one handed-back instruction and returns the next program counter:
# handler(interpreter, handback) with handback.pc, .op, .variant, .x/.y/.z (raw fields), .a/.b (values).
Handler = Callable[["NativeInterpreter", object], int]


def _reference(interp: "NativeInterpreter", hb) -> int:
    """A built-in opcode the VM hands back: the Python engine's code for the instruction performs it."""
    return interp._closure(hb.pc)()


def _movl(interp: "NativeInterpreter", hb) -> int:
    """MOVL. In a preview whose gate has planned the MOVLs that follow (MotionGate.plan_linear_runs),
    the planned ones are performed here one after another, each counted as a step, without a hand-back
    each: the same moves, events, step count and step budget as one at a time."""
    nxt = interp._closure(hb.pc)()
    if not interp.preview:
        return nxt
    motion, vm, code, targets = interp.motion, interp._vm, interp.program.code, interp._targets
    next_target = getattr(motion, "next_planned_target", None)
    speed = interp.speed
    while nxt < len(code) and code[nxt][0] == Op.MOVL and code[nxt][0] not in interp._redefined:
        target = targets[code[nxt][2]][1]
        if next_target is None or next_target() is not target or vm.steps + 1 >= vm.budget or vm.stop \
                or interp._stop[0]:
            break
        motion.move_linear(target, speed)
        interp._event("MOVL", nxt)
        vm.steps += 1  # the MOVL just done; the VM counts the last one when it resumes
        hb.pc = nxt  # and resumes after it, as the last instruction executed (where a budget error is told)
        nxt += 1
    return nxt


HANDLERS: dict[int, Handler] = {int(op): _reference for op in Op}
HANDLERS[int(Op.MOVL)] = _movl


class _Cells:
    """The Python engine's memory (variables, then one cell per immediate) over the VM's variables."""

    __slots__ = ("vars", "count", "immediates")

    def __init__(self, vars_, count: int, immediates: list[float]):
        self.vars, self.count, self.immediates = vars_, count, immediates

    def __getitem__(self, cell: int) -> float:
        return self.vars[cell] if cell < self.count else self.immediates[cell - self.count]

    def __setitem__(self, cells, values) -> None:  # a variable, or TRACK's five results (a slice)
        if isinstance(cells, slice):
            if not 0 <= cells.start <= cells.stop <= self.count:
                raise IndexError(f"variables {cells.start}..{cells.stop} beyond {self.count}")
        elif not 0 <= cells < self.count:
            raise IndexError(f"variable {cells} beyond {self.count}")
        self.vars[cells] = values


class _PreparedOnUse:
    """The targets the Python engine prepares at load (FK and IK of each), prepared on first use instead, a
    block at a time: the VM only hands back the moves, and a program's targets would otherwise weigh ~15x
    the VM itself."""

    __slots__ = ("prepare_block", "constants", "done")
    BLOCK = 1024

    def __init__(self, prepare_block, constants):
        self.prepare_block, self.constants, self.done = prepare_block, constants, [None] * len(constants)

    def __getitem__(self, index: int):
        target = self.done[index]
        if target is None:
            lo = index - index % self.BLOCK
            hi = min(len(self.constants), lo + self.BLOCK)
            for i, prepared in enumerate(self.prepare_block(self.constants[lo:hi]), lo):
                if self.done[i] is None:
                    self.done[i] = prepared
            target = self.done[index]
        return target

    def __len__(self) -> int:
        return len(self.constants)


def _new_vm(program: LoadedProgram):
    ffi, lib = _rasm_vm.ffi, _rasm_vm.lib
    redefined = program.redefined()
    wide = is_wide(program)  # the records in the file's form
    records = encode_records([_for_vm(record, redefined) for record in program.code], wide)
    constants = b"".join(CONSTANT.pack(int(c.kind), *c.values) for c in program.constants)
    numbers = struct.pack(f"<{len(program.numbers)}d", *program.numbers)
    why = ffi.new("char[]", 200)
    vm = lib.rasm_vm_new(records, len(program.code), record_struct(wide).size, constants, len(program.constants),
                         numbers, len(program.numbers), program.var_count, why, len(why))
    if vm == ffi.NULL:
        raise ValueError(f"the native VM refuses the program: {ffi.string(why).decode()}")
    vm = ffi.gc(vm, lib.rasm_vm_free, size=int(vm.bytes))
    masks = c_header.cond_masks()  # read now, as the Python engine reads the table when it compiles a branch
    lib.rasm_vm_set_conditions(vm, bytes(masks + [0] * (16 - len(masks))))
    vm.slice = SLICE
    return vm


def _for_vm(record, redefined: set[int]) -> tuple:
    """The record the VM runs: an extension's (or a redefined built-in's) becomes one it hands back."""
    op = record[0]
    if op in EXTENSION_OPCODES or op in redefined:
        return (int(Op.WAIT), *record[1:])
    return record


class NativeInterpreter(Interpreter):
    """Interpreter(program, motion, io, vision, on_event, step_budget, operator_continue) on the C VM."""

    engine = "native"

    def __init__(self, program: LoadedProgram, *args, **kwargs):
        if not AVAILABLE:
            raise ValueError("the native RASM virtual machine is not built in this installation "
                             f"({NOT_BUILT_REASON}); reinstall with a C compiler, or use the Python engine")
        self._vm = _new_vm(program)
        self._closures: dict[int, Callable[[], int]] = {}
        super().__init__(program, *args, **kwargs)
        self.code = ()  # the VM runs the records; closures are made only for what it hands back

    # The Python engine's state, kept in the VM: its code for an instruction reads and writes it here.
    @property
    def flag(self) -> int:
        return self._vm.flag

    @flag.setter
    def flag(self, value: int) -> None:
        self._vm.flag = value

    @property
    def speed(self) -> Speed:
        return Speed(*self._vm.speed)

    @speed.setter
    def speed(self, value: Speed) -> None:
        self._vm.speed = [value.joint_deg_s, value.joint_accel_deg_s2, value.linear_mm_s, value.linear_accel_mm_s2]

    @property
    def stack(self) -> list[int]:
        """The return points of the calls under way (a copy)."""
        return [self._vm.stack[i] for i in range(self._vm.depth)]

    @stack.setter
    def stack(self, value: list[int]) -> None:
        if value:
            raise ValueError("the native VM's call stack starts empty")

    @property
    def vm_bytes(self) -> int:
        """The VM's one block: the program (records, constants, numbers) and its state, counted by the VM."""
        return int(self._vm.bytes)

    def _build_memory(self) -> None:
        super()._build_memory()
        v = self.program.var_count
        self.memory = _Cells(self._vm.vars, v, self.memory[v:])

    def _compile(self, pc: int, record) -> None:
        return None

    def _prepare_targets(self, constants) -> _PreparedOnUse:
        return _PreparedOnUse(self._prepare_block, constants)

    def _closure(self, pc: int) -> Callable[[], int]:
        closure = self._closures.get(pc)
        if closure is None:
            closure = self._closures[pc] = Interpreter._compile(self, pc, self.program.code[pc])
        return closure

    def request_stop(self) -> None:
        self._vm.stop = 1  # the VM ends at its next check; the base class interrupts a move or wait
        super().request_stop()

    def run(self) -> RunResult:
        vm, lib = self._vm, _rasm_vm.lib
        lib.rasm_vm_reset(vm)
        budget = self.step_budget
        vm.budget = _NO_BUDGET if budget is None else min(max(int(budget), 0), _NO_BUDGET)
        if self._stop[0]:
            vm.stop = 1
        status = lib.RASM_ERROR
        try:
            status = lib.rasm_vm_run(vm)
            while status in (lib.RASM_HANDBACK, lib.RASM_YIELD):
                if status == lib.RASM_YIELD:
                    status = lib.rasm_vm_run(vm)
                    continue
                hb = vm.hb
                status = lib.rasm_vm_resume(vm, HANDLERS[hb.op](self, hb))
            if status == lib.RASM_ERROR:
                self._explain(vm.pc, vm.error)
        except Stopped:
            vm.steps += 1
            status = lib.RASM_STOPPED
        except (_RuntimeProblem, MotionRefused, RobotFault, ValueError) as exc:
            raise self._located(vm.pc, exc) from None
        finally:
            self.instructions_executed = int(vm.steps)
        stopped = self._stop[0]
        return RunResult(int(vm.steps), status == lib.RASM_HALTED and not stopped,
                         status == lib.RASM_STOPPED or stopped, self.variables())

    def _explain(self, pc: int, error: int) -> None:
        """Raise the Python engine's error for the instruction the VM stopped at."""
        lib = _rasm_vm.lib
        if error == lib.RASM_ERR_BUDGET:
            raise budget_used_up(self.step_budget)
        if error != lib.RASM_ERR_BAD_PC:
            Interpreter._compile(self, pc, self.program.code[pc])()  # overflow, call depth, RET: raises
        raise _EngineMismatch(f"the native VM stopped at instruction {pc} with error {error}, "
                              "and the Python engine's code for it does not fail")

    def variables(self) -> dict[str, float]:
        values = _rasm_vm.ffi.unpack(self._vm.vars, self.program.var_count)
        return {self.program.var_name(i): values[i] for i in range(self.program.var_count)}


class _EngineMismatch(AssertionError):
    """A defect: the two engines disagree. Not caught as a program error."""
