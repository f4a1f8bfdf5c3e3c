"""The RASM instruction set: the one table the grammar's users, assembler, binary format,
disassembler and interpreter all read.

Every instruction is one fixed-width record of 8 bytes (little-endian):

    opcode u8 | mode u8 | x u16 | y u16 | z u16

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
MAX_U16 = 0xFFFF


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
    INT = 2  # a small integer inline (int16, two's complement in the u16 field)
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

# Operand roles, as written in source order. The field says where the operand is encoded.
TARGET = "target"  # a named target or a J(...)/P(...) literal -> constant pool index
VALUE = "value"  # a variable or a number -> Kind + slot/int/pool index
DEST = "dest"  # a variable written by the instruction -> slot
LABEL = "label"  # a label or @pc -> program counter
SPEEDS = "speeds"  # four numbers or * -> constant pool index (SPEED kind)
SIGNAL = "signal"  # a signal number or name -> x


@dataclass(frozen=True)
class OpSpec:
    op: Op
    operands: tuple[tuple[str, str], ...]  # (role, field) in source order
    optional: int  # how many trailing operands may be left out
    summary: str
    ends_flow: bool = False  # no fall-through to the next instruction
    is_motion: bool = False  # on_event fires after it

    @property
    def mnemonic(self) -> str:
        return self.op.name


def _spec(op, operands=(), optional=0, summary="", **kw) -> OpSpec:
    return OpSpec(op, tuple(operands), optional, summary, **kw)


# Operand lists for ops with variants (GRIP, IO, TRACK) are completed by the assembler's keyword handling.
SPECS: dict[Op, OpSpec] = {s.op: s for s in (
    _spec(Op.HALT, summary="end the program", ends_flow=True),
    _spec(Op.MOVJ, [(TARGET, "x")], summary="joint move to a target", is_motion=True),
    _spec(Op.MOVL, [(TARGET, "x")], summary="straight-line move of the tool to a target", is_motion=True),
    _spec(Op.MOVC, [(TARGET, "x"), (TARGET, "y")], summary="circular move through a via point to an end point",
          is_motion=True),
    _spec(Op.SPEED, [(SPEEDS, "x")], summary="set joint speed, joint acceleration, linear speed, linear acceleration"),
    _spec(Op.GRIP, [(VALUE, "y")], summary="gripper: OPEN, CLOSE or an angle in degrees", is_motion=True),
    _spec(Op.WAIT, [(VALUE, "y")], summary="wait milliseconds; 0 or less waits for the operator"),
    _spec(Op.MOV, [(DEST, "x"), (VALUE, "y")], summary="dest = a"),
    _spec(Op.ADD, [(DEST, "x"), (VALUE, "y"), (VALUE, "z")], summary="dest = a + b"),
    _spec(Op.SUB, [(DEST, "x"), (VALUE, "y"), (VALUE, "z")], summary="dest = a - b"),
    _spec(Op.MUL, [(DEST, "x"), (VALUE, "y"), (VALUE, "z")], summary="dest = a * b"),
    _spec(Op.CMP, [(VALUE, "y"), (VALUE, "z")], summary="compare a with b for the next B<cond>"),
    _spec(Op.B, [(LABEL, "x")], summary="branch if the condition holds (B = BAL: always)"),
    _spec(Op.CALL, [(LABEL, "x")], summary="call a subprogram; RET comes back"),
    _spec(Op.RET, summary="return from a subprogram", ends_flow=True),
    _spec(Op.IO, [(SIGNAL, "x"), (VALUE, "y"), (VALUE, "z")], optional=1,
          summary="IO SET signal, value | IO WAIT input, value[, timeout_ms]"),
    _spec(Op.TRACK, [(DEST, "x"), (VALUE, "y")], optional=1,
          summary="TRACK FIND colour, var | TRACK FOLLOW colour, var, ms"),
)}
assert len(SPECS) == 17 and all(op in SPECS for op in Op)

# Mnemonics as written: every opcode name, plus B<cond> spelled as ARM does.
BRANCH_MNEMONICS = {"B": Cond.AL, **{"B" + c.name: c for c in Cond}}
# Structured sugar the assembler lowers to CMP/B (and MOV/SUB for counted loops).
SUGAR = ("IF", "ELSE", "ENDIF", "LOOP", "ENDLOOP")
# Comparison operators of IF, and the condition that skips the IF body (the inverse).
COMPARISONS = {"==": Cond.EQ, "!=": Cond.NE, "<": Cond.LT, "<=": Cond.LE, ">": Cond.GT, ">=": Cond.GE}
INVERSE = {Cond.EQ: Cond.NE, Cond.NE: Cond.EQ, Cond.LT: Cond.GE, Cond.GE: Cond.LT,
           Cond.GT: Cond.LE, Cond.LE: Cond.GT}
DIRECTIVES = (".target", ".var", ".sub", ".endsub", ".line", ".nodebug", ".source")
# Operand positions never hold a mnemonic, so only GRIP's keywords cannot name a variable or target.
RESERVED = frozenset({"OPEN", "CLOSE"})

INT16_MIN, INT16_MAX = -32768, 32767
CALL_DEPTH_LIMIT = 64


def mode_byte(variant: int, kind_y: Kind = Kind.NONE, kind_z: Kind = Kind.NONE) -> int:
    return ((variant & 0xF) << 4) | (int(kind_z) << 2) | int(kind_y)


def split_mode(mode: int) -> tuple[int, Kind, Kind]:
    return mode >> 4, Kind(mode & 3), Kind((mode >> 2) & 3)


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
