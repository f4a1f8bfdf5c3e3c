"""Hardening of the RASM source boundary: random programs built from the ISA table, then broken.

Valid programs must round-trip (source -> binary -> disassembly -> the same binary, with and without the
debug section); broken ones must give the assembler's report (first line `file:line:col: error: ...`)
and nothing else: no other exception, no hang. The regression cases are inputs that once broke it.
"""
from __future__ import annotations

import math
import os
import re
import time

import pytest

from runtime.rasm.assembler import AssemblyError, assemble
from runtime.rasm.binary import encode, load_program
from runtime.rasm.disassembler import disassemble

FIRST_LINE = re.compile(r"^t\.rasm:\d+:\d+: error: \S")
BUDGET_S = 5.0  # per case: a generous wall-clock bound on two busy cores; a hang shows as a failure


def assemble_or_report(source: str, model, kin):
    """The Assembly, or None after checking the error report's shape."""
    t0 = time.monotonic()
    try:
        return assemble(source, model, kin, filename="t.rasm")
    except AssemblyError as exc:
        first = exc.report.splitlines()[0]
        assert FIRST_LINE.match(first), exc.report
        assert exc.report.splitlines()[-1].endswith(("error", "errors")), exc.report
        assert exc.exit_code == 2
        return None
    finally:
        assert time.monotonic() - t0 < BUDGET_S, "assembling took too long"


def round_trips(asm, model, kin) -> None:
    data = asm.to_bytes()
    loaded = load_program(data, model)
    again = assemble(disassemble(loaded), model, kin, filename="dis.rasm").to_bytes()
    assert again == data, "disassembly does not assemble back to the same bytes"
    program = asm.program
    program.debug = None
    stripped = encode(program)
    again = assemble(disassemble(load_program(stripped, model)), model, kin, filename="dis.rasm").to_bytes()
    assert again == stripped, "stripped disassembly does not assemble back to the same bytes"


# ---- inputs that once broke the assembler -------------------------------------------------------------------
REGRESSIONS = [
    # a hexadecimal number too large for a float: the parser's Transformer raised OverflowError
    ("MOV x, 0x" + "F" * 300, "number too large"),
    # @pc with more digits than int() converts: ValueError from the Transformer
    ("B @" + "9" * 5000, "number too large"),
    # 1e400 is inf as a float: assembled into the number pool, then refused by the loader as corrupt
    ("MOV x, 1e400", "numbers must be finite"),
    ("WAIT 1e400", "numbers must be finite"),
    ("IO WAIT IN0, 1, 1e400", "numbers must be finite"),
    ("TRACK FOLLOW red, v, -1e400", "numbers must be finite"),
    # speeds are stored as float32: 1e-50 became 0 and 1e39 inf, which the loader refused as corrupt
    ("SPEED 1e-50, *, *, *", "a speed must be a positive number"),
    ("SPEED *, *, *, 1e39", "a speed must be a positive number"),
    # a target value beyond float32 became inf when stored (numpy warned on stderr, then IK said "not finite")
    ("MOVL P(1e39, 0, 0, 0, 0)", "target values must be finite"),
    # .line near 2**32: the next instruction's line did not fit the debug map (struct.error from encode)
    (".line 4294967295\nHALT\nHALT", "is beyond 4294967295"),
]


@pytest.mark.parametrize("source, message", REGRESSIONS, ids=range(len(REGRESSIONS)))
def test_regressions_are_errors_with_a_line(source, message, model, kin):
    with pytest.raises(AssemblyError) as info:
        assemble(source, model, kin, filename="t.rasm")
    first = str(info.value).splitlines()[0]
    assert FIRST_LINE.match(first) and message in first, first


def test_a_byte_order_mark_is_not_a_syntax_error(tmp_path, model, kin):
    # Notepad writes UTF-8 with a BOM: it was read as part of the first line ("unexpected '\ufeffHALT'")
    from runtime.rasm.assembler import assemble_file
    path = tmp_path / "bom.rasm"
    path.write_bytes(b"\xef\xbb\xbfMOVJ J(0, 0, 0, -90, 0)\nHALT\n")
    assert len(assemble_file(path, model, kin).program.code) == 2
