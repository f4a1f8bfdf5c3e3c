"""The pendant's web layer in-process: access control, the JSON API, teach targets that survive a restart."""
from __future__ import annotations

import json

import pytest
from starlette.testclient import TestClient
from starlette.websockets import WebSocketDisconnect

from runtime.errors import UserError
from runtime.pendant.arm import build_arm
from runtime.pendant.session import Session
from runtime.pendant.targets import TargetError, TeachStore, to_rasm
from runtime.pendant.web import create_app

TOKEN = "s3cret-token-value"
JSON = {"Content-Type": "application/json"}


@pytest.fixture
def make(tmp_path, model):
    made = []

    def build(token=None, hosts=None):
        arm = build_arm(sim=True, model=model)
        session = Session(arm, TeachStore(tmp_path / "targets.json", model), tmp_path / "programs")
        made.append(session)
        return session, TestClient(create_app(session, token=token, loopback_hosts=hosts))
    yield build
    for s in made:
        s.close()


def test_without_the_token_every_request_and_socket_is_refused(make):
    _, client = make(token=TOKEN)
    for path in ("/", "/api/state", "/static/app.js"):
        assert client.get(path).status_code == 401
    assert client.post("/api/stop", json={}).status_code == 401
    assert client.get("/api/state", headers={"Authorization": "Bearer wrong-token-xx"}).status_code == 401
    with pytest.raises(WebSocketDisconnect):
        with client.websocket_connect("/ws") as ws:
            ws.receive_json()
    assert client.get("/api/state", headers={"Authorization": f"Bearer {TOKEN}"}).status_code == 200


def test_opening_the_printed_address_sets_a_cookie_that_then_authorises(make):
    _, client = make(token=TOKEN)
    page = client.get(f"/?token={TOKEN}")
    assert page.status_code == 200 and "STOP" in page.text
    assert client.get("/api/state").json()["state"] == "idle"  # the cookie now rides along
    with client.websocket_connect("/ws") as ws:
        assert ws.receive_json()["type"] == "hello"


def test_foreign_origins_and_hosts_are_refused(make):
    _, client = make(hosts={"testserver"})
    with pytest.raises(WebSocketDisconnect):
        with client.websocket_connect("/ws", headers={"Origin": "http://evil.example"}) as ws:
            ws.receive_json()
    assert client.post("/api/stop", json={}, headers={"Origin": "http://evil.example"}).status_code == 403
    assert client.get("/api/state", headers={"Host": "rebound.example"}).status_code == 401
    with client.websocket_connect("/ws", headers={"Origin": "http://testserver"}) as ws:
        assert ws.receive_json()["type"] == "hello"
        assert ws.receive_json()["type"] == "state"


def test_posts_must_be_json(make):
    _, client = make()
    r = client.post("/api/stop", content=b"reason=x", headers={"Content-Type": "application/x-www-form-urlencoded"})
    assert r.status_code == 400 and "application/json" in r.json()["error"]


def test_socket_streams_state_and_a_closed_socket_holds_its_motion(make):
    session, client = make()
    with client.websocket_connect("/ws") as ws:
        hello = ws.receive_json()
        assert hello["limits"]["manual_tool_speed_mm_s"] == 250
        ws.send_text(json.dumps({"type": "move", "axis": 0, "value": 80}))
        for _ in range(5):
            state = ws.receive_json()
        assert state["state"] == "jogging" and state["joints"][0] > 0
    for _ in range(100):
        if session.state == "idle":
            break
        import time
        time.sleep(0.01)
    assert "disconnected" in session.reason and session.gate.joints()[0] < 79


def test_targets_api_records_renames_reorders_deletes_and_saves_a_program(make, tmp_path):
    session, client = make()
    for _ in range(3):
        assert client.post("/api/targets", json={}).status_code == 200
    names = [t["name"] for t in client.get("/api/targets").json()["targets"]]
    assert names == ["p1", "p2", "p3"]
    assert client.patch("/api/targets/p2", json={"name": "pick"}).status_code == 200
    assert client.patch("/api/targets/p3", json={"name": "open"}).status_code == 400
    client.post("/api/targets/order", json={"order": ["p3", "pick", "p1"]})
    client.delete("/api/targets/p1")
    assert [t["name"] for t in client.get("/api/targets").json()["targets"]] == ["p3", "pick"]
    saved = client.post("/api/targets/save", json={"name": "job"}).json()
    assert saved["instructions"] >= 3 and (tmp_path / "programs" / "job.rbin").stat().st_size == saved["bytes"]
    assert "MOVJ p3" in (tmp_path / "programs" / "job.rasm").read_text()
    bad = client.post("/api/program?name=x.rbin", content=b"garbage", headers={"Content-Type": "application/octet-stream"})
    assert bad.status_code == 400 and "not a RASM binary" in bad.json()["error"]


def test_targets_survive_a_restart_and_a_corrupt_file_is_reported(tmp_path, model):
    store = TeachStore(tmp_path / "t.json", model)
    store.record([10, 20, 30, -90, 0], 30.0)
    store.record([0, 0, 0, -90, 0], 100.0, name="grab")
    again = TeachStore(tmp_path / "t.json", model)
    assert [(t.name, t.joints, t.gripper) for t in again.list()] == \
        [("p1", (10.0, 20.0, 30.0, -90.0, 0.0), 30.0), ("grab", (0.0, 0.0, 0.0, -90.0, 0.0), 100.0)]
    with pytest.raises(TargetError):
        again.record([0, 0, 0, -90, 0], 30.0, name="grab")
    with pytest.raises(TargetError, match="joint1"):
        again.record([170, 0, 0, -90, 0], 30.0)
    (tmp_path / "t.json").write_text('{"targets": [\n  {"name": "x",}\n]}')
    with pytest.raises(UserError) as err:
        TeachStore(tmp_path / "t.json", model)
    assert err.value.line == 2 and "t.json" in str(err.value)


def test_taught_program_assembles_and_visits_the_targets_in_order(tmp_path, model):
    from runtime.rasm.assembler import assemble
    from runtime.rasm.binary import load_program
    store = TeachStore(tmp_path / "t.json", model)
    for q, g in (([0, 10, 20, -90, 0], 30), ([30, 10, 20, -90, 0], 30), ([30, 10, 20, -90, 0], 120)):
        store.record(q, g)
    source = to_rasm(store.list(), "job", model)
    program = load_program(assemble(source, model, filename="job.rasm").to_bytes(), model)
    assert source.count("MOVJ") == 3 and source.count("GRIP") == 2
    assert len(program.code) >= 6
