"""docs/rasm.md cannot rot: every `rasm` block assembles, every opcode of the ISA table has an example of
its own, and the values the examples' comments state are the ones a run leaves."""
from __future__ import annotations

import re
from pathlib import Path

import pytest

from runtime.rasm import isa
from runtime.rasm.assembler import assemble
from test_interpreter import run

DOC = Path(__file__).resolve().parent.parent / "docs" / "rasm.md"
BLOCKS = re.findall(r"^```rasm\n(.*?)^```$", DOC.read_text(encoding="utf-8"), flags=re.S | re.M)
STATED = re.compile(r";\s*(\w+) is (-?[\d.]+)\s*$", re.M)  # "; total is 6"


def _documents(block: str) -> set[isa.Op]:
    """The opcodes a block's first line names: `; CMP and B<cond>: ...` -> {CMP, B}."""
    first = block.splitlines()[0]
    if not first.startswith(";") or ":" not in first:
        return set()
    names = re.findall(r"\b[A-Z]+\b", first[1:first.index(":")])
    return {isa.Op[name] for name in names if name in isa.Op.__members__}


def test_the_page_has_examples():
    assert len(BLOCKS) >= len(isa.SPECS)


@pytest.mark.parametrize("block", BLOCKS, ids=lambda b: b.splitlines()[0][:40])
def test_every_example_assembles(block, model, kin):
    program = assemble(block, model, kin, filename="docs/rasm.md").program
    assert {isa.Op(r[0]) for r in program.code} >= _documents(block)


def test_every_opcode_of_the_isa_table_has_an_example():
    documented = set().union(*(_documents(b) for b in BLOCKS))
    assert documented == set(isa.SPECS), f"no example for {sorted(op.name for op in set(isa.SPECS) - documented)}"


def test_every_opcode_of_the_isa_table_is_in_the_reference_table():
    rows = re.findall(r"^\| `([A-Z]+)", DOC.read_text(encoding="utf-8"), flags=re.M)
    assert set(isa.SPECS) <= {isa.Op[name] for name in rows if name in isa.Op.__members__}


@pytest.mark.parametrize("block", [b for b in BLOCKS if STATED.search(b)], ids=lambda b: b.splitlines()[0][:40])
def test_the_values_an_example_states_are_what_it_computes(block, model, kin):
    result, _, _ = run(block, model, kin)
    stated = dict(STATED.findall(block))  # the last statement about a variable is its value at the end
    assert {name: result.variables[name] for name in stated} == {n: float(v) for n, v in stated.items()}, block
