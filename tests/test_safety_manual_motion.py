"""Safety of manual motion on the simulated board, in real time: hold-to-run, the heartbeat watchdog,
the reduced speed of manual moves, automatic mode for programs, and Stop."""
from __future__ import annotations

import time

import numpy as np
import pytest

from runtime.pendant.arm import build_arm
from runtime.pendant.session import AUTOMATIC, IDLE, JOGGING, MANUAL, RUNNING, Busy, Session
from runtime.pendant.targets import TeachStore

EXTENDED = [0.0, 45.0, 45.0, -90.0, 0.0]  # the tool 213 mm from the base axis: base turns move it fast


@pytest.fixture
def session(tmp_path, model):
    arm = build_arm(sim=True, model=model)
    s = Session(arm, TeachStore(tmp_path / "targets.json", model), tmp_path / "programs")
    yield s
    s.close()


def keep_alive(session, client, seconds, jog=None):
    """The page's side: heartbeats (and jog repeats while a button is held) every 50 ms."""
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        session.heartbeat(client)
        if jog:
            session.jog(client, *jog)
        time.sleep(0.05)


def wait_idle(session, client=None, timeout=10.0):
    end = time.monotonic() + timeout
    while session.state != IDLE:
        assert time.monotonic() < end, f"still {session.state}: {session.reason}"
        if client:
            session.heartbeat(client)
        time.sleep(0.02)


def goto(session, joints, client="a"):
    session.move_to(client, joints, session.gate.gripper())
    wait_idle(session, client)
    assert np.allclose(session.gate.joints(), joints, atol=1e-6), session.reason


def servo_motion(session, since=0):
    """What the servos did, command by command: (tool mm/s, joint deg/s, tool path mm, seconds) from where
    each command found the servos (the board restarts its ramp from there) to its target over its duration.
    Speeds come from the commands themselves, so a busy machine cannot make them look faster or slower."""
    kin = session.kin
    history = list(session.arm.driver.history)
    out = []
    prev_t, start, target, dur = None, None, None, None
    for t, joints, _g, ms in history:
        if target is None:
            here = np.asarray(joints) if start is None else start
        else:
            f = min(1.0, (t - prev_t) / (dur / 1000.0)) if dur else 1.0
            here = start + f * (target - start)
        start, target, prev_t, dur = here, np.asarray(joints), t, ms
        if len(out) + 1 > since and ms > 0:
            path = kin.positions_batch(start + np.linspace(0, 1, 60)[:, None] * (target - start))
            length = float(np.sum(np.linalg.norm(np.diff(path, axis=0), axis=1)))
            out.append((length / (ms / 1000.0), np.abs(target - start) / (ms / 1000.0), length, ms / 1000.0))
        else:
            out.append(None)
    return [m for m in out[since:] if m is not None]


def assert_held_at_once(session, t_call: float, reason: str) -> None:
    """The call that ended the motion interrupted the gate before returning (no waiting for the end of a
    step or for the watchdog), and the servos were then sent a hold, well within the watchdog period."""
    assert session.gate.stop_requested, "the moving step was interrupted by the call itself"
    wait_idle(session)
    assert reason in session.reason
    assert t_call < session.arm.driver.last_move_t < t_call + session.watchdog_s, "a hold followed at once"


def test_held_jog_moves_and_a_release_stops_at_once(session):
    board = session.arm.board_joints
    start = board()[0]
    session.jog("a", 0, 1, 0.5)
    keep_alive(session, "a", 0.4, jog=(0, 1, 0.5))
    assert session.state == JOGGING
    moved = board()[0] - start
    assert moved > 15.0, "a held jog button moves the joint"
    t_release = time.monotonic()
    session.release("a")
    assert_held_at_once(session, t_release, "jog released")
    assert session.reason == "jog released"
    resting = board()
    time.sleep(0.15)
    assert board() == resting, "the servos stand still after the release"


def test_jog_that_is_not_kept_up_is_held_by_the_watchdog(session):
    t0 = time.monotonic()
    session.jog("a", 1, 1, 0.3)
    time.sleep(0.6)
    assert session.state == IDLE
    assert "no heartbeat" in session.reason and "holding the pose" in session.reason
    stopped_after = session.arm.driver.last_move_t - t0
    assert session.watchdog_s <= stopped_after <= session.watchdog_s + session.period_s
    resting = session.arm.board_joints()
    time.sleep(0.1)
    assert session.arm.board_joints() == resting


def test_only_the_page_that_started_the_motion_keeps_it_alive(session):
    session.jog("a", 0, -1, 0.3)
    keep_alive(session, "someone-else", 0.6)
    assert session.state == IDLE and "no heartbeat" in session.reason


def test_closing_the_page_holds_without_waiting_for_the_watchdog(session):
    session.move_axis("a", 0, 80.0)
    keep_alive(session, "a", 0.2)
    t0 = time.monotonic()
    session.disconnected("a")
    assert_held_at_once(session, t0, "disconnected")  # the reason says it was not the watchdog
    assert session.gate.joints()[0] < 79.0, "the move was cut short, not finished"


def test_manual_moves_stay_under_the_reduced_tool_speed_and_joint_limits(session, model):
    goto(session, EXTENDED)
    first = len(session.arm.driver.history)
    session.move_axis("a", 0, -90.0)  # a 90 degree slider jump with the tool 213 mm out
    wait_idle(session, "a")
    radius = float(np.hypot(*session.kin.fk(EXTENDED)[:2, 3]))
    arc = np.pi / 2 * radius
    cap = model.manual_tool_speed_mm_s
    motion = servo_motion(session, since=first)
    assert len(motion) >= 5, "the move went out one control period at a time"
    assert sum(m[2] for m in motion) >= 0.99 * arc, "the commands cover the whole arc"
    assert sum(m[3] for m in motion) >= 0.95 * arc / cap, "the commanded time: never faster than the cap"
    fastest_tool = max(m[0] for m in motion)
    assert fastest_tool <= cap * 1.02
    assert fastest_tool >= cap * 0.8, "the cap is what limits this move, so it runs close to it"
    max_joint = np.array([j.max_speed_deg_s for j in model.joints])
    assert all(np.all(m[1] <= max_joint * 1.02) for m in motion)


def test_teach_playback_is_manual_and_capped(session, model):
    goto(session, EXTENDED)
    session.record("a1")
    goto(session, [30.0, 45.0, 45.0, -90.0, 0.0])
    session.record("a2")
    first = len(session.arm.driver.history)
    session.play_targets("a")
    assert session.state == RUNNING and session.mode == MANUAL
    wait_idle(session, "a")
    assert np.allclose(session.gate.joints(), [30.0, 45.0, 45.0, -90.0, 0.0])
    motion = servo_motion(session, since=first)
    assert max(m[0] for m in motion) <= model.manual_tool_speed_mm_s * 1.02


def _program(session, model, tmp_path, source):
    from runtime.rasm.assembler import assemble
    return session.load_program(assemble(source, model, filename=str(tmp_path / "p.rasm")).to_bytes(), "p.rbin")


def test_programs_run_at_their_own_speed_in_automatic_mode_and_stop_at_once(session, model, tmp_path):
    goto(session, EXTENDED)
    _program(session, model, tmp_path, "SPEED 180, 5000, 500, 2000\nMOVJ J(-90, 45, 45, -90, 0)\n"
                                       "MOVJ J(90, 45, 45, -90, 0)\nHALT\n")
    first = len(session.arm.driver.history)
    session.run_program("a", loop=True)
    assert session.state == RUNNING and session.mode == AUTOMATIC
    with pytest.raises(Busy):
        session.move_axis("a", 1, 10.0)  # manual input is disabled in automatic mode
    time.sleep(0.35)  # no heartbeats: automatic mode does not need the page
    assert session.state == RUNNING
    t0 = time.monotonic()
    session.stop()
    assert_held_at_once(session, t0, "Stop pressed")  # the program's 180 degree move takes over a second
    assert session.reason == "Stop pressed"
    motion = servo_motion(session, since=first)
    assert motion[0][0] > 2 * model.manual_tool_speed_mm_s, "the program's own speed, not the manual cap"
    resting = session.arm.board_joints()
    time.sleep(0.1)
    assert session.arm.board_joints() == resting


def test_refused_targets_never_reach_the_servos(session):
    before = session.arm.driver.moves
    with pytest.raises(Exception, match="joint1"):
        session.move_to("a", [120.0, 0, 0, -90, 0], 30.0)
    assert session.arm.driver.moves == before and session.state == IDLE


def test_tracking_is_automatic_and_held_when_the_page_goes_quiet(tmp_path, model):
    from runtime.pendant.camera import open_camera
    arm = build_arm(sim=True, model=model)
    view, vision = open_camera(arm, sim=True)
    s = Session(arm, TeachStore(tmp_path / "t.json", model), tmp_path / "programs", vision=vision, camera=view)
    try:
        goto(s, [-10.0, 30.0, 30.0, -20.0, 0.0])  # the simulated camera looks down at its balls
        s.track("a", "red")
        assert s.state == "tracking" and s.mode == AUTOMATIC
        with pytest.raises(Busy):
            s.jog("a", 0, 1)
        keep_alive(s, "a", 1.0)
        assert s.track_result is not None and s.track_result.found
        assert s.gate.joints()[0] > -5.0, "the tracker turned the base toward the red ball"
        time.sleep(0.5)  # the page goes quiet
        assert s.state == IDLE and "no heartbeat" in s.reason
        assert view.jpeg()[:2] == b"\xff\xd8"
    finally:
        s.close()
        view.close()
