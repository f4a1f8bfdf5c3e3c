"""`armctl fk` and `armctl ik` as a user runs them."""
from __future__ import annotations

import json
import math

import numpy as np
import pytest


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


# ---- angles of many turns ------------------------------------------------------------------------------------
HUGE = [1e16, -1e16, 1e308, -1e300, 3.6e15 + 45, 1e15 + 0.5, 123456789.125, 2.0 ** 70]


def _reject_nan(token):
    raise AssertionError(f"{token} is not JSON")


def _backends(model):
    from runtime.kinematics import Kinematics, native
    return [Kinematics(model, backend="numpy")] + ([Kinematics(model, backend="native")] if native.AVAILABLE else [])


def test_fk_of_many_turns_equals_fk_of_the_angle_within_the_turn(model):
    """fmod is exact, so FK(q) and FK(q mod 360) agree to rounding for every finite angle and joint."""
    import math
    for kin in _backends(model):
        for value in HUGE:
            for joint in range(5):
                q = [10.0, 20.0, -30.0, -60.0, 15.0]
                q[joint] = value
                reduced = [math.fmod(v, 360.0) for v in q]
                pose = kin.fk(q)
                assert np.isfinite(pose).all(), (kin.backend, value, joint)
                assert np.abs(pose - kin.fk(reduced)).max() <= 1e-9, (kin.backend, value, joint)
        q = np.array([[1e16, 0, 0, -90, 0], [0, 1e308, 0, -90, 0], [7.25, 0, 2.0 ** 60, -90, 1e20]])
        if kin.backend == "numpy":  # the native batch kernels answer NaN beyond 1e15 (tests/test_native.py)
            assert np.abs(kin.fk_batch(q) - kin.fk_batch(np.fmod(q, 360))).max() <= 1e-9
            assert np.abs(kin.positions_batch(q) - kin.positions_batch(np.fmod(q, 360))).max() <= 1e-9
            points, ok = kin.validate_batch(q)
            assert np.isfinite(points).all() and not ok.any()  # the limits are checked on the angles given


@pytest.mark.parametrize("backend", ["numpy", "native"])
def test_fk_command_never_prints_nan(cmd, kin, backend):
    from runtime.kinematics import native
    if backend == "native" and not native.AVAILABLE:
        pytest.skip("native kernels not built")
    r = cmd("armctl", "fk", "1e16", "0", "0", "0", "0", "--json", "--backend", backend)
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout, parse_constant=_reject_nan)
    assert np.allclose(out["position_mm"], kin.fk([math.fmod(1e16, 360), 0, 0, 0, 0])[:3, 3], atol=1e-9)
    assert out["within_limits"] is False
    text = cmd("armctl", "fk", "1e16", "0", "0", "0", "0", "--backend", backend)
    assert text.returncode == 0 and "nan" not in text.stdout.lower()


def test_fk_writes_huge_angles_compactly(cmd):
    r = cmd("armctl", "fk", "1e308", "0", "0", "-90", "0")
    assert r.returncode == 0 and "nan" not in r.stdout.lower()
    assert "outside limits: joint1 1e+308 deg outside -90..90" in r.stdout
    assert max(len(line) for line in r.stdout.splitlines()) < 120


def test_ik_of_a_point_far_beyond_reach_gives_its_distance(cmd):
    r = cmd("armctl", "ik", "1e200", "0", "0")  # the squared distance overflows to inf
    assert r.returncode == 1 and "wrist point 1e+200 mm from the shoulder" in r.stdout + r.stderr
