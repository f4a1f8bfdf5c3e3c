"""The pendant's JSON API and socket refuse what they cannot do with a message, and change nothing then."""
from __future__ import annotations

import threading
import time

import pytest
from starlette.testclient import TestClient

from runtime.pendant.arm import build_arm
from runtime.pendant.session import Session, assemble_source
from runtime.pendant.targets import TeachStore
from runtime.pendant.web import create_app

WAVE = "SPEED 90, 400, 100, 400\nLOOP\n  MOVJ J(-60, 20, 20, -90, 0)\n  MOVJ J(60, 20, 20, -90, 0)\nENDLOOP\n"


@pytest.fixture
def session(tmp_path, model):
    s = Session(build_arm(sim=True, model=model), TeachStore(tmp_path / "targets.json", model), tmp_path / "programs")
    yield s
    s.close()


@pytest.fixture
def client(session):
    return TestClient(create_app(session))  # an exception in a route fails the test: no traceback goes unseen


def run_wave(session, client) -> None:
    session.load_program(assemble_source(WAVE, "wave.rasm", session.model), "wave.rbin")
    assert client.post("/api/program/run", json={"loop": True}).status_code == 200
    assert session.state == "running"


def test_saving_the_targets_while_a_program_runs_writes_nothing(session, client, tmp_path):
    assert client.post("/api/targets", json={}).status_code == 200
    run_wave(session, client)
    r = client.post("/api/targets/save", json={"name": "during"})
    assert r.status_code == 409 and "saving" in r.json()["error"]
    assert not (tmp_path / "programs").exists() or list((tmp_path / "programs").iterdir()) == []
    assert session.program_name == "wave.rbin"


def test_a_bad_program_name_is_called_the_program_name(client):
    client.post("/api/targets", json={})
    r = client.post("/api/targets/save", json={"name": "bad name/.."})
    assert r.status_code == 400 and r.json()["error"].startswith("program name 'bad name/..'")


POSTS = ["/api/targets", "/api/targets/order", "/api/targets/play", "/api/targets/save", "/api/program/run",
         "/api/track", "/api/stop", "/api/reset", "/api/continue", "/api/move", "/api/jog", "/api/release",
         "/api/heartbeat"]
NOT_OBJECTS = [b"", b"{", b"[]", b'"x"', b"1", b"null", b"[" * 100_000, b"1" + b"0" * 5000, b"\xff\xfe"]
BAD_FIELDS = [  # (path, body, the field the answer must name)
    ("/api/jog", {}, "axis"), ("/api/jog", {"axis": "a", "dir": 1}, "axis"), ("/api/jog", {"axis": 0}, "dir"),
    ("/api/jog", {"axis": 0, "dir": "x"}, "dir"), ("/api/jog", {"axis": 0, "dir": 1, "speed": "abc"}, "speed"),
    ("/api/jog", {"axis": True, "dir": 1}, "axis"), ("/api/jog", {"axis": 1.5, "dir": 1}, "axis"),
    ("/api/move", {"axis": "a", "value": 1}, "axis"), ("/api/move", {"axis": 0}, "value"),
    ("/api/move", {"axis": 0, "value": "abc"}, "value"), ("/api/move", {"joints": 5}, "joints"),
    ("/api/move", {"joints": ["a", 0, 0, 0, 0]}, "joints"), ("/api/move", {"gripper": "x"}, "gripper"),
    ("/api/move", {"axis": 0, "value": 10 ** 400}, "value"),
    ("/api/targets", {"name": 5}, "name"), ("/api/targets", {"name": []}, "name"),
    ("/api/targets/order", {}, "order"), ("/api/targets/order", {"order": "p1"}, "order"),
    ("/api/targets/order", {"order": [1, 2]}, "order"), ("/api/targets/save", {}, "name"),
    ("/api/targets/save", {"name": 5}, "name"), ("/api/program/run", {"loop": "yes"}, "loop"),
    ("/api/track", {}, "colour"), ("/api/track", {"colour": 1}, "colour"), ("/api/stop", {"reason": 5}, "reason"),
    ("/api/heartbeat", {"client": 5}, "client"),
]
PYTHON_TEXT = ("could not convert", "invalid literal", "is not iterable", "has no attribute", "Traceback")


def refused(r, field: str | None = None) -> str:
    assert r.status_code == 400, (r.status_code, r.text)
    error = r.json()["error"]
    assert not any(t in error for t in PYTHON_TEXT), error
    if field:
        assert f'"{field}"' in error, error
    return error


def test_malformed_bodies_are_refused_naming_the_field(session, client):
    client.post("/api/targets", json={})
    for path in POSTS:
        for body in NOT_OBJECTS:
            refused(client.post(path, content=body, headers={"Content-Type": "application/json"}))
    for body in NOT_OBJECTS + [b"{}", b'{"name": 5}']:
        refused(client.patch("/api/targets/p1", content=body, headers={"Content-Type": "application/json"}))
    for path, body, field in BAD_FIELDS:
        assert field in refused(client.post(path, json=body), field)
    assert "must be a JSON object" in refused(client.post("/api/jog", json=[]))
    assert session.state == "idle" and [t.name for t in session.store.list()] == ["p1"]


def next_error(ws) -> str:
    for _ in range(200):
        message = ws.receive_json()
        if message["type"] == "error":
            return message["error"]
    raise AssertionError("no error message")


def test_malformed_socket_messages_are_answered_and_the_connection_stays(session, client):
    with client.websocket_connect("/ws") as ws:
        assert ws.receive_json()["type"] == "hello"
        for text, expected in (('{"type": "jog"}', '"axis"'), ("[]", "JSON object"), ('"x"', "JSON object"),
                               ("{", "not valid JSON"), ('{"type": 5}', '"type"'), ("{}", '"type"'),
                               ('{"type": "move", "axis": "a", "value": 1}', '"axis"'),
                               ('{"type": "move", "joints": "abc"}', '"joints"'),
                               ('{"type": "jog", "axis": 0, "dir": 1, "speed": NaN}', '"speed"'),
                               ('{"type": "warp"}', "unknown command")):
            ws.send_text(text)
            error = next_error(ws)
            assert expected in error and not any(t in error for t in PYTHON_TEXT), (text, error)
        ws.send_bytes(b'{"type": "stop"}')
        assert "JSON text" in next_error(ws)
        ws.send_text('{"type": "move", "axis": 0, "value": 5}')
        for _ in range(200):
            if ws.receive_json().get("joints", [0])[0] == 5:
                break
        else:
            raise AssertionError("the socket no longer carries commands")


def test_the_answer_to_stop_shows_the_arm_stopped(session, client):
    run_wave(session, client)
    time.sleep(0.3)
    answer = client.post("/api/stop", json={"reason": "Stop pressed"}).json()
    assert answer["state"] == "idle" and answer["reason"] == "Stop pressed"
    assert answer["last_stop"]["state"] == "running"


def test_while_a_stop_is_under_way_the_state_says_stopping(session):
    release = threading.Event()

    def slow_to_stop():  # a job that takes its time to come to rest
        release.wait(5)

    session._start("running", "automatic", slow_to_stop, owner="a", heartbeat=False)
    session.stop("Stop pressed")
    snap = session.snapshot()
    assert snap["state"] == "stopping" and "Stop pressed" in snap["reason"]
    assert not session.wait_stopped(0.05)
    release.set()
    assert session.wait_stopped(2.0) and session.snapshot()["state"] == "idle"


def test_a_move_with_nothing_to_move_is_refused(client, session):
    r = client.post("/api/move", json={})
    assert r.status_code == 400 and '"axis"' in r.json()["error"] and '"joints"' in r.json()["error"]
    assert session.state == "idle"


def test_the_targets_cannot_change_while_a_program_runs(session, client, tmp_path):
    for _ in range(2):
        assert client.post("/api/targets", json={}).status_code == 200
    before = (tmp_path / "targets.json").read_bytes()
    run_wave(session, client)
    first = session.store.list()[0].name
    answers = [client.patch(f"/api/targets/{first}", json={"name": "renamed"}), client.delete(f"/api/targets/{first}"),
               client.post("/api/targets/order", json={"order": [t.name for t in reversed(session.store.list())]})]
    assert [a.status_code for a in answers] == [409, 409, 409]
    assert all("stop it before changing the targets" in a.json()["error"] for a in answers)
    assert (tmp_path / "targets.json").read_bytes() == before


def test_an_upload_that_is_not_a_program_says_so_once(client):
    r = client.post("/api/program?name=junk.rbin", content=b"junk")
    assert r.status_code == 400 and r.json()["error"].startswith("not a RASM binary"), r.json()


def test_an_upload_over_the_limit_is_refused_naming_it(client, monkeypatch):
    from runtime.pendant import web
    monkeypatch.setattr(web, "MAX_PROGRAM_BYTES", 1000)
    r = client.post("/api/program?name=big.rbin", content=b"\0" * 1001)
    assert r.status_code == 400 and r.json()["error"] == "program is 1001 bytes; the limit is 1000", r.json()


def test_states_are_numbered_in_the_order_they_are_taken(session, client):
    """The page renders replies and pushes as they arrive; `seq` lets it drop a reply older than a push."""
    seqs = [session.snapshot()["seq"], client.get("/api/state").json()["seq"],
            client.post("/api/input", json={"input": 2, "value": 1}).json()["seq"], session.snapshot()["seq"]]
    assert seqs == sorted(seqs) and len(set(seqs)) == len(seqs)
