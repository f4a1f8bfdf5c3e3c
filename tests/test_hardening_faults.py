"""Fault injection on the simulated board: Remote I/O errors at random transactions, slow replies, a hung board,
servos that stop answering.

Invariants: transient errors are retried and the run ends as it would without them; errors that outlast the
retries end the run with RobotFault naming the errno and what to check, after which nothing more is sent
(the failed transaction is the board's last) and every later command is refused; a position is only ever
written after its duration register write succeeded; nothing out of range reaches the board; nothing hangs.
`armctl run` turns a fault into exit 3 and one line, "stopped safely: ...".
"""
from __future__ import annotations

import errno
import time

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from runtime.errors import UserError
from runtime.interpreter import Interpreter
from runtime.motor import registers as R
from runtime.rasm.assembler import assemble
from runtime.rasm.binary import load_program
from runtime.robot import MotionRefused, RobotFault
from test_hardening_rasm import BUDGET_S, examples, rasm_programs
from test_hardening_runtime import STEP_BUDGET, SeesNothing, check_commanded

MOVE_REGISTERS = {R.MOVE_ALL.address} | {R.MOVE_ONE_BASE.address + s for s in R.SERVO_IDS}


class FaultyBoard:
    """Wraps the simulated board: at transaction `at` it hangs, stops answering, or turns slow.

    Slow: every transaction takes `slow_s` of the (virtual) clock, as a board busy with its servos does."""

    def __init__(self, sim, clock, mode: str, at: int, slow_s: float = 0.0):
        self.sim, self.clock, self.mode, self.at, self.slow_s = sim, clock, mode, at, slow_s

    def _before(self):
        if self.sim.transactions >= self.at:
            if self.mode == "hang" and not self.sim.hung:
                self.sim.hang()
            elif self.mode == "no_reply":
                self.sim.no_reply = True
            elif self.mode == "slow":
                self.clock.sleep(self.slow_s)

    def __getattr__(self, name):
        attr = getattr(self.sim, name)
        if not callable(attr) or name.startswith("_") or name in ("hang", "power_cycle", "fail_at", "close"):
            return attr

        def call(*args, **kw):
            self._before()
            return attr(*args, **kw)
        return call


def check_transactions(log) -> None:
    """Positions only after a successful duration write; after a fault, nothing more."""
    time_ok = False
    for tx in log:
        if tx.op != "write_block":
            continue
        if tx.reg == R.MOVE_ALL_TIME.address:
            time_ok = tx.error is None
        elif tx.reg == R.MOVE_ALL.address and tx.error is None:
            assert time_ok, "positions sent although the duration write before them failed"
            time_ok = False  # each MOVE_ALL has its own duration write


def run_with_faults(source: str, model, kin, inject):
    from runtime.arm import open_arm
    program = load_program(assemble(source, model, kin, filename="t.rasm").to_bytes(), model)
    t0 = time.monotonic()
    arm = open_arm(sim=True, realtime=False, model=model, inputs={8: 1})  # faults come after its reads
    sim = arm.driver.bus
    inject(arm, sim)
    outcome = None
    try:
        Interpreter(program, arm.gate, io=arm.io, vision=SeesNothing(), step_budget=STEP_BUDGET).run()
    except (UserError, MotionRefused, RobotFault) as exc:
        outcome = exc
    assert time.monotonic() - t0 < BUDGET_S * 4, "the run took too long"
    return arm, sim, outcome


def assert_stopped_safely(arm, sim, outcome) -> None:
    assert isinstance(outcome, RobotFault), outcome
    text = str(outcome)
    assert "\n" not in text and ("errno" in text or "did not answer" in text), text
    assert sim.log[-1].error is not None, "something was sent after the failure"
    before = sim.transactions
    with pytest.raises(RobotFault, match="refusing to command a board that failed"):
        arm.driver.move(model_home(arm), arm.model.home_gripper_deg, 500)
    assert sim.transactions == before


def model_home(arm):
    return tuple(arm.model.home_deg)


COUNTS = {"runs": 0, "faults": 0, "completed": 0}


@examples(50)
@given(data=st.data())
def test_random_remote_io_errors_are_retried_or_stop_safely(model, kin, data):
    source = data.draw(rasm_programs(model, kin, max_statements=10, motion_only=True, safe=True))
    rate = data.draw(st.sampled_from([0.02, 0.1, 0.3, 0.6, 0.9]))
    seed = data.draw(st.integers(0, 2**16))
    code = data.draw(st.sampled_from([errno.EREMOTEIO, errno.EIO, errno.ETIMEDOUT, errno.ENXIO]))
    arm, sim, outcome = run_with_faults(source, model, kin, lambda arm, sim: sim.fail_randomly(rate, seed, code))
    arm.close()
    assert not sim.violations
    check_transactions(sim.log)
    check_commanded(kin, sim.log)
    COUNTS["runs"] += 1
    if isinstance(outcome, RobotFault):
        COUNTS["faults"] += 1
        assert f"errno {code}" in str(outcome)
        assert sim.log[-1].error == code
    else:
        COUNTS["completed"] += 1


@examples(40)
@given(data=st.data())
def test_spaced_transient_errors_change_nothing(model, kin, data):
    """One failure every few transactions: each is retried, and the run ends where the clean run ends."""
    source = data.draw(rasm_programs(model, kin, max_statements=10, motion_only=True, safe=True))
    clean_arm, clean_sim, clean_outcome = run_with_faults(source, model, kin, lambda arm, sim: None)
    clean_arm.close()
    gap = data.draw(st.integers(2, 9))
    first = data.draw(st.integers(0, gap))
    arm, sim, outcome = run_with_faults(source, model, kin, lambda arm, sim: sim.fail_at(
        range(sim.transactions + first, sim.transactions + 5000, gap)))
    arm.close()
    assert type(outcome) is type(clean_outcome), (outcome, clean_outcome)
    assert np.allclose(arm.gate.joints(), clean_arm.gate.joints())
    assert any(tx.error for tx in sim.log) or len(sim.log) == len(clean_sim.log)
    check_transactions(sim.log)


@examples(40)
@given(data=st.data())
def test_a_board_that_hangs_or_stops_answering_mid_run_stops_safely(model, kin, data):
    source = data.draw(rasm_programs(model, kin, max_statements=10, motion_only=True, safe=True))
    mode = data.draw(st.sampled_from(["hang", "no_reply", "slow"]))
    at_offset = data.draw(st.integers(0, 40))
    slow_s = data.draw(st.sampled_from([0.005, 0.05, 0.5]))
    faulty = {}

    def inject(arm, sim):
        faulty["board"] = FaultyBoard(sim, arm.clock, mode, sim.transactions + at_offset, slow_s)
        arm.driver.bus = faulty["board"]

    arm, sim, outcome = run_with_faults(source, model, kin, inject)
    sim = faulty["board"].sim
    assert not sim.violations
    check_transactions(sim.log)
    check_commanded(kin, sim.log)
    if mode == "hang" and any(tx.error for tx in sim.log):
        assert_stopped_safely(arm, sim, outcome)
        assert "hung" in str(outcome) and "power" in str(outcome)
    elif mode != "hang":  # the run reads nothing back, so silence and slowness do not stop it
        assert not isinstance(outcome, RobotFault), outcome
    arm.close()


# ---- armctl run, in process and end to end -----------------------------------------------------------------
PROGRAM = "MOVJ J(0, 0, 0, -90, 0)\nMOVJ J(20, 10, 10, -80, 0)\nGRIP CLOSE\nMOVJ J(0, 0, 0, -90, 0)\nHALT\n"


def faulty_sim_class(monkeypatch, configure):
    from runtime.motor import coprocessor_sim

    class Faulty(coprocessor_sim.CoprocessorSim):
        def __init__(self, *args, **kw):
            super().__init__(*args, **kw)
            configure(self)

    monkeypatch.setattr(coprocessor_sim, "CoprocessorSim", Faulty)


@pytest.mark.parametrize("configure, start_fails", [
    (lambda sim: sim.fail_at(range(12, 10000), errno.EREMOTEIO), False),  # dies after open_arm's 12 reads
    (lambda sim: sim.fail_at(range(14, 10000), errno.ETIMEDOUT), False),  # times out in the second move
    (lambda sim: sim.hang(), True),  # hung before the run: the first read times out
    (lambda sim: setattr(sim, "no_reply", True), True),  # unpowered servos: reads answer 0
])
def test_armctl_run_stops_safely_with_exit_3(monkeypatch, capsys, tmp_path, model, kin, configure, start_fails):
    from runtime.cli import main
    binary = tmp_path / "job.rbin"
    binary.write_bytes(assemble(PROGRAM, model, kin).to_bytes())
    faulty_sim_class(monkeypatch, configure)
    assert main(["run", str(binary), "--sim"]) == 3
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "Traceback" not in err, err
    assert err.startswith("armctl: " if start_fails else "armctl: stopped safely: "), err


def test_armctl_run_with_a_failing_board_end_to_end(tmp_path, model, kin):
    """A user's view: the command, a board that fails mid-run, exit 3, one line, the bus trace ends at the fault."""
    import json
    import subprocess
    import sys
    binary = tmp_path / "job.rbin"
    binary.write_bytes(assemble(PROGRAM, model, kin).to_bytes())
    trace = tmp_path / "bus.jsonl"
    script = ("import sys, errno\n"
              "from runtime.motor import coprocessor_sim as c\n"
              "class F(c.CoprocessorSim):\n"
              "    def __init__(s, *a, **k):\n"
              "        super().__init__(*a, **k); s.fail_at(range(16, 99999), errno.EREMOTEIO)\n"
              "c.CoprocessorSim = F\n"
              "from runtime.cli import main\n"
              "sys.exit(main(sys.argv[1:]))\n")
    r = subprocess.run([sys.executable, "-c", script, "run", str(binary), "--sim", "--bus-trace", str(trace)],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 3, r.stderr
    assert r.stderr.startswith("armctl: stopped safely: ") and len(r.stderr.strip().splitlines()) == 1, r.stderr
    assert "errno 121" in r.stderr
    records = [json.loads(line) for line in trace.read_text().splitlines()]
    assert records[-1].get("error") == errno.EREMOTEIO
    check_commanded(kin, records)
