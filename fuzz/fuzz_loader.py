"""Coverage-guided fuzzing of the binary loader (atheris).

Any bytes: load_program must return a verified program or raise UserError with one line (exit 2). What it
accepts must disassemble and compile in the interpreter. The checksum would stop almost every mutation at
the CRC check, so half the inputs get a valid checksum recomputed and reach the deeper checks.

    .venv/bin/python fuzz/fuzz_loader.py -atheris_runs=100000   (corpus: fuzz/corpus/rbin, seeded from samples/)
"""
from __future__ import annotations

import struct
import sys
from pathlib import Path
import zlib

import atheris

sys.path.insert(0, str(Path(__file__).resolve().parent))
import seeds  # noqa: E402

with atheris.instrument_imports(include=["runtime", "robot_description"]):  # ours, not numpy or lark
    from robot_description import load
    from runtime.errors import UserError
    from runtime.interpreter import Interpreter
    from runtime.kinematics import Kinematics
    from runtime.rasm.binary import HEADER_SIZE, load_program
    from runtime.rasm.disassembler import disassemble

MODEL = load()
KIN = Kinematics(MODEL)


class _NoMotion:
    """Compiling needs a Motion; nothing is run here (tests/test_hardening_binary.py runs programs)."""

    def joints(self):
        return MODEL.home_deg


def one_input(data: bytes) -> None:
    if data[:1] == b"\x01" and len(data) > HEADER_SIZE:  # the first byte chooses: recompute the CRC
        body = data[1:]
        crc = zlib.crc32(body[HEADER_SIZE:], zlib.crc32(body[:36]))
        data = body[:36] + struct.pack("<I", crc) + body[40:]
    try:
        program = load_program(data, MODEL)
    except UserError as exc:
        text = str(exc)
        if "\n" in text or not text.startswith("error: ") or exc.exit_code != 2:
            raise AssertionError(f"not a one-line error: {text[:200]!r}") from None
        return
    disassemble(program)
    Interpreter(program, _NoMotion(), kinematics=KIN)


def main(argv: list[str]) -> None:
    atheris.Setup(seeds.with_corpus(argv, "rbin", seeds.rbin_seeds()), one_input)
    atheris.Fuzz()


if __name__ == "__main__":
    main(sys.argv)
