"""`armctl pendant` start-up: a port in use is refused before anything claims to be serving."""
from __future__ import annotations

import socket


def test_busy_port_is_a_one_line_error_before_the_start_message(cmd):
    with socket.create_server(("127.0.0.1", 0)) as busy:
        port = busy.getsockname()[1]
        r = cmd("armctl", "pendant", "--sim", "--port", port, timeout=60)
    assert r.returncode == 2 and "open http" not in r.stdout
    assert f"cannot listen on 127.0.0.1:{port}" in r.stderr and len(r.stderr.strip().splitlines()) == 1


def test_on_every_address_it_prints_addresses_that_can_be_opened(tmp_path):
    import subprocess
    import sys
    import urllib.request
    from pathlib import Path

    from runtime.commands.pendant import addresses_to_open, own_addresses

    assert addresses_to_open([], 8080, "tok") == ["http://<this machine's address>:8080/?token=tok"]
    assert addresses_to_open(["10.1.2.3", "fd00::5"], 80, None) == ["http://10.1.2.3:80/", "http://[fd00::5]:80/"]
    with socket.socket() as s:
        s.bind(("0.0.0.0", 0))
        port = s.getsockname()[1]
    armctl = Path(sys.executable).parent / "armctl"
    proc = subprocess.Popen([str(armctl), "pendant", "--sim", "--host", "0.0.0.0", "--port", str(port),
                             "--data-dir", str(tmp_path)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        line = proc.stdout.readline()
        assert "open http://" in line and "0.0.0.0" not in line, line + proc.stderr.read()
        url = line.split("open ", 1)[1].strip()
        found = own_addresses()
        if not found:
            assert "<this machine's address>" in url
            return
        assert url.startswith(f"http://{found[0]}:{port}/?token=")
        with urllib.request.urlopen(url.replace("/?", "/api/state?"), timeout=10) as r:
            assert r.status == 200  # the printed address and token reach the pendant
    finally:
        proc.terminate()
        proc.communicate(timeout=20)
