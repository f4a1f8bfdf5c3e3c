"""The RASM instruction set: the one table the grammar's users, assembler, binary format,
disassembler and interpreter all read.

Every instruction is one fixed-width record (little-endian), of 8 bytes:

    opcode u8 | mode u8 | x u16 | y u16 | z u16

or, in a wide program (one whose counts or fields do not fit 16 bits: more than 65 536 instructions,
constants or numbers), of 16 bytes with the same fields in 32 bits:

    opcode u8 | mode u8 | 2 zero bytes | x u32 | y u32 | z u32

`mode`'s low nibble holds the kind of the two value operands (bits 0-1: y, bits 2-3: z); its high
nibble holds the variant (a branch condition, GRIP OPEN/CLOSE, IO SET/WAIT, TRACK FIND/FOLLOW + colour).
`x` is a variable slot, constant-pool index, signal number or program counter, as the opcode says.
"""
from __future__ import annotations

import struct
from dataclasses import dataclass
from enum import IntEnum

FORMAT_VERSION = 1
MAGIC = b"RASM"
RECORD = struct.Struct("<BBHHH")  # opcode, mode, x, y, z
WIDE_RECORD = struct.Struct("<BBxxIII")  # opcode, mode, (zero), x, y, z
MAX_U16 = 0xFFFF
MAX_U32 = 0xFFFFFFFF
NARROW_COUNT_LIMIT = MAX_U16 + 1  # instructions, constants, numbers a narrow program holds
MAX_VARIABLES = MAX_U16 + 1  # in either form: no bytes back the variable count, so it is bounded here


def record_struct(wide: bool) -> struct.Struct:
    return WIDE_RECORD if wide else RECORD


def needs_wide(code, constants: int, numbers: int) -> bool:
    """Whether a program's records must be wide: a count beyond the narrow form's, or a field beyond 16 bits."""
    if len(code) > NARROW_COUNT_LIMIT or constants > NARROW_COUNT_LIMIT or numbers > NARROW_COUNT_LIMIT:
        return True
    return any(x > MAX_U16 or y > MAX_U16 or z > MAX_U16 for _op, _mode, x, y, z in code)


class Op(IntEnum):
    HALT = 0
    MOVJ = 1
    MOVL = 2
    MOVC = 3
    SPEED = 4
    GRIP = 5
    WAIT = 6
    MOV = 7
    ADD = 8
    SUB = 9
    MUL = 10
    CMP = 11
    B = 12
    CALL = 13
    RET = 14
    IO = 15
    TRACK = 16


class Kind(IntEnum):
    """How a value operand (y or z) is stored."""

    NONE = 0
    VAR = 1  # a variable slot
    INT = 2  # a small integer inline (int16, two's complement in the field's low 16 bits; a wide field's high
    #          16 bits are zero)
    NUM = 3  # an index into the number pool (float64)


class Cond(IntEnum):
    """Branch conditions on the flag that CMP (and IO WAIT, TRACK) set: sign of a - b."""

    AL = 0
    EQ = 1
    NE = 2
    LT = 3
    LE = 4
    GT = 5
    GE = 6


class ConstKind(IntEnum):
    """Entries of the constant pool: 24 bytes each (kind u8, 3 pad bytes, five float32)."""

    JOINTS = 1  # five joint angles, deg
    POSE = 2  # x, y, z (mm), pitch, roll (deg)
    SPEED = 3  # joint deg/s, joint deg/s^2, linear mm/s, linear mm/s^2, unused; NaN = keep


class GripMode(IntEnum):
    VALUE = 0
    OPEN = 1
    CLOSE = 2


class IOMode(IntEnum):
    SET = 0
    WAIT = 1


# TRACK's variant: bit 0 = FOLLOW, bits 1-3 = colour index
TRACK_FOLLOW_BIT = 1
COLORS = ("red", "green", "blue")
# TRACK base writes five consecutive variables: base (1 found / 0 not), then these fields.
TRACK_FIELDS = ("x", "y", "area", "centred")

# Signals (runtime.robot's numbers) and the names RASM accepts for them.
SIGNAL_NAMES = {"GRIPPER": 0, "LED": 1, "BUZZER": 2, **{f"IN{i}": 8 + i for i in range(8)}}
OUTPUT_SIGNALS = (0, 1, 2)
INPUT_SIGNALS = tuple(range(8, 16))

# Operand roles: what an operand is in the source, and so how each tool reads, encodes, checks and prints it.
TARGET = "target"  # a named target or a J(...)/P(...) literal -> constant pool index
SPEEDS = "speeds"  # four numbers or * -> constant pool index (SPEED kind)
VALUE = "value"  # a variable or a number -> Kind in the mode + slot/int/pool index
ANGLE = "angle"  # a value, in degrees within the gripper's range when it is a number
LEVEL = "level"  # a value for a signal (IO), within the signal's range when it is a number
DEST = "dest"  # a variable written by the instruction -> slot
RESULTS = "results"  # TRACK's five consecutive variables (v, v.x, v.y, v.area, v.centred) -> first slot
LABEL = "label"  # a label or @pc -> program counter
OUTPUT = "output"  # an output signal's number or name -> x
INPUT = "input"  # an input signal's number or name -> x
COLOUR = "colour"  # red, green or blue -> the variant's high bits
VALUE_ROLES = frozenset({VALUE, ANGLE, LEVEL})  # stored as a Kind (mode) plus the y or z field


@dataclass(frozen=True)
class OperandSpec:
    role: str
    field: str  # where it is encoded: "x", "y", "z" or "variant" (shifted left by `shift`)
    what: str  # how messages name it: "expected one duration, ..."
    count: int = 1  # source operands it takes (SPEED's four numbers are one constant)
    optional: bool = False
    shift: int = 0


@dataclass(frozen=True)
class Form:
    """One way to write an opcode: its keyword (GRIP OPEN, IO SET, TRACK FIND) or its mnemonic (BEQ),
    the variant it stores and its operands in source order. A keyword and the first operand share
    the first source operand: `IO SET LED, 1`, `TRACK FIND red, obj`."""

    keyword: str | None = None
    variant: int = 0
    operands: tuple[OperandSpec, ...] = ()
    names: tuple[str, ...] = ()  # mnemonics, if not the opcode's name; the first is the one printed
    ends_flow: bool = False  # no fall-through to the next instruction


@dataclass(frozen=True)
class OpSpec:
    op: int  # an Op for the built-ins; an extension's opcode (runtime.rasm.extensions) otherwise
    forms: tuple[Form, ...]
    usage: str  # "GRIP takes OPEN, CLOSE or an angle"
    summary: str
    is_motion: bool = False  # on_event fires after it
    accumulate: bool = False  # two operands `dest, b` mean `dest, dest, b`
    reads_first: bool = False  # the value is resolved before the destination: `MOV b, a` numbers a first
    name: str = ""  # an extension's mnemonic (a built-in's is its Op's name)
    extension: str = ""  # the extension that declares it ("" for a built-in)

    @property
    def mnemonic(self) -> str:
        return self.name or Op(self.op).name

    @property
    def operands(self) -> tuple[tuple[str, str], ...]:
        """(role, field) of the first form's operands, in source order."""
        return tuple((o.role, o.field) for o in self.forms[0].operands)

    def form_of(self, variant: int) -> Form | None:
        """The form a record's variant stands for (the bits an operand such as TRACK's colour holds aside)."""
        for form in self.forms:
            shifts = [o.shift for o in form.operands if o.field == "variant"]
            if (variant & ((1 << min(shifts)) - 1) if shifts else variant) == form.variant:
                return form
        return None


def _arg(role: str, field: str, what: str, **kw) -> OperandSpec:
    return OperandSpec(role, field, what, **kw)


_TARGET_X = _arg(TARGET, "x", "target")
_DEST_X = _arg(DEST, "x", "variable")
_LABEL_X = _arg(LABEL, "x", "label")
_COLOUR = _arg(COLOUR, "variant", "colour", shift=1)  # bit 0 is FIND/FOLLOW
_ARITH = (_DEST_X, _arg(VALUE, "y", "value"), _arg(VALUE, "z", "value"))
_ARITH_USAGE = "dest, a, b (or dest, b for dest = dest op b)"

SPECS: dict[Op, OpSpec] = {s.op: s for s in (
    OpSpec(Op.HALT, (Form(ends_flow=True),), "no operands", "end the program"),
    OpSpec(Op.MOVJ, (Form(operands=(_TARGET_X,)),), "one target", "joint move to a target", is_motion=True),
    OpSpec(Op.MOVL, (Form(operands=(_TARGET_X,)),), "one target", "straight-line move of the tool to a target",
           is_motion=True),
    OpSpec(Op.MOVC, (Form(operands=(_TARGET_X, _arg(TARGET, "y", "target"))),), "two targets: via, end",
           "circular move through a via point to an end point", is_motion=True),
    OpSpec(Op.SPEED, (Form(operands=(_arg(SPEEDS, "x", "speed", count=4),)),),
           "four values: joint deg/s, joint deg/s^2, linear mm/s, linear mm/s^2 (* keeps one)",
           "set joint speed, joint acceleration, linear speed, linear acceleration"),
    OpSpec(Op.GRIP, (Form("OPEN", GripMode.OPEN), Form("CLOSE", GripMode.CLOSE),
                     Form(None, GripMode.VALUE, (_arg(ANGLE, "y", "gripper setting"),))),
           "OPEN, CLOSE or an angle", "gripper: OPEN, CLOSE or an angle in degrees", is_motion=True),
    OpSpec(Op.WAIT, (Form(operands=(_arg(VALUE, "y", "duration"),)),), "one duration in milliseconds",
           "wait milliseconds; 0 or less waits for the operator"),
    OpSpec(Op.MOV, (Form(operands=_ARITH[:2]),), "dest, value", "dest = a", reads_first=True),
    OpSpec(Op.ADD, (Form(operands=_ARITH),), _ARITH_USAGE, "dest = a + b", accumulate=True),
    OpSpec(Op.SUB, (Form(operands=_ARITH),), _ARITH_USAGE, "dest = a - b", accumulate=True),
    OpSpec(Op.MUL, (Form(operands=_ARITH),), _ARITH_USAGE, "dest = a * b", accumulate=True),
    OpSpec(Op.CMP, (Form(operands=_ARITH[1:]),), "two values", "compare a with b for the next B<cond>"),
    OpSpec(Op.B, tuple(Form(variant=c, operands=(_LABEL_X,), names=("B", "BAL") if c is Cond.AL else ("B" + c.name,),
                            ends_flow=c is Cond.AL) for c in Cond),
           "one label", "branch if the condition holds (B = BAL: always)"),
    OpSpec(Op.CALL, (Form(operands=(_LABEL_X,)),), "one label", "call a subprogram; RET comes back"),
    OpSpec(Op.RET, (Form(ends_flow=True),), "no operands", "return from a subprogram"),
    OpSpec(Op.IO, (Form("SET", IOMode.SET, (_arg(OUTPUT, "x", "signal"), _arg(LEVEL, "y", "value"))),
                   Form("WAIT", IOMode.WAIT, (_arg(INPUT, "x", "signal"), _arg(LEVEL, "y", "value"),
                                              _arg(VALUE, "z", "value", optional=True)))),
           "SET signal, value or WAIT input, value[, timeout_ms]",
           "IO SET signal, value | IO WAIT input, value[, timeout_ms]"),
    OpSpec(Op.TRACK, (Form("FIND", 0, (_COLOUR, _arg(RESULTS, "x", "variable"))),
                      Form("FOLLOW", TRACK_FOLLOW_BIT, (_COLOUR, _arg(RESULTS, "x", "variable"),
                                                        _arg(VALUE, "y", "duration")))),
           "FIND colour, var or FOLLOW colour, var, ms", "TRACK FIND colour, var | TRACK FOLLOW colour, var, ms"),
)}
assert len(SPECS) == 17 and all(op in SPECS for op in Op)

# Every mnemonic as written -> its opcode and the forms it may take (BEQ: B's EQ form; GRIP: all three).
def _mnemonics() -> dict[str, tuple[OpSpec, tuple[Form, ...]]]:
    table: dict[str, tuple[OpSpec, tuple[Form, ...]]] = {}
    for spec in SPECS.values():
        for form in spec.forms:
            for name in form.names or (spec.mnemonic,):
                table[name] = (spec, table.get(name, (spec, ()))[1] + (form,))
    return table


MNEMONICS = _mnemonics()
BRANCH_MNEMONICS = {name: Cond(forms[0].variant) for name, (spec, forms) in MNEMONICS.items() if spec.op is Op.B}


def mnemonic_of(op: int, form: Form) -> str:
    return form.names[0] if form.names else SPECS[op].mnemonic


# Opcodes 0..127 are the built-ins' (and future built-ins'); extensions take 128..255.
EXTENSION_OPCODES = range(128, 256)
BUILTIN_SPECS = dict(SPECS)  # SPECS and MNEMONICS also hold the active extensions' instructions


def add_extension_specs(specs: list[OpSpec]) -> None:
    """Make extension instructions known to every tool (runtime.rasm.extensions calls this)."""
    for spec in specs:
        SPECS[spec.op] = spec
    MNEMONICS.clear()
    MNEMONICS.update(_mnemonics())


def remove_extension_specs(opcodes) -> None:
    for op in opcodes:
        SPECS.pop(op, None)
    MNEMONICS.clear()
    MNEMONICS.update(_mnemonics())


# Structured sugar the assembler lowers to CMP/B (and MOV/SUB for counted loops).
SUGAR = ("IF", "ELSE", "ENDIF", "LOOP", "ENDLOOP")
# Comparison operators of IF, and the condition that skips the IF body (the inverse).
COMPARISONS = {"==": Cond.EQ, "!=": Cond.NE, "<": Cond.LT, "<=": Cond.LE, ">": Cond.GT, ">=": Cond.GE}
INVERSE = {Cond.EQ: Cond.NE, Cond.NE: Cond.EQ, Cond.LT: Cond.GE, Cond.GE: Cond.LT,
           Cond.GT: Cond.LE, Cond.LE: Cond.GT}
DIRECTIVES = (".target", ".var", ".sub", ".endsub", ".line", ".nodebug", ".source")
# A keyword of an opcode that also takes a plain operand in its place (GRIP OPEN / GRIP angle) cannot
# name a variable or target; the keywords of IO and TRACK stand where no name may, so they stay free.
RESERVED = frozenset(f.keyword for s in SPECS.values() if any(f.keyword is None for f in s.forms)
                     for f in s.forms if f.keyword)

INT16_MIN, INT16_MAX = -32768, 32767
CALL_DEPTH_LIMIT = 64


def mode_byte(variant: int, kind_y: Kind = Kind.NONE, kind_z: Kind = Kind.NONE) -> int:
    return ((variant & 0xF) << 4) | (int(kind_z) << 2) | int(kind_y)


def split_mode(mode: int) -> tuple[int, Kind, Kind]:
    return mode >> 4, _KINDS[mode & 3], _KINDS[(mode >> 2) & 3]


_KINDS = tuple(Kind(i) for i in range(4))  # every two-bit value is a Kind (looked up, not constructed)


def holds(cond: Cond, flag: int) -> bool:
    """Does a branch on `cond` go, given CMP's flag (-1, 0 or 1)?"""
    return CONDITION_TESTS[cond](flag)


CONDITION_TESTS = {
    Cond.AL: lambda f: True,
    Cond.EQ: lambda f: f == 0,
    Cond.NE: lambda f: f != 0,
    Cond.LT: lambda f: f < 0,
    Cond.LE: lambda f: f <= 0,
    Cond.GT: lambda f: f > 0,
    Cond.GE: lambda f: f >= 0,
}
