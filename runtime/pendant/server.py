"""The pendant's HTTP server (the one module that uses uvicorn): claim the port, then serve the app on it.

The port is claimed first, on its own, so that a busy port is refused before the arm is opened or
anything claims to be serving. SIGTERM and SIGINT end `serve` normally, so the caller's clean-up (stop
the arm, close the camera and the bus) runs: uvicorn's own handlers would re-raise the signal after its
shutdown, and SIGTERM's default action would then end the process before any of that.
"""
from __future__ import annotations

import signal
import socket
import threading
from typing import Any

import uvicorn

from ..errors import UserError


def listen(host: str, port: int) -> socket.socket:
    """A listening socket on host:port, or a UserError saying why there cannot be one."""
    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    try:
        return socket.create_server((host, port), family=family, reuse_port=False)
    except OSError as exc:
        raise UserError(f"cannot listen on {host}:{port}: {exc.strerror or exc}") from None


def serve(app: Any, listener: socket.socket) -> bool:
    """Serve the ASGI app on the listening socket until SIGTERM or SIGINT (a second one: at once, without
    waiting for open connections). False if the server never started."""
    host, port = listener.getsockname()[:2]
    # No WebSocket pings: the page's own heartbeats say whether it is alive, and the watchdog acts on them.
    server = uvicorn.Server(uvicorn.Config(app, host=host, port=port, log_level="warning",
                                           ws_ping_interval=None, lifespan="off"))

    def end(signum, frame) -> None:
        if server.should_exit:
            server.force_exit = True
        server.should_exit = True

    # Off the main thread uvicorn leaves the signals alone, so these handlers stay in charge.
    thread = threading.Thread(target=server.run, kwargs={"sockets": [listener]}, name="pendant-http")
    previous = {sig: signal.signal(sig, end) for sig in (signal.SIGTERM, signal.SIGINT)}
    try:
        thread.start()
        while thread.is_alive():
            thread.join(0.5)  # a timed wait, so the handlers (SIGUSR1's too) run on time
    finally:
        server.should_exit = True
        thread.join()
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    return bool(server.started)
