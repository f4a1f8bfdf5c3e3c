"""The preview as one self-contained HTML file: no server, no network, opens from file://."""
from __future__ import annotations

from pathlib import Path
from typing import Sequence

from robot_description import RobotModel, load
from runtime.cliutil import write_output
from runtime.motion.trajectory import Trajectory

from .draw import build
from .overlay import FailedPath, Marker
from .visualizer import HtmlSink, Scene


def html(trajectory: Trajectory, markers: Sequence[Marker] = (), failed: Sequence[Marker | FailedPath] = (),
         speed_factor: float = 1.0, model: RobotModel | None = None, title: str = "Trajectory preview") -> str:
    sink = HtmlSink()
    build(Scene(sink), model or load(), trajectory, markers, failed, speed_factor)
    return sink.html(title)


def write_html(trajectory: Trajectory, markers: Sequence[Marker], failed: Sequence[Marker | FailedPath],
               path: str | Path, speed_factor: float = 1.0, model: RobotModel | None = None,
               title: str | None = None) -> Path:
    """Write the preview to `path` atomically; the animation plays when the file is opened."""
    path = Path(path)
    text = html(trajectory, markers, failed, speed_factor, model, title or f"Preview: {path.stem}")
    write_output(path, text.encode("utf-8"))  # mode as for any new file: one to share
    return path
