"""Target names of the source become named RASM targets (`.target NAME J(...)`), used by the moves."""
from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

from postproc import convert
from postproc.program import Move
from runtime.motion.trajectory import simulate
from runtime.rasm.assembler import assemble
from runtime.rasm.binary import load_program
from runtime.rasm.disassembler import disassemble

ROOT = Path(__file__).resolve().parent.parent
SAMPLE = ROOT / "samples/robodk/pick_and_place.py"
TARGET_LINE = re.compile(r"^\.target (\w+) (J\([^)]*\))\s+; (\d+) (.+)$")


def definitions(rasm: str) -> dict[str, tuple[str, int, str]]:
    """RASM name -> (J(...), source line, source name) of every .target line."""
    found = {}
    for line in rasm.splitlines():
        m = TARGET_LINE.match(line)
        if m:
            found[m.group(1)] = (m.group(2), int(m.group(3)), m.group(4))
    return found


def code_of(rasm: str, source_line: int) -> str:
    return next(line.split(";")[0].strip() for line in rasm.splitlines()
                if re.search(rf";\s*{source_line} Move", line))


def test_every_named_target_of_the_sample_is_a_target_used_by_name(model):
    result = convert.convert_file(SAMPLE)
    defined = definitions(result.rasm)
    named = [ins for _, ins in result.program.instructions() if isinstance(ins, Move) and ins.target.name]
    assert len(named) >= 8
    for ins in named:
        rasm_name = re.sub(r"\W", "_", ins.target.name)
        joints, _, source_name = defined[rasm_name]
        assert source_name == ins.target.name
        q = result.validation.joints[id(ins.target)]
        assert np.allclose([float(v) for v in joints[2:-1].split(",")], q, atol=1e-4)
        code = code_of(result.rasm, ins.line)
        assert code.split()[-1] == rasm_name, code  # MOVJ Home, MOVL Pick, MOVC Arc_Via, Arc_End
        assert f"; {ins.line} {ins.call} " in result.rasm  # the comment keeps the line and the call
    # the names reach the binary: the disassembler gives them back
    assembly = assemble(result.rasm, model, filename="job.rasm")
    listing = disassemble(load_program(assembly.to_bytes(), model))
    assert {f".target {name}" for name in defined} <= {" ".join(line.split()[:2]) for line in listing.splitlines()}


def test_names_are_made_identifiers_and_unique(tmp_path, model):
    src = tmp_path / "names.csv"
    src.write_text("name,j1,j2,j3,j4,j5\n"
                   "Home,0,0,0,-90,0\n"
                   "Target 1,10,0,0,-90,0\n"
                   "1st,20,0,0,-90,0\n"
                   "open,30,0,0,-90,0\n"
                   "Home,0,10,0,-90,0\n"   # the same name, other joints
                   "Home,0,0,0,-90,0\n"    # the first Home again
                   ",40,0,0,-90,0\n")
    result = convert.convert_file(src)
    assert result.errors == 0
    defined = definitions(result.rasm)
    assert {name: (line, source) for name, (_, line, source) in defined.items()} == {
        "Home": (2, "Home"), "Target_1": (3, "Target 1"), "t_1st": (4, "1st"), "open_": (5, "open"),
        "Home_2": (6, "Home")}
    assert [code_of(result.rasm, line) for line in range(2, 9)] == [
        "MOVJ Home", "MOVJ Target_1", "MOVJ t_1st", "MOVJ open_", "MOVJ Home_2", "MOVJ Home",
        "MOVJ J(40, 0, 0, -90, 0)"]
    assemble(result.rasm, model, filename="names.rasm")


def test_a_target_named_like_a_program_gets_a_name_of_its_own(tmp_path, model):
    src = tmp_path / "clash.py"
    src.write_text('r = RobotPost(r"""RASM_Dofbot5""",r"""Dofbot 5-axis""",5)\n'
                   'r.ProgStart(r"""Main""")\n'
                   'r._TargetName = r"""Sub"""\n'
                   "r.MoveJ(None,[10,0,0,-90,0],None)\n"
                   'r.RunCode(r"""Sub""", True)\n'
                   'r.ProgFinish(r"""Main""")\n'
                   'r.ProgStart(r"""Sub""")\n'
                   "r.MoveJ(None,[0,0,0,-90,0],None)\n"
                   'r.ProgFinish(r"""Sub""")\n')
    result = convert.convert_file(src)
    assert result.errors == 0, [d.message for d in result.diagnostics()]
    assert ".sub Sub" in result.rasm and "CALL Sub" in result.rasm and "MOVJ Sub_2" in result.rasm
    assert definitions(result.rasm)["Sub_2"][2] == "Sub"
    assemble(result.rasm, model, filename="clash.rasm")


@pytest.mark.parametrize("sample", ["samples/robodk/pick_and_place.py", "samples/targets/pick_place.csv"])
def test_named_and_unnamed_output_move_the_arm_alike(sample, model):
    """Named constants change the text, not the motion: the same program with names removed runs the same."""
    named = convert.convert_file(ROOT / sample)
    for _, ins in named.program.instructions():
        if isinstance(ins, Move):
            for target in (ins.target, ins.via):
                if target is not None:
                    target.name = None
    from postproc.emit import emit

    plain = emit(named.program, named.validation, "plain", allow_invalid=True)
    assert ".target" in named.rasm and ".target" not in plain

    def run(text):
        program = load_program(assemble(text, model, filename="x.rasm").to_bytes(), model)
        return simulate(program, model, inputs={8: 1})

    a, b = run(named.rasm), run(plain)
    assert a.finished and b.finished and len(a.segments) == len(b.segments) > 5
    assert a.duration_s == pytest.approx(b.duration_s)
    for t in np.linspace(0, a.duration_s, 25):
        assert np.allclose(a.sample(t)[0], b.sample(t)[0], atol=1e-6)
