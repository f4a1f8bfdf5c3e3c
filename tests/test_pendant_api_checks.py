"""The pendant's JSON API and socket refuse what they cannot do with a message, and change nothing then."""
from __future__ import annotations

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
