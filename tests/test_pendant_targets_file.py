"""A damaged or foreign targets.json: one message naming the field and the target's line, the file untouched."""
from __future__ import annotations

import json
import socket

import pytest

from runtime.errors import UserError
from runtime.pendant.targets import TeachStore

GOOD = {"name": "a", "joints": [0, 0, 0, -90, 0], "gripper": 30}


def document(model, targets, **extra) -> str:
    """One target per line after a two-line head, so target i (from 1) is on line i + 2."""
    head = {"version": 1, "robot": model.fingerprint_hex, **extra}
    lines = ["{" + ", ".join(f"{json.dumps(k)}: {json.dumps(v)}" for k, v in head.items()) + ",",
             '"targets": [']
    lines += [json.dumps(t) + ("," if i < len(targets) - 1 else "") for i, t in enumerate(targets)]
    return "\n".join(lines + ["]}"]) + "\n"


@pytest.mark.parametrize("bad, expected", [
    ({"name": "b", "joints": [0, 0, 0, -90, 0]}, 'has no "gripper"'),
    ({"joints": [0, 0, 0, -90, 0], "gripper": 30}, 'has no "name"'),
    ({"name": "b", "joints": "abc", "gripper": 30}, '"joints" must be a list of 5 finite numbers'),
    ({"name": "b", "joints": [0, 0, 0], "gripper": 30}, '"joints" must be a list of 5'),
    ({"name": "b", "joints": [0, 0, 0, -90, 0], "gripper": "x"}, '"gripper" must be a finite number'),
    ({"name": "b", "joints": [0, 0, 0, -90, 0], "gripper": 900}, "gripper 900 deg outside"),
    ({"name": "b", "joints": [170, 0, 0, -90, 0], "gripper": 30}, "joint1"),
    ({"name": "a", "joints": [0, 0, 0, -90, 0], "gripper": 30}, "already exists"),
    (5, "must be an object"),
])
def test_a_bad_target_is_named_with_its_line_and_field(tmp_path, model, bad, expected):
    path = tmp_path / "targets.json"
    text = document(model, [GOOD, GOOD | {"name": "c"}, bad])
    path.write_text(text)
    with pytest.raises(UserError) as err:
        TeachStore(path, model)
    assert err.value.line == 5 and expected in str(err.value) and str(err.value).count("target 3") == 1
    assert "'gripper'" not in str(err.value) and path.read_text() == text


def test_targets_of_another_robot_are_refused_and_the_file_kept(tmp_path, model, cmd):
    path = tmp_path / "targets.json"
    text = document(model, [GOOD], robot="0000000000000000")
    path.write_text(text)
    with pytest.raises(UserError) as err:
        TeachStore(path, model)
    assert "another robot" in str(err.value) and err.value.line == 1
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    r = cmd("armctl", "pendant", "--sim", "--port", port, "--data-dir", tmp_path, timeout=60)
    assert r.returncode == 2 and "another robot" in r.stderr and len(r.stderr.strip().splitlines()) == 1
    assert "Traceback" not in r.stderr and path.read_text() == text


def test_the_file_the_store_writes_reads_back(tmp_path, model):
    store = TeachStore(tmp_path / "t.json", model)
    store.record([10, 20, 30, -90, 0], 30.0)
    store.record([0, 0, 0, -90, 0], 100.0, name="grab")
    assert [t.name for t in TeachStore(tmp_path / "t.json", model).list()] == ["p1", "grab"]
