"""Program + Validation -> readable RASM (docs/rasm.md).

Every target is written as the arm's joints, `J(...)`, exactly as validated, so the robot visits
the joints the program was checked with. A target the source names (RoboDK's target names, a target
list's `name`) becomes a named constant, `.target NAME J(...)`, listed before the code and used by name;
the others are written in place. Each instruction's comment carries its line in the source file and the
target's name. Subprograms become `.sub NAME` ... `.endsub` blocks after the main code.
Calls that RASM cannot express (frames, tools, blending, messages) become comments.
"""
from __future__ import annotations

import re

import numpy as np

from runtime.rasm import extensions
from runtime.rasm.isa import RESERVED

from .program import (ERROR, WARNING, Call, Comment, Grip, Message, Move, Pause, Program, RawCode, SetFrame,
                      SetOutput, SetSpeed, SetTool, SetZone, Unsupported, WaitInput, shorten)
from .validate import MAX_WAIT_MS, Validation

CODE_WIDTH = 48
SPEED_SLOTS = ("joint", "joint_accel", "linear", "linear_accel")
INPUT_NAMES = {8 + i: f"IN{i}" for i in range(8)}


def number(v: float) -> str:
    """Fixed precision, no exponent, no '-0'."""
    text = ("%.4f" % v).rstrip("0").rstrip(".")
    return "0" if text in ("-0", "") else text


def joints(q) -> str:
    return "J(" + ", ".join([number(v) for v in (q.tolist() if isinstance(q, np.ndarray) else q)]) + ")"


_EXACT_UNITS = 2.0 ** 40  # |value| * 1e4 below this: the product is within 2.5e-4 of the exact one
_POW10 = 10 ** np.arange(4, dtype=np.int64)[::-1]  # 1000, 100, 10, 1


def joints_texts(rows: np.ndarray) -> list[str]:
    """joints(row) of every row of an (N, k) array, a block of rows at a time (small arrays stay in the cache)."""
    rows = np.asarray(rows, dtype=np.float64)
    if rows.ndim != 2 or len(rows) <= _TEXT_BLOCK:
        return _joints_texts(rows)
    out: list[str] = []
    for first in range(0, len(rows), _TEXT_BLOCK):
        out += _joints_texts(rows[first:first + _TEXT_BLOCK])
    return out


_TEXT_BLOCK = 2048


def _joints_texts(rows: np.ndarray) -> list[str]:
    """joints(row) of every row of an (N, k) array, the same text to the character, written as bytes at once.

    Each value is taken in units of 1e-4: v * 1e4 is off the exact product by at most half a unit in its last
    place (under 2.5e-4 here), so its nearest integer is the one "%.4f" rounds to unless it lies within 1e-3 of
    a half. Each number gets ten bytes (sign, four digits, point, four decimals), zero where number() writes
    nothing (the sign of a positive, leading zeros, trailing decimals), and the zeros are dropped. Rows with a
    value near a half, of 10 000 or more, or not finite are written by joints() itself."""
    rows = np.asarray(rows, dtype=np.float64)
    if rows.ndim != 2 or not rows.size:
        return [joints(r) for r in rows]
    with np.errstate(over="ignore", invalid="ignore"):
        units = rows * 1e4
        easy = (np.abs(units) < 1e8) & (np.abs(np.abs(units - np.floor(units)) - 0.5) > 1e-3)
        n = np.where(easy, np.rint(units), 0.0).astype(np.int64)
    simple = easy.all(axis=1)
    ok = np.flatnonzero(simple)
    if not len(ok):
        return [joints(r) for r in rows]
    n = n[ok]
    size = np.abs(n)
    whole, decimals = size // 10_000, size % 10_000
    count, width = n.shape
    field = np.zeros((count, width, 12), np.uint8)  # sign, 4 digits, point, 4 decimals, 2 separator
    field[:, :, 0] = np.where(n < 0, ord("-"), 0)
    digits = (whole[:, :, None] // _POW10) % 10
    shown = whole[:, :, None] >= _POW10
    shown[:, :, 3] = True  # a whole part of 0 is written
    field[:, :, 1:5] = np.where(shown, digits + 48, 0)
    field[:, :, 5] = np.where(decimals > 0, ord("."), 0)
    places = (decimals[:, :, None] // _POW10) % 10
    field[:, :, 6:10] = np.where(decimals[:, :, None] % (_POW10 * 10) > 0, places + 48, 0)
    field[:, :, 10], field[:, :, 11] = ord(","), ord(" ")
    field[:, -1, 10], field[:, -1, 11] = ord(")"), ord("\n")
    line = np.zeros((count, 2 + width * 12), np.uint8)
    line[:, 0], line[:, 1] = ord("J"), ord("(")
    line[:, 2:] = field.reshape(count, -1)
    flat = line.ravel()
    texts = flat[flat != 0].tobytes().decode("ascii").split("\n")[:-1]
    if len(ok) == len(rows):
        return texts
    out: list[str] = [""] * len(rows)
    for i, text in zip(ok.tolist(), texts):
        out[i] = text
    for i in np.flatnonzero(~simple).tolist():
        out[i] = joints(rows[i])
    return out


def identifier(text: str, prefix: str, used: set[str]) -> str:
    """A RASM name for `text` (letters, digits, _; not a reserved word) that is not in `used`; added to it."""
    base = re.sub(r"[^A-Za-z0-9_]", "_", text)[:64] or prefix  # a binary holds names of 255 bytes
    if not base[0].isalpha():
        base = prefix + "_" + base
    if base.upper() in RESERVED:
        base += "_"
    name, k = base, 2
    while name in used:
        name, k = f"{base}_{k}", k + 1
    used.add(name)
    return name


def label_names(program: Program) -> dict[str, str]:
    """RoboDK program names -> unique RASM labels."""
    out: dict[str, str] = {}
    used: set[str] = set()
    for sub in program.subprograms:
        name = identifier(sub.name, "p", used)
        out.setdefault(sub.name, name)
    return out


class TargetNames:
    """The named constants of the output: one `.target` per source name and joints (a name given to
    other joints later gets a suffix, `home_2`), in the order the code first uses them."""

    def __init__(self, program: Program, validation: Validation, labels: dict[str, str]):
        self.validation = validation
        self.by_target: dict[int, str] = {}  # id(Target) -> RASM name
        self.texts: dict[int, str] = {}  # id(Target) -> J(...) of the targets of the block being written
        self.definitions: list[tuple[str, str, int, str]] = []  # (RASM name, J(...), first line, source name)
        used = set(labels.values())
        seen: dict[tuple[str, str], str] = {}
        named = []  # (line, target, joints) in the order the code uses them
        for sub in _in_output_order(program):
            for ins in sub.instructions:
                if not isinstance(ins, Move):
                    continue
                for target in (ins.via, ins.target):
                    if target is None or not target.name or not target.name.strip():
                        continue
                    q = validation.joints.get(id(target))
                    if q is not None:
                        named.append((ins.line, target, q))
        for (line, target, _), text in zip(named, joints_of([q for _, _, q in named])):
            key = (target.name, text)
            if key not in seen:
                seen[key] = identifier(target.name.strip(), "t", used)
                self.definitions.append((seen[key], text, line, _one_line(target.name)))
            self.by_target[id(target)] = seen[key]

    def prepare(self, instructions: list) -> None:
        """Write the joints of the unnamed targets of these instructions at once, for ref()."""
        solved = self.validation.joints
        wanted = []
        for ins in instructions:
            if isinstance(ins, Move):
                for target in (ins.via, ins.target):
                    if target is not None and id(target) not in self.by_target:
                        q = solved.get(id(target))
                        if q is not None:
                            wanted.append((id(target), q))
        self.texts = dict(zip([key for key, _ in wanted], joints_of([q for _, q in wanted])))

    def ref(self, target, q) -> str:
        """How a move writes its target: by name, or in place."""
        return self.by_target.get(id(target)) or self.texts.get(id(target)) or joints(q)

    def lines(self) -> list[str]:
        codes = [f".target {name} {text}" for name, text, _, _ in self.definitions]
        width = min(max(CODE_WIDTH, *(len(c) + 1 for c in codes)), 2 * CODE_WIDTH)
        return [code + " " * max(1, width - len(code)) + f"; {line} {source_name}"
                for code, (_, _, line, source_name) in zip(codes, self.definitions)]


def joints_of(solved: list) -> list[str]:
    """joints(q) of each joint vector of the list."""
    try:
        rows = np.array(solved, dtype=np.float64)
    except ValueError:  # joint vectors of different lengths
        rows = None
    if rows is None or rows.ndim != 2:
        return [joints(q) for q in solved]
    return joints_texts(rows)


def _in_output_order(program: Program):
    main = program.main_program
    if main is not None:
        yield main
    yield from (sub for sub in program.subprograms if sub is not main)


def emit(program: Program, validation: Validation, source_name: str, allow_invalid: bool = False) -> str:
    labels = label_names(program)
    errors = validation.count(ERROR) + sum(1 for d in _file_diagnostics(program) if d.severity == ERROR)
    main = program.main_program
    out: list[str] = []
    what = {"robodk": "RoboDK program", "csv": "CSV target list", "json": "JSON target list"}[program.kind]
    out.append(f"; {main.name if main else 'empty'}: RASM written by postproc from {source_name} ({what}"
               + (f", robot {program.robot_name}" if program.robot_name else "") + ")")
    out.append(f"; comments give the line in {source_name}; targets are the arm's joints in degrees")
    if errors:
        out.append(f"; INVALID: {errors} error{'s' if errors != 1 else ''} (written with --allow-invalid); "
                   "see the ERROR lines below and do not run it before fixing them")
    for d in _file_diagnostics(program):
        if d.severity in (ERROR, WARNING):
            out.append(f"; {d.severity.upper() if d.severity == ERROR else 'warning'}: line {d.line}: {d.message}")
    targets = TargetNames(program, validation, labels)
    if targets.definitions:
        out.append("")
        out.append("; targets named in the source")
        out.extend(targets.lines())
    if main is not None:
        out.append("")
        _body(out, main, validation, labels, targets)
    for sub in program.subprograms:
        if sub is main:
            continue
        out.append("")
        out.append(f".sub {labels[sub.name]}" + _pad(f".sub {labels[sub.name]}") + f"; {sub.name} (line {sub.line})")
        _body(out, sub, validation, labels, targets)
        out.append(".endsub")
    return "\n".join(out) + "\n"


def _file_diagnostics(program: Program):
    yield from program.diagnostics
    for stmt in program.statements:
        yield from stmt.diagnostics


def _pad(code: str) -> str:
    return " " * max(1, CODE_WIDTH - len(code))


def _body(out: list[str], sub, v: Validation, labels: dict[str, str], targets: TargetNames) -> None:
    found = v.diagnostics.get
    instructions = sub.instructions
    for first in range(0, len(instructions), _TEXT_BLOCK):
        block = instructions[first:first + _TEXT_BLOCK]
        targets.prepare(block)
        lines: list[str] = []
        _block(lines, block, v, labels, targets, found)
        out.append("\n".join(lines))  # a block's lines as one text: a long program's lines are not all held


def _block(out: list[str], block: list, v: Validation, labels: dict[str, str], targets: TargetNames, found) -> None:
    texts = targets.texts.get
    for ins in block:
        if type(ins) is Move and ins.via is None and ins.kind in _PLAIN_MOVES and not found(id(ins)):
            target = ins.target
            ref = None if target.name else texts(id(target))  # a text only for solved joints
            if ref is not None:  # an unnamed target: what _move writes for it, without the calls
                line = _PLAIN_MOVES[ins.kind] + ref
                out.append(f"{line}{' ' * max(1, CODE_WIDTH - len(line))}; {ins.line} {ins.call}")
                continue
        for d in found(id(ins), ()):
            if d.severity == ERROR:
                along = f" (at {d.at_mm:.1f} mm)" if d.at_mm is not None else ""
                out.append(f"    ; ERROR: {d.message}{along}")
        code, note = _move(ins, v, targets) if type(ins) is Move else _instruction(ins, v, labels, targets)
        comment = f"; {ins.line} {ins.call}" + (f" {note}" if note else "")
        if code is None:
            out.append(f"    {comment}")
        else:
            line = f"    {code}"
            out.append(line + _pad(line) + comment)


_PLAIN_MOVES = {"J": "    MOVJ ", "L": "    MOVL "}


def _instruction(ins, v: Validation, labels, targets: TargetNames) -> tuple[str | None, str]:
    """(RASM code or None, what the comment adds)."""
    if isinstance(ins, Move):
        return _move(ins, v, targets)
    if isinstance(ins, SetSpeed):
        slots = ["*"] * 4
        slots[SPEED_SLOTS.index(ins.quantity)] = number(ins.value)
        return "SPEED " + ", ".join(slots), ""
    if isinstance(ins, Pause):
        if ins.ms > MAX_WAIT_MS:
            return None, f"({ins.ms:.6g} ms: not converted, longer than a WAIT may be)"
        if ins.ms > 0 and number(ins.ms) != "0":
            return f"WAIT {number(ins.ms)}", ""
        if ins.ms > 0:  # written as WAIT 0 it would wait for the operator
            return None, f"({ins.ms:g} ms: nothing to do)"
        if ins.ms < 0:
            return "WAIT 0", "(until the operator continues)"
        return None, "(0 ms: nothing to do)"
    if isinstance(ins, SetOutput):
        sig = v.signals.get(id(ins))
        if sig is None:
            return None, f"{ins.signal!r} = {ins.value!r} (not converted)"
        number_, value = sig
        if number_ == 0:
            return ("GRIP CLOSE" if value else "GRIP OPEN"), f"{ins.signal!r} = {ins.value!r}"
        shown = f"0x{value:06X}" if number_ == 1 and value > 1 else str(value)
        return f"IO SET {('GRIPPER', 'LED', 'BUZZER')[number_]}, {shown}", ""
    if isinstance(ins, Grip):
        if ins.angle_deg is not None:
            return f"GRIP {number(ins.angle_deg)}", ""
        return ("GRIP CLOSE" if ins.closed else "GRIP OPEN"), ""
    if isinstance(ins, WaitInput):
        sig = v.signals.get(id(ins))
        if sig is None:
            return None, f"{ins.signal!r} = {ins.value!r} (not converted)"
        timeout = f", {number(ins.timeout_ms)}" if ins.timeout_ms >= 0 else ""
        return f"IO WAIT {INPUT_NAMES[sig[0]]}, {sig[1]}{timeout}", f"{ins.signal!r}"
    if isinstance(ins, Call):
        if ins.name not in labels:
            return None, f"{ins.name} (not in this file)"
        return f"CALL {labels[ins.name]}", ""
    if isinstance(ins, (Comment, Message)):
        return None, _one_line(ins.text)
    if isinstance(ins, RawCode):
        rasm = extensions.instruction_text(ins.code)  # an instruction of a loaded RASM extension: kept as it is
        return (rasm, "") if rasm is not None else (None, "code: " + _one_line(ins.code))
    if isinstance(ins, SetFrame):
        return None, f"frame {ins.name or ins.frame_id} at {_xyz(ins.pose)}"
    if isinstance(ins, SetTool):
        return None, f"tool {ins.name or ins.tool_id} at {_xyz(ins.pose)}"
    if isinstance(ins, SetZone):
        return None, f"{number(ins.mm)} mm" + (" (exact stop)" if ins.mm < 0 else " (not supported: exact stop)")
    if isinstance(ins, Unsupported):
        return None, "(not converted)"
    return None, ""


def _move(ins: Move, v: Validation, targets: TargetNames) -> tuple[str | None, str]:
    end = v.joints.get(id(ins.target))
    name = _one_line(ins.target.name) if ins.target.name else ""
    if end is None or (ins.via is not None and v.joints.get(id(ins.via)) is None):
        return None, f"{name} (not converted: the target could not be solved)".strip()
    if ins.kind == "J":
        return f"MOVJ {targets.ref(ins.target, end)}", name
    if ins.kind == "L":
        return f"MOVL {targets.ref(ins.target, end)}", name
    via_name = _one_line(ins.via.name or "via")
    return (f"MOVC {targets.ref(ins.via, v.joints[id(ins.via)])}, {targets.ref(ins.target, end)}",
            f"{via_name} -> {name or 'end'}")


def _xyz(pose: np.ndarray) -> str:
    return "(" + ", ".join(number(c) for c in pose[:3, 3]) + ") mm"


def _one_line(text: str) -> str:
    return shorten(text, 100)
