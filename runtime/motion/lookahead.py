"""A run of linear moves planned at once, for the preview of long programs.

The gate plans a linear move from where the arm is: the start's Cartesian form (planner.target_of), the
sampled path (sample_linear), IK on the start's branch (solve_path), the path's checks, the timing
(timed_segments), and the check of every segment's joint path (checks.joint_path_problems). For a drawing of
100 000 short MoveL's, almost all of that time is numpy's overhead per call on a few samples.

`plan_linear_run` takes the same steps for a whole run of consecutive moves, each from where the one before
ends, with each step done once for every move that has the same number of samples. The functions and the
arithmetic are the gate's, and the kinematics computes each row of a batch alike whatever the batch, so
every move gets the plan the gate would make for it alone (a test compares them bit for bit). The run ends
before the first move the gate would refuse, or plan some other way; the gate then plans that move itself
and refuses it with its own message.

Where the moves start is a fixed point: a move ends at the IK of its target on its path's branch, and the
next starts from there. A few rounds settle it; only the moves whose start is settled are kept.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple, Sequence

import numpy as np

from ..kinematics import Kinematics
from ..robot import CartesianTarget, Speed
from . import planner
from .checks import joint_path_sample_counts, joint_path_samples, points_flagged

MAX_ROUNDS = 4


class PlannedMove(NamedTuple):
    """A linear move to `target`, planned from `start_joints` with the gripper at `gripper_deg`."""

    start_joints: tuple[float, ...]
    gripper_deg: float
    target: CartesianTarget
    speed: Speed
    segments: tuple[planner.Segment, ...]


def plan_linear_run(kin: Kinematics, start_joints, gripper_deg: float, targets: Sequence[CartesianTarget],
                    speed: Speed) -> list[PlannedMove]:
    """Plans for `targets` reached one after another by linear moves from `start_joints`: the first ones, up
    to the first the gate would refuse (or one it plans otherwise: a path of zero length)."""
    if not targets or not all(math.isfinite(v) and v > 0 for v in (speed.linear_mm_s, speed.linear_accel_mm_s2)):
        return []
    start = np.asarray(start_joints, dtype=np.float64).reshape(5)
    goal = _arrays(targets)
    run = _settle_starts(kin, start, goal)
    if run is None:
        return []
    starts, first, branches = run
    segments = _segments_of_run(kin, starts, first, _take(goal, len(starts)), branches, float(gripper_deg), speed)
    return [PlannedMove(tuple(start_i), float(gripper_deg), target, speed, segs)
            for start_i, target, segs in zip(starts[: len(segments)].tolist(), targets, segments)]


def _settle_starts(kin: Kinematics, start: np.ndarray, goal: "_Poses"):
    """(start joints (m,5), their Cartesian poses, branch indices (m,)) of the first m moves whose starts
    are settled, or None when the first move has no branch. Each round works out again only the moves whose
    start moved in the round before."""
    branch0 = planner.path_branch(kin, planner.target_of(kin, start), start)
    if branch0 is None:
        return None
    count = len(goal.pitch)
    ends = _solve(kin, goal, np.full(count, planner.BRANCHES.index(branch0)))  # a first guess
    starts = np.vstack([start[None, :], ends[:-1]])
    first = _Poses(np.empty((count, 3)), np.empty(count), np.empty(count))
    branches = np.full(count, -1)
    dirty = np.arange(count)
    for _ in range(MAX_ROUNDS):
        starts[dirty[dirty > 0]] = ends[dirty[dirty > 0] - 1]
        count = min(count, _finite_rows(starts[:count]))
        dirty = dirty[dirty < count]
        poses = planner.target_arrays(kin, starts[dirty])
        first.positions[dirty], first.pitch[dirty], first.roll[dirty] = poses
        branches[dirty] = _branches(kin, _Poses(*poses), starts[dirty])
        count = min(count, _leading(branches[:count] >= 0))
        if count == 0:
            return None
        dirty = dirty[dirty < count]
        new_ends = _solve(kin, _last_samples(_at(first, dirty), _at(goal, dirty)), branches[dirty])
        moved = ~np.all(new_ends == ends[dirty], axis=1)  # (a NaN end always counts as moved)
        ends[dirty] = new_ends
        dirty = dirty[moved] + 1  # the moves that start where these end
        dirty = dirty[dirty < count]
        if not len(dirty):
            return starts[:count], _take(first, count), branches[:count]
    settled = int(dirty[0])  # the first move whose start is not settled
    return starts[:settled], _take(first, settled), branches[:settled]


def _leading(flags: np.ndarray) -> int:
    """How many of the first flags are all true."""
    return int(np.argmin(flags)) if not flags.all() else len(flags)


def _finite_rows(a: np.ndarray) -> int:
    return _leading(np.all(np.isfinite(a), axis=1))


@dataclass(frozen=True)
class _Poses:
    positions: np.ndarray  # (n,3)
    pitch: np.ndarray  # (n,)
    roll: np.ndarray  # (n,)


def _arrays(targets: Sequence[CartesianTarget]) -> _Poses:
    return _Poses(np.array([t.position_mm for t in targets], dtype=np.float64).reshape(-1, 3),
                  np.array([t.pitch_deg for t in targets], dtype=np.float64),
                  np.array([t.roll_deg for t in targets], dtype=np.float64))


def _at(poses: _Poses, rows: np.ndarray) -> _Poses:
    return _Poses(poses.positions[rows], poses.pitch[rows], poses.roll[rows])


def _take(poses: _Poses, count: int) -> _Poses:
    return _Poses(poses.positions[:count], poses.pitch[:count], poses.roll[:count])


def _last_samples(start: _Poses, end: _Poses) -> _Poses:
    """The last sample of each path from start to end, as sample_linear computes it (at t = 1)."""
    t = 1.0
    return _Poses(start.positions + t * (end.positions - start.positions),
                  start.pitch + (end.pitch - start.pitch) * t, start.roll + (end.roll - start.roll) * t)


def _solve(kin: Kinematics, poses: _Poses, branches: np.ndarray) -> np.ndarray:
    """IK of each pose on its branch (an index into planner.BRANCHES): (n,5), NaN where out of reach."""
    out = np.full((len(branches), 5), np.nan)
    for b in np.unique(branches):
        rows = np.flatnonzero(branches == b)
        out[rows] = kin.ik_batch(poses.positions[rows], poses.pitch[rows], poses.roll[rows],
                                 *planner.BRANCHES[int(b)])[0]
    return out


def _branches(kin: Kinematics, starts: _Poses, start_joints: np.ndarray) -> np.ndarray:
    """planner.path_branch for every start: the index of the branch, -1 where none reaches it."""
    gaps = np.full((len(planner.BRANCHES), len(start_joints)), np.inf)
    for i, branch in enumerate(planner.BRANCHES):
        joints, ok = kin.ik_batch(starts.positions, starts.pitch, starts.roll, *branch)
        gap = np.max(np.abs(joints - start_joints), axis=1)
        gaps[i, ok] = gap[ok]
    best = np.argmin(gaps, axis=0)  # the first of equal gaps, as path_branch keeps it
    best[~np.isfinite(gaps.min(axis=0))] = -1
    return best


def _segments_of_run(kin: Kinematics, starts: np.ndarray, first: "_Poses", last: "_Poses", branches: np.ndarray,
                     gripper_deg: float, speed: Speed) -> list[tuple[planner.Segment, ...]]:
    """Each move's segments (from `first`, the start poses, to `last`, the targets), for the moves before the
    first one the gate would refuse or plan otherwise."""
    counts = planner.sample_counts(first.positions, last.positions, first.pitch, last.pitch, first.roll, last.roll)
    usable = _leading(np.isfinite(counts) & (counts <= planner.MAX_PATH_SAMPLES))
    segments: list[tuple[planner.Segment, ...] | None] = [None] * usable
    for count in np.unique(counts[:usable]):
        rows = np.flatnonzero(counts[:usable] == count)
        _plan_group(kin, rows, int(count), first, last, starts, branches, gripper_deg, speed, segments)
    done = _leading(np.array([s is not None for s in segments], dtype=bool))
    done = min(done, _joint_paths_pass(kin, starts[:done], segments[:done]))
    for i in range(done - 1):  # the gate's next move must start where this plan leaves the arm
        end = segments[i][-1].joints_deg if segments[i] else tuple(starts[i])
        if end != tuple(starts[i + 1]):
            return segments[: i + 1]
    return segments[:done]


def _plan_group(kin: Kinematics, rows: np.ndarray, count: int, first: _Poses, last: _Poses, starts: np.ndarray,
                branches: np.ndarray, gripper_deg: float, speed: Speed, out: list) -> None:
    """Plan the moves `rows`, whose paths all have `count` samples; a move the gate would not plan this way
    keeps None in `out`."""
    t = np.linspace(0.0, 1.0, count)
    p0, p1 = first.positions[rows], last.positions[rows]
    positions = p0[:, None, :] + t[None, :, None] * (p1 - p0)[:, None, :]
    pitch = first.pitch[rows][:, None] + (last.pitch[rows] - first.pitch[rows])[:, None] * t[None, :]
    roll = first.roll[rows][:, None] + (last.roll[rows] - first.roll[rows])[:, None] * t[None, :]
    joints = np.full((len(rows), count, 5), np.nan)
    ok = np.zeros((len(rows), count), dtype=bool)
    for b in np.unique(branches[rows]):
        sel = np.flatnonzero(branches[rows] == b)
        q, reached = kin.ik_batch(positions[sel].reshape(-1, 3), pitch[sel].reshape(-1), roll[sel].reshape(-1),
                                  *planner.BRANCHES[int(b)])
        joints[sel], ok[sel] = q.reshape(len(sel), count, 5), reached.reshape(len(sel), count)
    m = kin.model
    drivable = ok.all(axis=1) & np.all((joints >= np.asarray(m.lower_deg) - 1e-9) &
                                       (joints <= np.asarray(m.upper_deg) + 1e-9), axis=(1, 2))
    drivable &= np.max(np.abs(np.diff(joints, axis=1)), axis=(1, 2)) <= planner.MAX_STEP_DEG
    arc = np.cumsum(np.linalg.norm(np.diff(positions, axis=1), axis=2), axis=1)[:, -1]
    drivable &= arc > 0  # on the spot: timed by the joints, left to the gate
    keep = np.flatnonzero(drivable)
    planned = planner.timed_segments_batch(kin, positions[keep], pitch[keep], roll[keep], joints[keep],
                                           starts[rows[keep]], gripper_deg, speed)
    for k, segments in zip(keep.tolist(), planned):
        out[int(rows[k])] = tuple(segments)


def _joint_paths_pass(kin: Kinematics, starts: np.ndarray, segments: Sequence[tuple[planner.Segment, ...]]) -> int:
    """How many of the first moves pass the gate's check of every segment's joint path (joint_path_problems)."""
    per_move = np.array([len(segs) for segs in segments], dtype=int)
    if not per_move.sum():
        return len(segments)
    move_of = np.repeat(np.arange(len(segments)), per_move)
    end = np.array([seg.joints_deg for segs in segments for seg in segs], dtype=np.float64)
    begin = np.empty_like(end)  # a move's first segment starts at its start, the others where the last ended
    begin[1:] = end[:-1]
    first = np.concatenate([[0], np.cumsum(per_move)[:-1]])[per_move > 0]
    begin[first] = starts[per_move > 0]
    m = kin.model
    bad = ~np.all((end >= np.asarray(m.lower_deg) - 1e-9) & (end <= np.asarray(m.upper_deg) + 1e-9), axis=1)
    samples = joint_path_sample_counts(begin, end)
    for n in np.unique(samples).tolist():
        rows = np.flatnonzero(samples == n)
        qs = joint_path_samples(begin[rows], end[rows], n)
        flagged = points_flagged(kin, kin.frame_points_batch(qs.reshape(-1, 5))).reshape(len(rows), n)
        bad[rows] |= flagged.any(axis=1)
    return int(move_of[np.argmax(bad)]) if bad.any() else len(segments)
