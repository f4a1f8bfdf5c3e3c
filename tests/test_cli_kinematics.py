"""`armctl fk` and `armctl ik` as a user runs them."""
from __future__ import annotations

import json

import numpy as np


def test_fk_json(cmd, kin):
    r = cmd("armctl", "fk", "10", "20", "-30", "-60", "15", "--json")
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    pose = kin.fk([10, 20, -30, -60, 15])
    assert np.allclose(out["position_mm"], pose[:3, 3], atol=1e-9)
    assert np.allclose(out["rotation"], pose[:3, :3], atol=1e-12)
    assert len(out["euler_deg"]) == 2


def test_fk_text(cmd):
    r = cmd("armctl", "fk", "0", "0", "0", "0", "0")
    assert r.returncode == 0
    assert "x=71.500" in r.stdout and "z=268.700" in r.stdout


def test_ik_json_round_trip(cmd, kin):
    r = cmd("armctl", "ik", "150", "30", "120", "--pitch", "45", "--roll", "15", "--json")
    assert r.returncode == 0, r.stderr
    sols = json.loads(r.stdout)["solutions"]
    assert len(sols) == 4 and any(s["within_limits"] for s in sols)
    for s in sols:
        assert np.allclose(kin.fk(s["joints_deg"])[:3, 3], [150, 30, 120], atol=1e-6)


def test_bad_arguments_one_line_exit_2(cmd):
    for argv in (["fk", "1", "2"], ["fk", "1", "2", "x", "4", "5"], ["fk", "nan", "0", "0", "0", "0"],
                 ["ik", "1", "2"], ["ik", "1", "2", "3", "--pitch", "inf"], ["nosuch"]):
        r = cmd("armctl", *argv)
        assert r.returncode == 2, argv
        assert len(r.stderr.strip().splitlines()) == 1 and "error" in r.stderr
        assert "Traceback" not in r.stderr


def test_unreachable_ik_exits_1_with_reason(cmd):
    r = cmd("armctl", "ik", "600", "0", "0")
    assert r.returncode == 1 and "out of reach" in r.stdout


def test_help_on_every_command(cmd):
    for argv in (["--help"], ["fk", "--help"], ["ik", "--help"]):
        r = cmd("armctl", *argv)
        assert r.returncode == 0 and "usage" in r.stdout
