"""The bulk paths of reading, checking and writing are honest: the path check on several threads gives the
messages, joints and sample count of checking one chunk after another, the RASM's joint texts written as bytes
a block at a time are number()'s to the character, and the numbers read in bulk are float()'s to the bit."""
from __future__ import annotations

import random

import numpy as np
import pytest

from postproc import convert, emit, robodk_lines, robodk_reader, validate
from runtime.kinematics import default

from test_postproc_fast_reader import generated_program


def _converted(text: str) -> tuple:
    result = convert.convert_program(robodk_reader.read_text(text, "prog.py"), default())
    joints = {i.line: (None if (q := result.validation.joints.get(id(i.target))) is None else q.tolist())
              for _, i in result.program.instructions() if type(i).__name__ == "Move"}
    return ([d.format("prog.py") for d in result.diagnostics()], joints, result.validation.samples,
            result.rasm)


@pytest.mark.parametrize("seed", (0, 1, 5))
def test_paths_checked_on_threads_give_what_one_chunk_after_another_gives(seed, monkeypatch):
    text = generated_program(seed, moves=400, plain=True)
    monkeypatch.setattr(validate, "CHUNK_SAMPLES", 200)  # many chunks, several in flight at once
    monkeypatch.setattr(validate, "PATH_THREADS", 1)
    alone = _converted(text)
    monkeypatch.setattr(validate, "PATH_THREADS", 3)
    threaded = _converted(text)
    assert any("the line" in m or "the arc" in m for m in alone[0])  # paths that break something
    assert threaded == alone


def test_path_progress_comes_in_order_on_threads(monkeypatch):
    monkeypatch.setattr(validate, "CHUNK_SAMPLES", 200)
    monkeypatch.setattr(validate, "PATH_THREADS", 3)
    seen = []
    program = robodk_reader.read_text(generated_program(1, moves=300, plain=True), "prog.py")
    validate.validate(program, default(), progress=lambda what, done, total: seen.append((done, total)))
    assert len(seen) > 5
    assert [d for d, _ in seen] == sorted(d for d, _ in seen) and seen[-1][0] == seen[-1][1]


_EDGES = [0.0, -0.0, 1e-5, -1e-5, 5e-5, -5e-5, -4.999e-5, 0.03125, -0.03125, 0.00015, 2.00005, -2.00005,
          99.99995, -99.99995, 9999.9999, -9999.9999, 9999.99995, 10_000.0, 1e8, -1e8, 123456789.12345, 2 ** 40 / 1e4,
          1e16, 1e300, -1e308, float("inf"), float("-inf"), float("nan"), 180.0, -90.0, 0.1, 0.0001]


@pytest.mark.parametrize("share", [0.0, 0.05, 0.5, 1.0])
def test_joint_texts_are_number_to_the_character(share):
    rng = random.Random(7)
    rows = np.array([[rng.choice(_EDGES) if rng.random() < share else rng.uniform(-200, 200) * 10 ** rng.randint(-6, 3)
                      for _ in range(5)] for _ in range(6000)])
    assert emit.joints_texts(rows) == [emit.joints(r) for r in rows]


def test_joint_texts_of_odd_shapes():
    assert emit.joints_texts(np.zeros((0, 5))) == []
    assert emit.joints_texts(np.array([[1.5, -2.25]])) == ["J(1.5, -2.25)"]
    assert emit.joints_of([np.array([1.0, 2.0]), np.array([3.0])]) == ["J(1, 2)", "J(3)"]


@pytest.mark.parametrize("seed", (0, 1, 5))
def test_rasm_written_in_bulk_is_the_rasm_written_a_target_at_a_time(seed, monkeypatch):
    program = robodk_reader.read_text(generated_program(seed, moves=400, plain=True), "prog.py")
    result = convert.convert_program(program, default())
    monkeypatch.setattr(emit, "joints_texts", lambda rows: [emit.joints(r) for r in rows])
    monkeypatch.setattr(emit, "_PLAIN_MOVES", {})  # every move through _move, not the unnamed moves' shortcut
    one_at_a_time = emit.emit(result.program, result.validation, "prog.py", allow_invalid=True)
    assert result.rasm == one_at_a_time
    assert result.rasm.count("J(") > 400


def test_bulk_numbers_refuse_every_malformed_text_and_read_the_rest_as_float_does():
    """robodk_lines._decimals on random texts of digits, points, signs and commas: None, or float() of each
    number to the bit; never a value where float() refuses a number."""
    rng = random.Random(11)
    read = 0
    for _ in range(20000):
        text = "".join(rng.choice("0123456789.,+-" if rng.random() < 0.3 else "0123456789.,")
                       for _ in range(rng.randint(1, 40)))
        values = robodk_lines._decimals(text)
        try:
            expected = np.array([float(t) for t in text.split(",")])
        except ValueError:
            assert values is None, text
            continue
        if values is not None:
            assert values.tobytes() == expected.tobytes(), text
            read += 1
    assert read > 2000


def test_a_short_program_is_checked_without_threads(monkeypatch):
    """A short program (and the one-move checks an --execute child makes under its memory limit) starts none."""
    def no_threads(*_args, **_kwargs):
        raise AssertionError("a thread pool was made for a few chunks of samples")
    monkeypatch.setattr(validate, "ThreadPoolExecutor", no_threads)
    monkeypatch.setattr(validate, "PATH_THREADS", 3)
    program = robodk_reader.read_text(generated_program(0, moves=20, plain=True), "prog.py")
    assert validate.validate(program, default()).samples > 0


def test_paths_are_checked_without_threads_where_none_can_start(monkeypatch):
    text = generated_program(1, moves=300, plain=True)
    monkeypatch.setattr(validate, "CHUNK_SAMPLES", 200)
    monkeypatch.setattr(validate, "PATH_THREADS", 1)
    alone = _converted(text)

    class NoThread(validate.ThreadPoolExecutor):
        def submit(self, *_args, **_kwargs):
            raise RuntimeError("can't start new thread")
    monkeypatch.setattr(validate, "ThreadPoolExecutor", NoThread)
    monkeypatch.setattr(validate, "PATH_THREADS", 3)
    assert _converted(text) == alone
