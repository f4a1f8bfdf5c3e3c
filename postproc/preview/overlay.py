"""What is drawn over the arm: the targets as labelled markers, and what failed validation, in red."""
from __future__ import annotations

from dataclasses import dataclass
from typing import Iterable, Sequence

import numpy as np

from runtime.kinematics import Kinematics
from runtime.motion.trajectory import Trajectory

MERGE_MM = 0.5


@dataclass(frozen=True)
class Marker:
    """A target: a point (mm, base frame) with a label; `failed` draws it red."""

    label: str
    position_mm: tuple[float, float, float]
    failed: bool = False
    detail: str = ""  # why it failed, for the label


@dataclass(frozen=True)
class FailedPath:
    """A path segment that failed validation: the tool points along it (N,3 mm), drawn as a red line."""

    label: str
    points_mm: np.ndarray
    detail: str = ""


def markers_from_trajectory(trajectory: Trajectory, kin: Kinematics,
                            names: dict[int, str] | None = None) -> list[Marker]:
    """One marker where each motion instruction ended, labelled with its target name (by source line, from
    `names`) or `line N`; points visited twice share one marker. If the run ended early, a red marker shows
    where and why."""
    markers: list[Marker] = []
    for ev in trajectory.events:
        if ev.kind != "motion":
            continue
        joints, _ = trajectory.sample(ev.time_s)
        p = tuple(float(v) for v in kin.fk(joints)[:3, 3])
        label = (names or {}).get(ev.line) or (f"line {ev.line}" if ev.line is not None else ev.text)
        _add(markers, Marker(label, p))
    if not trajectory.finished:
        joints, _ = trajectory.sample(trajectory.duration_s)
        p = tuple(float(v) for v in kin.fk(joints)[:3, 3])
        markers.append(Marker("stopped", p, failed=True, detail=trajectory.outcome))
    return markers


def _add(markers: list[Marker], marker: Marker) -> None:
    for k, m in enumerate(markers):
        if not m.failed and np.linalg.norm(np.subtract(m.position_mm, marker.position_mm)) < MERGE_MM:
            if marker.label not in m.label.split(", "):
                markers[k] = Marker(f"{m.label}, {marker.label}", m.position_mm)
            return
    markers.append(marker)


def split(items: Iterable[Marker | FailedPath]) -> tuple[list[Marker], list[FailedPath]]:
    markers, paths = [], []
    for item in items:
        (paths if isinstance(item, FailedPath) else markers).append(item)
    return markers, paths


def as_failed(markers: Sequence[Marker]) -> list[Marker]:
    return [Marker(m.label, m.position_mm, True, m.detail) for m in markers]
