"""The .rbin format: header, fixed-width instruction records, constant pool, number pool, debug section.

    offset size  field
    0      4     magic "RASM"
    4      2     format version (u16)
    6      2     flags (u16): bit 0 debug section present, bit 1 line numbers are u32 (else u16),
                 bit 2 extension section present, bit 3 wide records (16 bytes, x y z u32)
    8      8     robot fingerprint (robot_description.load().fingerprint)
    16     4     instruction count n (u32)
    20     4     constant count k (u32)
    24     4     number count m (u32)
    28     4     variable count v (u32)
    32     4     size d of the sections after the pools (u32): extensions, then debug
    36     4     CRC32 of bytes 0..35 and of the whole body
    40     8n    instructions: opcode u8, mode u8, x u16, y u16, z u16
                 (wide, 16n: opcode u8, mode u8, 2 zero bytes, x u32, y u32, z u32)
           24k   constants: kind u8, 3 zero bytes, five float32
           8m    numbers: float64
           d     extensions (if bit 2): count u8, then per extension its name, version, count u8 and
                 (opcode u8, mnemonic) of each instruction the program uses (new ones and redefined built-ins);
                 debug: source name, a line per instruction, variable names, constant names, labels

All integers are little-endian. The loader verifies everything before a program may run.
"""
from __future__ import annotations

import math
import struct
import zlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np

from robot_description import RobotModel

from ..cliutil import read_capped
from ..errors import EXIT_USAGE, UserError
from ..motion.checks import within_limits
from . import isa
from .isa import ConstKind, Kind

HEADER = struct.Struct("<4sHH8sIIIIII")
HEADER_SIZE = HEADER.size  # 40
CONSTANT = struct.Struct("<B3x5f")
NUMBER = struct.Struct("<d")
FLAG_DEBUG = 1
FLAG_WIDE_LINES = 2
FLAG_EXTENSIONS = 4
FLAG_WIDE_RECORDS = 8  # set exactly when the program needs it (isa.needs_wide): one program, one binary
FLAGS = FLAG_DEBUG | FLAG_WIDE_LINES | FLAG_EXTENSIONS | FLAG_WIDE_RECORDS
# RASM sources and binaries: a million-move drawing is about 85 MB of source and 50 MB of binary (with
# every target distinct and named); a bound, so that /dev/zero or a stray huge file is refused, not read.
MAX_FILE_BYTES = 256 * 1024 * 1024


_F32_VALUES = struct.Struct("<5f")  # a constant's five values as stored: packing rounds them to float32


@dataclass(frozen=True)
class Constant:
    kind: ConstKind
    values: tuple[float, ...]  # five values, already rounded to float32

    @classmethod
    def rounded(cls, kind: ConstKind, values) -> "Constant":
        """A constant of these five values rounded to float32, as the binary stores them."""
        return cls(kind, _F32_VALUES.unpack(_F32_VALUES.pack(*values)))

    def key(self) -> tuple[int, bytes]:
        """Its stored bits: constants are pooled by them (so J(0, ...) and J(-0, ...) stay two)."""
        return int(self.kind), _F32_VALUES.pack(*self.values)


@dataclass
class DebugInfo:
    source: str = ""
    lines: list[int] = field(default_factory=list)  # source line of each instruction
    var_names: list[str] = field(default_factory=list)
    const_names: list[str] = field(default_factory=list)  # "" for a literal written inline
    labels: list[tuple[int, str]] = field(default_factory=list)  # (pc, name) in definition order


@dataclass(frozen=True)
class ExtensionUse:
    """An extension a program needs: its name, version and the (opcode, mnemonic) of what it uses of it."""

    name: str
    version: str
    instructions: tuple[tuple[int, str], ...]

    @property
    def label(self) -> str:
        return f"extension '{self.name}' {self.version}"


@dataclass
class Program:
    """A whole program as the assembler builds it and the loader reads it."""

    fingerprint: bytes
    code: list[tuple[int, int, int, int, int]]  # (opcode, mode, x, y, z)
    constants: list[Constant]
    numbers: list[float]
    var_count: int
    debug: DebugInfo | None = None
    extensions: list[ExtensionUse] = field(default_factory=list)

    def redefined(self) -> set[int]:
        """The built-in opcodes whose handler an extension this program records replaces."""
        return {op for use in self.extensions for op, _name in use.instructions if op not in isa.EXTENSION_OPCODES}


@dataclass
class LoadedProgram(Program):
    """A program that passed every check of the loader, bound to the robot it was loaded for."""

    model: RobotModel | None = None
    size_bytes: int = 0

    def line_of(self, pc: int) -> int | None:
        if self.debug is None or not (0 <= pc < len(self.debug.lines)):
            return None
        return self.debug.lines[pc]

    def var_name(self, slot: int) -> str:
        if self.debug is not None and slot < len(self.debug.var_names):
            return self.debug.var_names[slot]
        return f"v{slot}"

    @property
    def source(self) -> str | None:
        return self.debug.source if self.debug and self.debug.source else None


def round_f32(value: float) -> float:
    return float(np.float32(value))


# ---------------------------------------------------------------- writing

def is_wide(program: Program) -> bool:
    return isa.needs_wide(program.code, len(program.constants), len(program.numbers))


def encode_records(code, wide: bool) -> bytes:
    pack = isa.record_struct(wide).pack
    return b"".join([pack(*record) for record in code])


def encode(program: Program) -> bytes:
    wide = is_wide(program)
    body = bytearray(encode_records(program.code, wide))
    for const in program.constants:
        body += CONSTANT.pack(int(const.kind), *const.values)
    for number in program.numbers:
        body += NUMBER.pack(number)
    flags = FLAG_WIDE_RECORDS if wide else 0
    debug = b""
    if program.extensions:
        flags |= FLAG_EXTENSIONS
        debug += _encode_extensions(program.extensions)
    if program.debug is not None:
        wide = any(line > isa.MAX_U16 for line in program.debug.lines)
        flags |= FLAG_DEBUG | (FLAG_WIDE_LINES if wide else 0)
        debug += _encode_debug(program.debug, wide)
    body += debug
    head = HEADER.pack(isa.MAGIC, isa.FORMAT_VERSION, flags, program.fingerprint, len(program.code),
                       len(program.constants), len(program.numbers), program.var_count, len(debug), 0)
    crc = zlib.crc32(body, zlib.crc32(head[:36]))
    return head[:36] + struct.pack("<I", crc) + bytes(body)


def _name(text: str) -> bytes:
    raw = text.encode("utf-8")
    if len(raw) > 255:
        raise ValueError(f"name longer than 255 bytes: {text[:40]}...")
    return bytes([len(raw)]) + raw


def _encode_extensions(uses: list[ExtensionUse]) -> bytes:
    out = bytearray([len(uses)])
    for use in uses:
        out += _name(use.name) + _name(use.version) + bytes([len(use.instructions)])
        for op, mnemonic in use.instructions:
            out += bytes([op]) + _name(mnemonic)
    return bytes(out)


def _encode_debug(debug: DebugInfo, wide: bool) -> bytes:
    out = bytearray(_name(debug.source))
    out += struct.pack(f"<{len(debug.lines)}{'I' if wide else 'H'}", *debug.lines)
    for name in debug.var_names:
        out += _name(name)
    for name in debug.const_names:
        out += _name(name)
    out += struct.pack("<I", len(debug.labels))
    for pc, name in debug.labels:
        out += struct.pack("<I", pc) + _name(name)
    return bytes(out)


# ---------------------------------------------------------------- reading

def load_program(data: bytes | str | Path, model: RobotModel) -> LoadedProgram:
    """Read and verify a binary (bytes or a path). Raises UserError with one line saying what is wrong."""
    where = None
    if isinstance(data, (str, Path)):
        where = str(data)
        try:
            data = read_capped(data, "a RASM binary", MAX_FILE_BYTES)
        except OSError as exc:
            raise UserError(f"cannot read program: {exc.strerror or exc}", file=where) from None
    try:
        return _load(bytes(data), model)
    except _Bad as exc:
        raise UserError(str(exc), file=where, exit_code=EXIT_USAGE) from None


def _looks_like_text(data: bytes) -> bool:
    head = data[:256]
    return bool(head) and all(b in b"\t\n\r" or 32 <= b < 127 for b in head)


class _Bad(Exception):
    pass


def stored_fingerprint(data: bytes) -> bytes | None:
    """The robot fingerprint in a binary's header (unverified), or None if it is not a RASM binary."""
    if len(data) < HEADER_SIZE or data[:len(isa.MAGIC)] != isa.MAGIC:
        return None
    return HEADER.unpack_from(data)[3]


def _load(data: bytes, model: RobotModel) -> LoadedProgram:
    if len(data) < HEADER_SIZE:
        if data[:4] != isa.MAGIC[:len(data[:4])]:
            raise _Bad("not a RASM binary (bad magic)")
        raise _Bad(f"truncated: {len(data)} bytes, the header alone takes {HEADER_SIZE}")
    magic, version, flags, fingerprint, n, k, m, v, d, crc = HEADER.unpack_from(data)
    if magic != isa.MAGIC:
        hint = ""
        if _looks_like_text(data):
            hint = ("; it is JSON (a trace or a target list?), not a program" if data.lstrip()[:1] in (b"{", b"[")
                    else "; it looks like RASM source: assemble it with `rasm asm`")
        raise _Bad(f"not a RASM binary (bad magic){hint}")
    if version != isa.FORMAT_VERSION:
        raise _Bad(f"format version {version}, this runtime reads version {isa.FORMAT_VERSION}: "
                   "re-assemble the program with this rasm")
    record = isa.record_struct(bool(flags & FLAG_WIDE_RECORDS))
    expected = HEADER_SIZE + record.size * n + CONSTANT.size * k + NUMBER.size * m + d
    if len(data) < expected:
        raise _Bad(f"truncated: {len(data)} bytes, the header announces {expected}")
    if len(data) > expected:
        raise _Bad(f"corrupt: {len(data) - expected} unexpected bytes after the end of the program")
    if zlib.crc32(data[HEADER_SIZE:], zlib.crc32(data[:36])) != crc:
        raise _Bad("checksum mismatch: the file is corrupt")
    if flags & ~FLAGS or (d > 0) != bool(flags & (FLAG_DEBUG | FLAG_EXTENSIONS)):
        raise _Bad(f"corrupt: bad flags {flags:#x}")
    if v > isa.MAX_VARIABLES:  # no bytes back this count, so it must be bounded here
        raise _Bad(f"corrupt: {v} variables, the format holds {isa.MAX_VARIABLES}")
    if fingerprint != model.fingerprint:
        raise _Bad(f"assembled for robot {fingerprint.hex()}, this robot is {model.name} {model.fingerprint.hex()}: "
                   "re-assemble the program for this robot")
    off = HEADER_SIZE
    code = _decode_records(data, off, n, bool(flags & FLAG_WIDE_RECORDS), k, m)
    off += record.size * n
    constants = []
    for i in range(k):
        kind, *values = CONSTANT.unpack_from(data, off + CONSTANT.size * i)
        const_kind = ConstKind._value2member_map_.get(kind)
        if const_kind is None:
            raise _Bad(f"corrupt: constant {i} has unknown kind {kind}")
        constants.append(Constant(const_kind, tuple(values)))
    off += CONSTANT.size * k
    numbers = [NUMBER.unpack_from(data, off + 8 * i)[0] for i in range(m)]
    off += 8 * m
    uses: list[ExtensionUse] = []
    if flags & FLAG_EXTENSIONS:
        reader = _Reader(data[off:], "extension")
        uses = _decode_extensions(reader)
        off += reader.off
    debug = _decode_debug(data[off:], n, v, k, bool(flags & FLAG_WIDE_LINES)) if flags & FLAG_DEBUG else None
    if not flags & FLAG_DEBUG and off != len(data):
        raise _Bad("corrupt: unexpected bytes at the end of the extension section")
    program = LoadedProgram(fingerprint, code, constants, numbers, v, debug, uses, model=model, size_bytes=len(data))
    _check_extensions(program)
    _verify(program, model)
    return program


def _decode_records(data: bytes, off: int, n: int, wide: bool, k: int, m: int) -> list[tuple[int, ...]]:
    """The n records at off; the form must be the one the program needs (isa.needs_wide), a wide one's
    padding zero."""
    record = isa.record_struct(wide)
    code = list(record.iter_unpack(memoryview(data)[off:off + record.size * n]))
    counts = {"instructions": n, "constants": k, "numbers": m}
    beyond = next((what for what, count in counts.items() if count > isa.NARROW_COUNT_LIMIT), None)
    if not wide and beyond:
        raise _Bad(f"corrupt: {counts[beyond]} {beyond} in narrow records, which hold at most "
                   f"{isa.NARROW_COUNT_LIMIT}")
    if wide:
        if not beyond and not isa.needs_wide(code, k, m):
            raise _Bad("corrupt: wide records for a program that narrow ones hold")
        rows = np.frombuffer(data, dtype=np.uint8, count=record.size * n, offset=off).reshape(n, record.size)
        padded = np.flatnonzero(rows[:, 2:4].any(axis=1))
        if padded.size:
            raise _Bad(f"corrupt: instruction {padded[0]}: the zero bytes of a wide record are set")
    return code


class _Reader:
    def __init__(self, data: bytes, section: str = "debug"):
        self.data, self.off, self.section = data, 0, section

    def take(self, size: int) -> bytes:
        if self.off + size > len(self.data):
            raise _Bad(f"corrupt: the {self.section} section is cut short")
        chunk = self.data[self.off:self.off + size]
        self.off += size
        return chunk

    def name(self) -> str:
        size = self.take(1)[0]
        try:
            return self.take(size).decode("utf-8")
        except UnicodeDecodeError:
            raise _Bad(f"corrupt: a name in the {self.section} section is not UTF-8") from None


def _decode_extensions(r: _Reader) -> list[ExtensionUse]:
    uses = []
    for _ in range(r.take(1)[0]):
        name, version = r.name(), r.name()
        uses.append(ExtensionUse(name, version, tuple((r.take(1)[0], r.name()) for _ in range(r.take(1)[0]))))
    if not uses:
        raise _Bad("corrupt: an empty extension section")
    return uses


def _check_extensions(p: LoadedProgram) -> None:
    """Every extension the program records is loaded, in the same version, with the same instructions;
    every extension opcode of the program is one of them."""
    from . import extensions
    recorded: dict[int, ExtensionUse] = {}
    for use in p.extensions:
        ext = extensions.find(use.name)
        if ext is None:
            raise _Bad(f"the program needs {use.label}, which is not loaded here: install it, "
                       "or load its module with --ext MODULE")
        if ext.version != use.version:
            raise _Bad(f"the program needs {use.label}, and version {ext.version} is loaded here: "
                       "re-assemble the program with this version, or load the one it was assembled with")
        for op, mnemonic in use.instructions:
            owner = extensions.instruction_of(op)
            if owner is None or owner[0] is not ext or owner[1].mnemonic.upper() != mnemonic:
                raise _Bad(f"the program needs {mnemonic} (opcode {op}) of {use.label}, which the loaded "
                           "extension of that name and version does not declare: re-assemble the program")
            recorded[op] = use
    for pc, (op, *_rest) in enumerate(p.code):
        if op in isa.EXTENSION_OPCODES and op not in recorded:
            raise _Bad(f"corrupt: instruction {pc}: extension opcode {op} that no recorded extension declares")


def _decode_debug(data: bytes, n: int, v: int, k: int, wide: bool) -> DebugInfo:
    r = _Reader(data)
    source = r.name()
    fmt = f"<{n}{'I' if wide else 'H'}"
    lines = list(struct.unpack(fmt, r.take(struct.calcsize(fmt))))
    var_names = [r.name() for _ in range(v)]
    const_names = [r.name() for _ in range(k)]
    (count,) = struct.unpack("<I", r.take(4))
    labels = []
    for _ in range(count):
        (pc,) = struct.unpack("<I", r.take(4))
        if pc > n:
            raise _Bad(f"corrupt: label at {pc} beyond the {n} instructions")
        labels.append((pc, r.name()))
    if r.off != len(data):
        raise _Bad("corrupt: unexpected bytes at the end of the debug section")
    return DebugInfo(source, lines, var_names, const_names, labels)


def _verify(p: LoadedProgram, model: RobotModel) -> None:
    """Every operand in range and of the right kind, every constant sane: nothing the interpreter must re-check."""
    if not p.code:
        raise _Bad("corrupt: the program has no instructions")
    outside = _joint_constants_outside(p.constants, model)
    for i, c in enumerate(p.constants):
        values = c.values
        if c.kind is ConstKind.SPEED:
            if any(not math.isnan(x) and not (math.isfinite(x) and x > 0) for x in values[:4]) or values[4] != 0:
                raise _Bad(f"corrupt: speed constant {i} is not positive")
        elif not all(math.isfinite(x) for x in values):
            raise _Bad(f"corrupt: constant {i} is not finite")
        elif i in outside and model.limit_violations(values):
            raise _Bad(f"constant {i} outside the joint limits: {'; '.join(model.limit_violations(values))}")
    if not all(math.isfinite(x) for x in p.numbers):
        raise _Bad("corrupt: a number is not finite")
    checkers: dict[tuple[int, int], Callable] = {}  # one per opcode and mode
    for pc, (op, mode, x, y, z) in enumerate(p.code):
        check = checkers.get((op, mode))
        if check is None:
            check = checkers[(op, mode)] = _record_checker(op, mode)
        problem = check(p, x, y, z)
        if problem:
            raise _Bad(f"corrupt: instruction {pc}: {problem}")


def _joint_constants_outside(constants, model: RobotModel) -> set[int]:
    """The joint constants outside the limits by one array test (Joint.within_limits' tolerance, NaN
    outside too); only these are worded one by one."""
    rows = [i for i, c in enumerate(constants) if c.kind is ConstKind.JOINTS]
    if not rows:
        return set()
    inside = within_limits(model, np.array([constants[i].values for i in rows], dtype=np.float64))
    return {rows[k] for k in np.flatnonzero(~inside).tolist()}


def _record_checker(op: int, mode: int) -> Callable[[Program, int, int, int], str | None]:
    """The check of a record of this opcode and mode: its operands, each checked by its role as the ISA table
    lists them for the record's form. What depends on the opcode and mode alone is looked up once (a long
    program has a hundred thousand records of a few kinds)."""
    spec = isa.SPECS.get(op)
    if spec is None:
        return _always(f"unknown opcode {op}")
    variant, ky, kz = isa.split_mode(mode)
    form = spec.form_of(variant)
    if form is None:
        return _always(f"{spec.mnemonic} has a variant" if len(spec.forms) == 1
                       else f"bad {spec.mnemonic} variant {variant}")
    kinds = {"x": Kind.NONE, "y": ky, "z": kz, "variant": Kind.NONE}
    where = f"{spec.mnemonic} {form.keyword}" if form.keyword else spec.mnemonic
    checks = []
    for o in form.operands:
        if o.role not in isa.VALUE_ROLES and kinds[o.field] is not Kind.NONE:
            checks.append(None)  # a mode kind on a field that holds no value
            break
        checks.append((_CHECKS[o.role], o, o.field, kinds[o.field]))
    used = {o.field for o in form.operands}
    unused = [f for f in ("x", "y", "z") if f not in used]
    unused_kind = any(kinds[f] is not Kind.NONE for f in unused)

    def check(p: Program, x: int, y: int, z: int) -> str | None:
        fields = {"x": x, "y": y, "z": z, "variant": variant}
        for item in checks:
            if item is None:
                return "unused operand set"
            role_check, o, name, kind = item
            problem = role_check(p, o, fields[name], kind, where)
            if problem:
                return problem
        if unused_kind or any(fields[f] for f in unused):
            return "unused operand set"
        return None
    return check


def _always(problem: str) -> Callable[[Program, int, int, int], str]:
    return lambda p, x, y, z: problem


# One check per operand role: (program, operand spec, field value, its Kind, "IO SET") -> a problem or None.
def _check_value(p: Program, o: isa.OperandSpec, value: int, kind: Kind, where: str) -> str | None:
    if kind is Kind.NONE:
        return "a value operand is missing" if not o.optional else "unused operand set" if value else None
    if kind is Kind.VAR and value >= p.var_count:
        return f"variable {value} beyond {p.var_count}"
    if kind is Kind.NUM and value >= len(p.numbers):
        return f"number {value} beyond {len(p.numbers)}"
    if kind is Kind.INT and value > isa.MAX_U16:
        return f"an inline integer {value:#x} beyond 16 bits"
    return None


def _check_target(p: Program, o: isa.OperandSpec, index: int, kind: Kind, where: str) -> str | None:
    if index >= len(p.constants) or p.constants[index].kind not in (ConstKind.JOINTS, ConstKind.POSE):
        return f"{where} target {index} is not a target"
    return None


def _check_speeds(p: Program, o: isa.OperandSpec, index: int, kind: Kind, where: str) -> str | None:
    if index >= len(p.constants) or p.constants[index].kind is not ConstKind.SPEED:
        return f"{where} operand is not a speed constant"
    return None


def _check_dest(p: Program, o: isa.OperandSpec, slot: int, kind: Kind, where: str) -> str | None:
    return f"variable {slot} beyond {p.var_count}" if slot >= p.var_count else None


def _check_results(p: Program, o: isa.OperandSpec, slot: int, kind: Kind, where: str) -> str | None:
    if slot + len(isa.TRACK_FIELDS) >= p.var_count:
        return f"{where} variables beyond the variable count"
    return None


def _check_label(p: Program, o: isa.OperandSpec, pc: int, kind: Kind, where: str) -> str | None:
    return f"jump to {pc} beyond the {len(p.code)} instructions" if pc >= len(p.code) else None


def _check_output(p: Program, o: isa.OperandSpec, signal: int, kind: Kind, where: str) -> str | None:
    return f"{where} on signal {signal}, not an output" if signal not in isa.OUTPUT_SIGNALS else None


def _check_input(p: Program, o: isa.OperandSpec, signal: int, kind: Kind, where: str) -> str | None:
    return f"{where} on signal {signal}, not an input" if signal not in isa.INPUT_SIGNALS else None


def _check_colour(p: Program, o: isa.OperandSpec, variant: int, kind: Kind, where: str) -> str | None:
    return f"bad colour {variant >> o.shift}" if (variant >> o.shift) >= len(isa.COLORS) else None


_CHECKS = {isa.TARGET: _check_target, isa.SPEEDS: _check_speeds, isa.VALUE: _check_value, isa.ANGLE: _check_value,
           isa.LEVEL: _check_value, isa.DEST: _check_dest, isa.RESULTS: _check_results, isa.LABEL: _check_label,
           isa.OUTPUT: _check_output, isa.INPUT: _check_input, isa.COLOUR: _check_colour}
assert set(_CHECKS) == {o.role for s in isa.SPECS.values() for f in s.forms for o in f.operands}
