"""The samples, converted by postproc, assembled by rasm and run by `armctl run --sim`, visit their targets."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from postproc import convert
from postproc.program import Move

ROOT = Path(__file__).resolve().parent.parent


@pytest.mark.parametrize("sample", ["samples/robodk/pick_and_place.py", "samples/robodk/legacy_2017.py",
                                    "samples/targets/pick_place.csv", "samples/targets/pick_place.json"])
def test_sample_runs_in_simulation_visiting_its_joint_targets(sample, tmp_path, cmd):
    src = ROOT / sample
    rasm, rbin, trace = tmp_path / "job.rasm", tmp_path / "job.rbin", tmp_path / "trace.jsonl"
    assert cmd("postproc", src, "-o", rasm).returncode == 0
    res = cmd("rasm", "asm", rasm, "-o", rbin)
    assert res.returncode == 0, res.stderr
    res = cmd("armctl", "run", rbin, "--sim", "--input", "8=1", "--trace", trace, "--json")
    assert res.returncode == 0, res.stderr
    visited = [json.loads(line) for line in trace.read_text().splitlines()]
    moves = [e["joints_deg"] for e in visited if e["op"] in ("MOVJ", "MOVL", "MOVC")]

    # the programmed targets, in the order the program runs them (calls entered)
    result = convert.convert_file(src)
    program = result.program
    expected = []

    def walk(sub):
        for ins in sub.instructions:
            if type(ins).__name__ == "Call":
                walk(program.subprogram(ins.name))
            elif isinstance(ins, Move):
                expected.append(result.validation.joints[id(ins.target)])

    walk(program.main_program)
    assert len(moves) == len(expected)
    assert np.allclose(moves, expected, atol=0.01)
    assert json.loads(res.stdout)["error"] is None
