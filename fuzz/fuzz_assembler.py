"""Coverage-guided fuzzing of the RASM assembler (atheris, libFuzzer's engine).

Any text: the assembler must return a program or raise AssemblyError (exit 2, the report's first line
`file:line:col: severity: ...`), and whatever it assembles must load and disassemble back to the same bytes.
Any other exception is a finding; atheris stops and writes the input as crash-<sha1>.

    .venv/bin/python fuzz/fuzz_assembler.py -atheris_runs=100000   (corpus: fuzz/corpus/rasm, seeded from samples/)
"""
from __future__ import annotations

import re
import sys
from pathlib import Path

import atheris

sys.path.insert(0, str(Path(__file__).resolve().parent))
import seeds  # noqa: E402

with atheris.instrument_imports(include=["runtime", "robot_description"]):  # ours, not numpy or lark
    from robot_description import load
    from runtime.kinematics import Kinematics
    from runtime.rasm.assembler import AssemblyError, assemble
    from runtime.rasm.binary import load_program
    from runtime.rasm.disassembler import disassemble

MODEL = load()
KIN = Kinematics(MODEL)
REPORT_LINE = re.compile(r"^f\.rasm:\d+:\d+: (error|warning): ")


def one_input(data: bytes) -> None:
    source = atheris.FuzzedDataProvider(data).ConsumeUnicodeNoSurrogates(len(data))
    try:
        asm = assemble(source, MODEL, KIN, filename="f.rasm")
    except AssemblyError as exc:
        if not REPORT_LINE.match(exc.report) or exc.exit_code != 2:
            raise AssertionError(f"malformed report: {exc.report[:200]!r}") from None
        return
    binary = asm.to_bytes()
    again = assemble(disassemble(load_program(binary, MODEL)), MODEL, KIN, filename="dis.rasm").to_bytes()
    if again != binary:
        raise AssertionError("the disassembly does not assemble back to the same bytes")


def main(argv: list[str]) -> None:
    atheris.Setup(seeds.with_corpus(argv, "rasm", seeds.rasm_seeds()), one_input)
    atheris.Fuzz()


if __name__ == "__main__":
    main(sys.argv)
