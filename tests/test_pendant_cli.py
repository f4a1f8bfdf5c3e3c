"""`armctl pendant` start-up: a port in use is refused before anything claims to be serving."""
from __future__ import annotations

import socket


def test_busy_port_is_a_one_line_error_before_the_start_message(cmd):
    with socket.create_server(("127.0.0.1", 0)) as busy:
        port = busy.getsockname()[1]
        r = cmd("armctl", "pendant", "--sim", "--port", port, timeout=60)
    assert r.returncode == 2 and "open http" not in r.stdout
    assert f"cannot listen on 127.0.0.1:{port}" in r.stderr and len(r.stderr.strip().splitlines()) == 1
