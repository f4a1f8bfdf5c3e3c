"""The pendant's HTTP server (the one module that uses uvicorn): claim the port, then serve the app on it.

The port is claimed first, on its own, so that a busy port is refused before the arm is opened or
anything claims to be serving. `serve` is the command's (in the foreground); `start` serves from a thread
and returns (for benchmarks and tests). SIGTERM and SIGINT end `serve` normally, so the caller's clean-up (stop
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


class BackgroundServer:
    """The ASGI app served from a thread of its own (uvicorn leaves the signals alone off the main thread)."""

    def __init__(self, app: Any, listener: socket.socket):
        host, port = listener.getsockname()[:2]
        self.port: int = port
        # No WebSocket pings: the page's own heartbeats say whether it is alive, and the watchdog acts on them.
        self._server = uvicorn.Server(uvicorn.Config(app, host=host, port=port, log_level="warning",
                                                     ws_ping_interval=None, lifespan="off"))
        self._thread = threading.Thread(target=self._server.run, kwargs={"sockets": [listener]},
                                        name="pendant-http")
        self._thread.start()

    @property
    def started(self) -> bool:
        return bool(self._server.started)

    def wait_started(self) -> bool:
        """Wait until it serves (True) or has ended without serving (False)."""
        while self._thread.is_alive() and not self._server.started:
            self._thread.join(0.01)
        return self.started

    def running(self, timeout: float) -> bool:
        """Wait up to timeout; True while it still serves."""
        self._thread.join(timeout)
        return self._thread.is_alive()

    def stop(self) -> None:
        """Ask it to end (a second call: at once, without waiting for open connections); `join` waits."""
        if self._server.should_exit:
            self._server.force_exit = True
        self._server.should_exit = True

    def join(self) -> None:
        self._thread.join()


def start(app: Any, listener: socket.socket) -> BackgroundServer:
    """Serve the ASGI app on the listening socket from another thread; returns once it serves (or failed)."""
    server = BackgroundServer(app, listener)
    server.wait_started()
    return server


def serve(app: Any, listener: socket.socket) -> bool:
    """Serve the ASGI app on the listening socket until SIGTERM or SIGINT (a second one: at once, without
    waiting for open connections). False if the server never started. Call it from the main thread."""
    server = BackgroundServer(app, listener)
    previous = {sig: signal.signal(sig, lambda signum, frame: server.stop())
                for sig in (signal.SIGTERM, signal.SIGINT)}
    try:
        while server.running(0.5):  # a timed wait, so the handlers (SIGUSR1's too) run on time
            pass
    finally:
        server.stop()
        server.join()
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    return server.started
