"""Hardening of the RoboDK boundary: valid call sequences as RoboDK writes them, then malformed arguments, wrong
types, a missing ProgFinish, the trial licence's cut-off, non-UTF-8 bytes, syntax damage.

Invariants: reading gives a Program or a one-line UserError (exit 2) naming the file (and the line when there is
one); every diagnostic is one `file:line: severity: ...` line; a conversion without errors writes RASM the
assembler accepts; nothing in the file is run; no case takes long.
"""
from __future__ import annotations

import re
import time

import pytest

from postproc import convert, robodk_reader
from runtime.errors import UserError
from runtime.rasm.assembler import AssemblyError, assemble
from test_hardening_rasm import BUDGET_S

HEAD = ('from RASM_Dofbot5 import *\n'
        'r = RobotPost(r"""RASM_Dofbot5""",r"""Dofbot 5-axis""",5)\n'
        'r.ProgStart(r"""Main""")\n')
DIAGNOSTIC = re.compile(r"^t\.py(:\d+)?: (error|warning|note): [^\n]+$")
HUGE = "1" + "0" * 400  # an integer literal no float holds


def convert_text(text: str, model, kin):
    """(Result or None, the UserError or None), checking the shapes of every message on the way."""
    t0 = time.monotonic()
    try:
        result = convert.convert_program(robodk_reader.read_text(text, "t.py"), kin)
    except UserError as exc:
        message = str(exc)
        assert "\n" not in message and message.startswith("t.py") and ": error: " in message, message
        assert exc.exit_code == 2
        return None, exc
    finally:
        assert time.monotonic() - t0 < BUDGET_S * 4
    for d in result.diagnostics():
        assert DIAGNOSTIC.match(d.format("t.py")), d.format("t.py")
    if result.errors == 0:
        try:
            assemble(result.rasm, model, kin, filename="t.rasm")
        except AssemblyError as exc:
            raise AssertionError(f"postproc found no error, but its RASM does not assemble:\n{exc.report}\n"
                                 f"--- input:\n{text}") from None
    return result, None


# ---- inputs that once broke the post-processor -----------------------------------------------------------------
REGRESSIONS = [
    # integer literals too large for a float raised OverflowError (an internal error, exit 70)
    f"r.MoveJ(p({HUGE},0,0,0,0,0),[0,0,0,-90,0],None)",
    f"r.Pause({HUGE})",
    f"r.setSpeed({HUGE})",
    f"r.setDO(1,{HUGE})",
    "r.setDO(1,'0x" + "F" * 400 + "')",
    f"r.waitDI(8,1,{HUGE})",
    # speeds RASM cannot write: 1e-50 was emitted as SPEED 0, 1e39 beyond float32; postproc said valid
    "r.setSpeed(1e-50)",
    "r.setAccelerationJoints(1e39)",
]


@pytest.mark.parametrize("line", REGRESSIONS, ids=range(len(REGRESSIONS)))
def test_regressions_are_errors_on_their_line(line, model, kin):
    result, error = convert_text(HEAD + line + "\nr.ProgFinish(r\"\"\"Main\"\"\")\n", model, kin)
    assert error is None and result.errors == 1
    assert [d.line for d in result.diagnostics() if d.severity == "error"] == [4]


def test_a_pause_too_short_to_write_is_not_an_operator_wait(model, kin):
    # Pause(1e-6) was written as WAIT 0, which waits for the operator
    result, _ = convert_text(HEAD + "r.Pause(1e-6)\nr.ProgFinish(r\"\"\"Main\"\"\")\n", model, kin)
    assert result.errors == 0 and "WAIT" not in result.rasm


def test_a_long_program_name_makes_a_label_the_binary_holds(model, kin):
    # a 300-character ProgStart name became a 300-byte label: postproc said valid, rasm refused the name
    name = "a" * 300
    text = (HEAD + f"r.RunCode('{name}', True)\nr.ProgFinish('Main')\nr.ProgStart('{name}')\n"
            f"r.MoveJ(None,[0,0,0,-90,0],None)\nr.ProgFinish('{name}')\n")
    result, _ = convert_text(text, model, kin)
    assert result.errors == 0 and "CALL a" in result.rasm
