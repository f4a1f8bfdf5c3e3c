"""Kinematics against independent references: the paper's matrix chain, yourdfpy on the URDF, and IK round trips."""
from __future__ import annotations

import math

import numpy as np
import pytest


def independent_eq1(q_deg):
    """Equation (1) written out again from the paper, with its own numbers, sharing no code with ours."""
    t = [math.radians(a) for a in q_deg]

    def m(rot, axis, trans):
        c, s = math.cos(rot), math.sin(rot)
        r = {"z": [[c, -s, 0], [s, c, 0], [0, 0, 1]], "y": [[c, 0, s], [0, 1, 0], [-s, 0, c]],
             "x": [[1, 0, 0], [0, c, -s], [0, s, c]]}[axis]
        return np.array([r[0] + [trans[0]], r[1] + [trans[1]], r[2] + [trans[2]], [0, 0, 0, 1]], float)

    mats = [m(t[0], "z", (0, 0, 74)), m(t[1], "y", (0, 0, 29)), m(t[2], "y", (0, 0, 82.85)),
            m(t[3], "y", (0, 0, 82.85)), m(t[4], "x", (71.5, 0, 0))]
    out = np.eye(4)
    for a in mats:
        out = out @ a
    return out


def random_joints(model, n, seed=1, margin=0.0):
    rng = np.random.default_rng(seed)
    return rng.uniform(np.array(model.lower_deg) + margin, np.array(model.upper_deg) - margin, (n, 5))


def test_zero_pose_matches_paper(kin):
    assert np.allclose(kin.fk([0, 0, 0, 0, 0])[:3, 3], [71.5, 0, 268.7], atol=1e-9)


def test_fk_matches_independent_equation_1_including_large_angles(kin):
    rng = np.random.default_rng(7)
    qs = np.vstack([rng.uniform(-720, 720, (500, 5)), [[90, -90, 90, -180, 180], [0, 0, 0, 0, 0]]])
    ours = kin.fk_batch(qs)
    for q, t in zip(qs, ours):
        assert np.abs(t - independent_eq1(q)).max() < 1e-9
        assert np.abs(kin.fk(q) - t).max() < 1e-12


def test_chain_product_equals_closed_form(kin, model):
    for q in random_joints(model, 200):
        assert np.abs(kin.chain_fk(q) - kin.fk(q)).max() < 1e-9


def test_urdf_fk_by_yourdfpy_equals_equation_1(kin, model):
    yourdfpy = pytest.importorskip("yourdfpy")
    urdf = yourdfpy.URDF.load(str(model.urdf_path))
    assert [j.name for j in model.joints] == list(urdf.actuated_joint_names)
    for q in random_joints(model, 300, seed=3):
        urdf.update_cfg(np.radians(q))
        t = urdf.get_transform(model.tool_link, urdf.base_link)
        ours = kin.fk(q)
        assert np.abs(t[:3, 3] * 1000.0 - ours[:3, 3]).max() < 1e-9
        assert np.abs(t[:3, :3] - ours[:3, :3]).max() < 1e-12


def test_urdf_limits_are_the_model_limits(model):
    yourdfpy = pytest.importorskip("yourdfpy")
    urdf = yourdfpy.URDF.load(str(model.urdf_path))
    for joint in model.joints:
        lim = urdf.joint_map[joint.name].limit
        assert math.degrees(lim.lower) == pytest.approx(joint.lower_deg)
        assert math.degrees(lim.upper) == pytest.approx(joint.upper_deg)


def test_euler_both_solutions_rebuild_the_rotation(kin, model):
    from runtime.kinematics.euler import rotation_zyx
    for q in random_joints(model, 200, seed=5):
        r = kin.fk(q)[:3, :3]
        sols = kin.euler_deg(r)
        assert len(sols) == 2
        for phi, theta, psi in sols:
            assert np.abs(rotation_zyx(*map(math.radians, (phi, theta, psi))) - r).max() < 1e-12
        # the reachable orientation of a 5-axis arm: one solution is (J1, J2+J3+J4, J5)
        expected = (q[0], q[1] + q[2] + q[3], q[4])
        assert any(all(abs(math.remainder(a - b, 360)) < 1e-9 for a, b in zip(sol, expected)) for sol in sols)


@pytest.mark.parametrize("r7", [-1.0, 1.0])
def test_euler_gimbal_lock_branch(kin, r7):
    from runtime.kinematics.euler import rotation_zyx
    theta = math.pi / 2 if r7 < 0 else -math.pi / 2
    r = rotation_zyx(0.4, theta, 1.1)
    sols = kin.euler_deg(r)
    assert len(sols) == 1
    phi, th, psi = sols[0]
    assert phi == 0.0 and th == pytest.approx(math.degrees(theta))
    assert np.abs(rotation_zyx(*map(math.radians, sols[0])) - r).max() < 1e-12


def test_ik_of_fk_contains_the_joints(kin, model):
    for q in random_joints(model, 1000, seed=11):
        result = kin.ik_pose(kin.fk(q))
        assert result.orientation_error_deg < 1e-6
        best = min(np.abs(np.array(s.joints_deg) - q).max() for s in result.solutions)
        assert best < 1e-6


def test_fk_of_every_ik_solution_is_the_target(kin, model):
    for q in random_joints(model, 300, seed=13):
        target = kin.fk(q)
        for s in kin.ik_pose(target).solutions:
            assert np.abs(kin.fk(s.joints_deg) - target).max() < 1e-6


def test_ik_solutions_cover_elbow_and_base_branches(kin):
    result = kin.ik((150, 30, 120), 45, 15)
    branches = {(s.base_flipped, s.elbow_up) for s in result.solutions}
    assert branches == {(False, True), (False, False), (True, True), (True, False)}
    for s in result.solutions:
        assert s.within_limits == (not kin.model.limit_violations(s.joints_deg))


def test_ik_out_of_reach_has_a_reason(kin):
    result = kin.ik((500, 0, 100), 0, 0)
    assert not result.solutions and result.reason.startswith("out of reach")


def test_ik_limit_reason(kin):
    # straight behind the base: reachable geometrically only with J1 = 180
    result = kin.ik((-150, 0, 150), 0, 0)
    assert result.solutions and not result.valid
    assert result.reason.startswith("joint limit") and "joint" in result.reason


def test_ik_reports_orientation_a_5_axis_arm_cannot_hold(kin):
    from runtime.kinematics.euler import rotation_zyx
    target = kin.fk([20, 10, 20, -60, 30])
    twisted = target.copy()
    twisted[:3, :3] = rotation_zyx(math.radians(20 + 25), math.radians(-30), math.radians(30))
    result = kin.ik_pose(twisted)
    assert 0 < result.orientation_error_deg <= 25 + 1e-6
    # the nearest reachable orientation is never farther than the plain yaw error
    assert result.orientation_error_deg > 10


def test_batch_ik_matches_single(kin, model):
    qs = random_joints(model, 300, seed=17)
    positions = kin.positions_batch(qs)
    assert np.abs(positions - kin.fk_batch(qs)[:, :3, 3]).max() < 1e-12
    for q, position in zip(qs[:50], positions[:50]):
        single = kin.ik_pose(kin.fk(q))
        for s in single.solutions:
            joints, ok = kin.ik_batch(position[None], single.pitch_deg, single.roll_deg, s.base_flipped,
                                      1 if s.joints_deg[2] >= 0 else -1)
            assert ok[0] and np.abs(joints[0] - np.array(s.joints_deg)).max() < 1e-9


def test_frame_points_end_at_the_tool(kin, model):
    qs = random_joints(model, 50, seed=19)
    pts = kin.frame_points_batch(qs)
    assert np.abs(pts[:, -1] - kin.positions_batch(qs)).max() < 1e-12
    assert np.allclose(pts[:, 0], [0, 0, 103])
