"""Preview of a trajectory: the arm from the URDF, moving along the path, in a browser.

    write_html(trajectory, markers, failed, path)   one self-contained HTML file (works offline, file://)
    serve(trajectory, markers, failed, port=None)   a meshcat viewer on 127.0.0.1 until Ctrl-C / SIGTERM
    LiveView(model)                                 a viewer that follows a running arm: update(joints, gripper)

The trajectory is `runtime.motion.trajectory.simulate(program, model)`: the program run through the real
interpreter and motion gate, so what is previewed is what the robot does. This package is the only one
that imports meshcat (in `visualizer`).
"""
from __future__ import annotations

from .live import LiveView, serve
from .overlay import FailedPath, Marker, markers_from_trajectory
from .static import html, write_html
from .visualizer import PreviewError

__all__ = ["write_html", "html", "serve", "LiveView", "Marker", "FailedPath", "markers_from_trajectory",
           "PreviewError"]
