"""Hardening of the target-list boundary (CSV and JSON): valid lists, then broken cells, columns and documents.

Invariants: reading gives a Program or a one-line UserError (exit 2) that names the file (and the line when
there is one); a list without errors converts to RASM the assembler accepts; no case takes long.
"""
from __future__ import annotations

import time

import pytest

from postproc import convert, targets_reader
from runtime.errors import UserError
from runtime.rasm.assembler import AssemblyError, assemble
from test_hardening_rasm import BUDGET_S


def convert_list(text: str, fmt: str, model, kin):
    name = f"t.{fmt}"
    t0 = time.monotonic()
    try:
        reader = targets_reader.read_csv if fmt == "csv" else targets_reader.read_json
        result = convert.convert_program(reader(text, name), kin)
    except UserError as exc:
        message = str(exc)
        assert "\n" not in message and message.startswith(name) and ": error: " in message, message
        assert exc.exit_code == 2
        return None, exc
    finally:
        assert time.monotonic() - t0 < BUDGET_S * 4
    if result.errors == 0:
        try:
            assemble(result.rasm, model, kin, filename="t.rasm")
        except AssemblyError as exc:
            raise AssertionError(f"no error found, but the RASM does not assemble:\n{exc.report}\n--- input:\n"
                                 f"{text}") from None
    return result, None


# ---- inputs that once broke the reader ---------------------------------------------------------------------------
@pytest.mark.parametrize("text, message", [
    # a JSON integer too large for a float: OverflowError from float() (an internal error, exit 70)
    ('[{"joints": [%s, 0, 0, -90, 0]}]' % ("1" + "0" * 400), "t.json:1: error: j1 must be finite"),
    ('[{"joints": [0, 0, 0, -90, 0], "speed": %s}]' % ("9" * 400), "t.json:1: error: speed must be finite"),
    # more than 4300 digits: ValueError from int() inside the JSON scanner
    ('[{"joints": [%s, 0, 0, -90, 0]}]' % ("1" + "0" * 5000), "t.json: error: not JSON"),
])
def test_regressions_are_one_line_errors(text, message, model, kin):
    result, error = convert_list(text, "json", model, kin)
    assert error is not None and str(error).startswith(message), error


def test_speeds_rasm_cannot_write_are_errors(model, kin):
    # a speed of 1e-50 was written as SPEED 0, which the assembler refuses, while postproc said valid
    result, _ = convert_list('[{"joints": [0, 0, 0, -90, 0], "speed": 1e-50}]', "json", model, kin)
    assert result.errors == 1
