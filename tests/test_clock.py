"""The wall clock's waits: interruptible, and valid for any length a program can ask for."""
from __future__ import annotations

import threading

from runtime.robot import Clock


def test_a_wait_of_centuries_is_a_wait_a_stop_can_end():
    clock = Clock()
    outcome = []
    sleeper = threading.Thread(target=lambda: outcome.append(clock.sleep(1e300)))  # past threading.TIMEOUT_MAX
    sleeper.start()
    sleeper.join(0.2)
    assert sleeper.is_alive(), f"the wait ended on its own: {outcome}"
    clock.interrupt()
    sleeper.join(5)
    assert outcome == [False]


def test_a_short_wait_runs_to_its_end():
    assert Clock().sleep(0.01) is True
