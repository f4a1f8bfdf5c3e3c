"""What `python -m postproc.preview` says when the program does not run or does not assemble."""
from __future__ import annotations

from postproc.preview.command import main

HEADER = 'r = RobotPost(r"""RASM_Dofbot5""",r"""Dofbot 5-axis""",5)\nr.ProgStart(r"""Main""")\n'


def test_a_conversion_that_does_not_assemble_names_the_real_input(tmp_path, capsys):
    src = tmp_path / "unr.py"
    src.write_text(HEADER + "r.MoveJ(None,[0,0,0,-90,0],None)\nr.MoveJ(None,[95,0,0,-90,0],None)\n"
                            'r.ProgFinish(r"""Main""")\n')
    page = tmp_path / "unr.html"
    assert main([str(src), "--html", str(page)]) == 0
    err = capsys.readouterr().err
    assert f"not run: {src}:4: the converted program does not assemble: target outside the joint limits" in err
    assert ".rasm" not in err
    assert page.stat().st_size > 0


def test_every_assembly_error_is_told_alike(tmp_path, capsys):
    bad = tmp_path / "bad.rasm"
    bad.write_text("MOVJ J(0, 0, 0)\nMOVJ J(1, 2)\nFOO\n")
    assert main([str(bad), "--html", str(tmp_path / "b.html")]) == 2
    err = capsys.readouterr().err
    errors = [line for line in err.splitlines() if ": error: " in line]
    assert len(errors) == 3
    assert all(line.startswith(f"{bad}:") for line in errors), errors
    assert "postproc-preview:" not in err
    assert not (tmp_path / "b.html").exists()
