"""The pendant's server: `armctl pendant` ends cleanly on SIGTERM and SIGINT, and off the loopback address
prints the token every request then needs; `server.start` serves from a thread until stopped."""
from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
import urllib.error
import urllib.request
from pathlib import Path

import pytest

from processes import free_port

ROOT = Path(__file__).resolve().parent.parent
BIN = Path(sys.executable).parent


def _start(tmp_path: Path, host: str, *extra: str) -> tuple[subprocess.Popen, int, list[str]]:
    port = free_port(host)
    argv = [str(BIN / "armctl"), "pendant", "--sim", "--host", host, "--port", str(port),
            "--data-dir", str(tmp_path), *extra]
    proc = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=ROOT)
    banner = [proc.stdout.readline()]
    if host != "127.0.0.1":
        banner.append(proc.stdout.readline())
    assert "pendant:" in banner[0], banner[0] + proc.stderr.read()
    return proc, port, banner


def _get(url: str, token: str | None = None) -> int:
    req = urllib.request.Request(url)
    if token:
        req.add_header("Authorization", f"Bearer {token}")
    try:
        with urllib.request.urlopen(req, timeout=5) as r:
            json.loads(r.read())
            return r.status
    except urllib.error.HTTPError as exc:
        return exc.code


def _answering(url: str, token: str | None = None) -> int:
    for _ in range(200):
        try:
            return _get(url, token)
        except (urllib.error.URLError, ConnectionError):
            time.sleep(0.05)
    raise AssertionError(f"{url} never answered")


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_a_signal_ends_the_server_cleanly(tmp_path, sig):
    proc, port, _ = _start(tmp_path, "127.0.0.1")
    try:
        assert _answering(f"http://127.0.0.1:{port}/api/state") == 200
        proc.send_signal(sig)
        out, err = proc.communicate(timeout=20)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0, err
    assert "Traceback" not in err and "Traceback" not in out
    with pytest.raises((urllib.error.URLError, ConnectionError)):
        _get(f"http://127.0.0.1:{port}/api/state")  # the port is given back


def test_off_the_loopback_address_the_printed_token_is_required(tmp_path):
    host = "127.0.0.2"  # reachable here, but not the default address: it needs a token
    proc, port, banner = _start(tmp_path, host)
    try:
        assert "?token=" in banner[0]
        token = banner[0].rsplit("?token=", 1)[1].strip()
        assert f"every request needs the token {token}" in banner[1]
        url = f"http://{host}:{port}/api/state"
        assert _answering(url) == 401
        assert _get(url, token) == 200
    finally:
        proc.terminate()
        proc.communicate(timeout=20)
    assert proc.returncode == 0


def test_a_background_server_answers_until_stopped_and_gives_the_port_back():
    from runtime.pendant.server import listen, start

    async def app(scope, receive, send):
        await send({"type": "http.response.start", "status": 200,
                    "headers": [(b"content-type", b"application/json")]})
        await send({"type": "http.response.body", "body": b"{}"})

    server = start(app, listen("127.0.0.1", 0))
    try:
        assert server.started and _get(f"http://127.0.0.1:{server.port}/") == 200
    finally:
        server.stop()
        server.join()
    assert not server.running(0)
    listen("127.0.0.1", server.port).close()  # free again
