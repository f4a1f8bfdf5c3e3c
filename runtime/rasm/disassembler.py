"""Program -> RASM text that assembles back to the identical bytes.

With a debug section, names, labels and source lines come back (instructions are placed on their
original line where padding with blank lines gets there, `.line N` otherwise). A stripped binary comes
back as `.nodebug` with generated names: v0.., T0.. and L<pc> labels.
"""
from __future__ import annotations

import math

import numpy as np

from . import isa
from .binary import Program
from .isa import Cond, ConstKind, GripMode, IOMode, Kind, Op

_SIGNAL_BY_NUMBER = {v: k for k, v in isa.SIGNAL_NAMES.items()}
_MAX_PAD = 8  # blank lines the disassembler adds to keep an instruction on its source line


def _f32(value: float) -> str:
    text = str(np.float32(value))
    return text[:-2] if text.endswith(".0") else text


def _f64(value: float) -> str:
    value = float(value)
    if value.is_integer() and abs(value) < 2 ** 53 and not (value == 0 and math.copysign(1, value) < 0):
        return str(int(value))
    return repr(value)


class _Namer:
    def __init__(self, program: Program):
        self.p = program
        d = program.debug
        self.var_names = list(d.var_names) if d else [f"v{i}" for i in range(program.var_count)]
        if d is None:
            for op, mode, x, _y, _z in program.code:
                if op == Op.TRACK:
                    for i, field in enumerate(isa.TRACK_FIELDS, start=1):
                        self.var_names[x + i] = f"v{x}.{field}"
        self.const_names = (list(d.const_names) if d else
                            [f"T{i}" if c.kind is not ConstKind.SPEED else "" for i, c in enumerate(program.constants)])
        self.labels: dict[int, list[str]] = {}
        if d:
            for pc, name in d.labels:
                self.labels.setdefault(pc, []).append(name)
        else:
            for op, _mode, x, _y, _z in program.code:
                if op in (Op.B, Op.CALL):
                    self.labels.setdefault(x, [f"L{x}"])

    def value(self, kind: Kind, v: int) -> str:
        if kind is Kind.VAR:
            return self.var_names[v]
        if kind is Kind.INT:
            return str(v - 0x10000 if v >= 0x8000 else v)
        return _f64(self.p.numbers[v])

    def target(self, index: int) -> str:
        name = self.const_names[index]
        return name if name else literal(self.p.constants[index])

    def label(self, pc: int) -> str:
        names = self.labels.get(pc)
        return names[0] if names else f"@{pc}"


def literal(const) -> str:
    letter = "J" if const.kind is ConstKind.JOINTS else "P"
    return f"{letter}({', '.join(_f32(v) for v in const.values)})"


def instruction_text(record, namer: _Namer) -> str:
    op, mode, x, y, z = record
    op = Op(op)
    variant, ky, kz = isa.split_mode(mode)
    v = namer.value
    if op in (Op.HALT, Op.RET):
        return op.name
    if op in (Op.MOVJ, Op.MOVL):
        return f"{op.name} {namer.target(x)}"
    if op is Op.MOVC:
        return f"MOVC {namer.target(x)}, {namer.target(y)}"
    if op is Op.SPEED:
        values = namer.p.constants[x].values[:4]
        return "SPEED " + ", ".join("*" if math.isnan(s) else _f32(s) for s in values)
    if op is Op.GRIP:
        return {GripMode.OPEN: "GRIP OPEN", GripMode.CLOSE: "GRIP CLOSE"}.get(variant) or f"GRIP {v(ky, y)}"
    if op is Op.WAIT:
        return f"WAIT {v(ky, y)}"
    if op is Op.MOV:
        return f"MOV {namer.var_names[x]}, {v(ky, y)}"
    if op in (Op.ADD, Op.SUB, Op.MUL):
        return f"{op.name} {namer.var_names[x]}, {v(ky, y)}, {v(kz, z)}"
    if op is Op.CMP:
        return f"CMP {v(ky, y)}, {v(kz, z)}"
    if op is Op.B:
        mnemonic = "B" if variant == Cond.AL else "B" + Cond(variant).name
        return f"{mnemonic} {namer.label(x)}"
    if op is Op.CALL:
        return f"CALL {namer.label(x)}"
    if op is Op.IO:
        signal = _SIGNAL_BY_NUMBER.get(x, str(x))
        if variant == IOMode.SET:
            value = v(ky, y)
            if x == isa.SIGNAL_NAMES["LED"] and ky is not Kind.VAR and value.isdigit() and int(value) > 1:
                value = f"0x{int(value):06X}"
            return f"IO SET {signal}, {value}"
        tail = f", {v(kz, z)}" if kz is not Kind.NONE else ""
        return f"IO WAIT {signal}, {v(ky, y)}{tail}"
    if op is Op.TRACK:
        colour = isa.COLORS[variant >> 1]
        if variant & isa.TRACK_FOLLOW_BIT:
            return f"TRACK FOLLOW {colour}, {namer.var_names[x]}, {v(ky, y)}"
        return f"TRACK FIND {colour}, {namer.var_names[x]}"
    raise ValueError(f"unknown opcode {op}")


def disassemble(program: Program, title: str | None = None) -> str:
    namer = _Namer(program)
    d = program.debug
    out: list[str] = []
    out.append(f"; {title or 'RASM program'}: {len(program.code)} instructions, robot {program.fingerprint.hex()}")
    if d is None:
        out.append(".nodebug")
    elif d.source:
        out.append(f".source {d.source}")
    for name in namer.var_names:
        out.append(f".var {name}")
    for i, const in enumerate(program.constants):
        if namer.const_names[i]:
            out.append(f".target {namer.const_names[i]} {literal(const)}")
    offset = 0  # recorded line minus physical line, as `.line` sets it
    for pc, record in enumerate(program.code):
        for name in namer.labels.get(pc, ()):
            out.append(f"{name}:")
        text = "        " + instruction_text(record, namer)
        if d is not None:
            want = d.lines[pc]
            gap = want - (len(out) + 1 + offset)
            if 0 <= gap <= _MAX_PAD:
                out.extend([""] * gap)
            else:
                out.append(f".line {want}")
                offset = want - (len(out) + 1)
        out.append(text)
    for name in namer.labels.get(len(program.code), ()):
        out.append(f"{name}:")
    return "\n".join(out) + "\n"
