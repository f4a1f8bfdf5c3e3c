"""Runs of linear moves planned at once, for the preview of long programs.

The gate plans a linear move from where the arm is: the start's Cartesian form (planner.target_of), the
sampled path (sample_linear), IK on the start's branch (solve_path), the path's checks, the timing
(timed_segments), and the check of every segment's joint path (checks.joint_path_problems). For a drawing of
100 000 short MoveL's, almost all of that time is numpy's overhead per call on a few samples.

`plan_linear_runs` takes the same steps for many moves at once: runs of consecutive linear moves, each run
from its own start (where the arm is, or the joints a joint move before the run ends at: a drawing's pen
lifts), each move from where the one before ends, every step done once for all the moves that have the same
number of samples. The functions and the arithmetic are the gate's, and the kinematics computes each row of
a batch alike whatever the batch, so every move gets the plan the gate would make for it alone (a test
compares them bit for bit). A run ends before the first move the gate would refuse or plan some other way;
the gate then plans that move itself and refuses it with its own message.

Where the moves of a run start is a fixed point: a move ends at the IK of its target on its path's branch,
and the next starts from there. A few rounds settle it, each working out again only the moves whose start
moved; only the moves whose start is settled are kept.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple, Sequence

import numpy as np

from ..kinematics import Kinematics
from ..robot import CartesianTarget, Speed
from . import planner
from .checks import joint_path_sample_counts, joint_path_samples, points_flagged, within_limits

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
    return plan_linear_runs(kin, gripper_deg, [(start_joints, targets)], speed)


def plan_linear_runs(kin: Kinematics, gripper_deg: float,
                     runs: Sequence[tuple[Sequence[float], Sequence[CartesianTarget]]],
                     speed: Speed) -> list[PlannedMove]:
    """plan_linear_run for several runs, each (start joints, targets): the plans of each run's first moves,
    up to the first the gate would refuse or plan otherwise, run after run."""
    runs = [(np.asarray(start, dtype=np.float64).reshape(5), list(targets)) for start, targets in runs if targets]
    if not runs or not all(math.isfinite(v) and v > 0 for v in (speed.linear_mm_s, speed.linear_accel_mm_s2)):
        return []
    targets = [t for _, run in runs for t in run]
    opens = np.zeros(len(targets), dtype=bool)  # the first move of each run
    opens[np.cumsum([0] + [len(run) for _, run in runs[:-1]])] = True
    goal = _arrays(targets)
    starts, first, branches, good = _settle_starts(kin, np.array([start for start, _ in runs]), goal, opens)
    segments = _segments(kin, starts, first, goal, branches, good, opens, float(gripper_deg), speed)
    keep = _run_prefixes(np.array([s is not None for s in segments], dtype=bool), opens)
    start_rows = starts.tolist()
    return [PlannedMove(tuple(start_rows[i]), float(gripper_deg), targets[i], speed, segments[i])
            for i in np.flatnonzero(keep).tolist()]


def _run_prefixes(ok: np.ndarray, opens: np.ndarray) -> np.ndarray:
    """The moves of each run before the first one not ok (runs begin where `opens`)."""
    bad = np.cumsum(~ok)
    first = np.flatnonzero(opens)
    before = bad[first] - (~ok[first])  # the moves not ok before each run
    return bad - before[np.cumsum(opens) - 1] == 0


def _settle_starts(kin: Kinematics, run_starts: np.ndarray, goal: "_Poses", opens: np.ndarray):
    """(start joints (n,5), their Cartesian poses, branch indices (n,), good (n,)): each move's start, its
    pose and its path's branch, and whether all three are settled and usable (a finite start, a branch)."""
    n = len(opens)
    run_of = np.cumsum(opens) - 1
    run_branches = _branches(kin, _Poses(*planner.target_arrays(kin, run_starts)), run_starts)
    ends = _solve(kin, goal, run_branches[run_of])  # a first guess: the target on the run's branch
    starts = np.empty((n, 5))
    starts[opens] = run_starts
    first = _Poses(np.full((n, 3), np.nan), np.full(n, np.nan), np.full(n, np.nan))
    branches = np.full(n, -1)
    dirty = np.arange(n)
    for _ in range(MAX_ROUNDS):
        follow = dirty[~opens[dirty]]
        starts[follow] = ends[follow - 1]
        rows = dirty[np.all(np.isfinite(starts[dirty]), axis=1)]  # (after an unreachable target: not usable)
        branches[dirty] = -1
        poses = planner.target_arrays(kin, starts[rows])
        first.positions[rows], first.pitch[rows], first.roll[rows] = poses
        branches[rows] = _branches(kin, _Poses(*poses), starts[rows])
        new_ends = _solve(kin, _last_samples(_at(first, dirty), _at(goal, dirty)), branches[dirty])
        moved = ~np.all(new_ends == ends[dirty], axis=1)  # (a NaN end always counts as moved)
        ends[dirty] = new_ends
        dirty = dirty[moved] + 1  # the moves that start where these end
        dirty = dirty[dirty < n]
        dirty = dirty[~opens[dirty]]
        if not len(dirty):
            break
    good = branches >= 0
    good[dirty] = False  # not settled after the last round
    return starts, first, branches, good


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


def _last_samples(start: _Poses, end: _Poses) -> _Poses:
    """The last sample of each path from start to end, as sample_linear computes it (at t = 1)."""
    t = 1.0
    return _Poses(start.positions + t * (end.positions - start.positions),
                  start.pitch + (end.pitch - start.pitch) * t, start.roll + (end.roll - start.roll) * t)


def _solve(kin: Kinematics, poses: _Poses, branches: np.ndarray) -> np.ndarray:
    """IK of each pose on its branch (an index into planner.BRANCHES; NaN for -1): (n,5), NaN where out of reach."""
    out = np.full((len(branches), 5), np.nan)
    for b in np.unique(branches[branches >= 0]).tolist():
        rows = np.flatnonzero(branches == b)
        out[rows] = kin.ik_batch(poses.positions[rows], poses.pitch[rows], poses.roll[rows],
                                 *planner.BRANCHES[b])[0]
    return out


def _branches(kin: Kinematics, starts: _Poses, start_joints: np.ndarray) -> np.ndarray:
    """planner.path_branch for every start: the index of the branch, -1 where none reaches it."""
    gaps = np.full((len(planner.BRANCHES), len(start_joints)), np.inf)
    if not len(start_joints):
        return np.full(0, -1)
    for i, branch in enumerate(planner.BRANCHES):
        joints, ok = kin.ik_batch(starts.positions, starts.pitch, starts.roll, *branch)
        gap = np.max(np.abs(joints - start_joints), axis=1)
        gaps[i, ok] = gap[ok]
    best = np.argmin(gaps, axis=0)  # the first of equal gaps, as path_branch keeps it
    best[~np.isfinite(gaps.min(axis=0))] = -1
    return best


def _segments(kin: Kinematics, starts: np.ndarray, first: _Poses, last: _Poses, branches: np.ndarray,
              good: np.ndarray, opens: np.ndarray, gripper_deg: float,
              speed: Speed) -> list[tuple[planner.Segment, ...] | None]:
    """Each move's segments (from `first`, the start poses, to `last`, the targets), None for a move the
    gate would refuse or plan otherwise, or one that does not start where the move before it ends."""
    counts = planner.sample_counts(first.positions, last.positions, first.pitch, last.pitch, first.roll, last.roll)
    usable = good & np.isfinite(counts) & (counts <= planner.MAX_PATH_SAMPLES)
    segments: list[tuple[planner.Segment, ...] | None] = [None] * len(usable)
    for count in np.unique(counts[usable]).tolist():
        rows = np.flatnonzero(usable & (counts == count))
        _plan_group(kin, rows, int(count), first, last, starts, branches, gripper_deg, speed, segments)
    planned = np.flatnonzero([s is not None for s in segments])
    for i in planned[_joint_paths_fail(kin, starts[planned], [segments[i] for i in planned])].tolist():
        segments[i] = None
    for i in planned.tolist():  # the gate's next move must start where this plan leaves the arm
        nxt = i + 1
        if nxt < len(segments) and not opens[nxt] and segments[i] is not None and segments[nxt] is not None:
            end = segments[i][-1].joints_deg if segments[i] else tuple(starts[i].tolist())
            if end != tuple(starts[nxt].tolist()):
                segments[nxt] = None
    return segments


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
    for b in np.unique(branches[rows]).tolist():
        sel = np.flatnonzero(branches[rows] == b)
        q, reached = kin.ik_batch(positions[sel].reshape(-1, 3), pitch[sel].reshape(-1), roll[sel].reshape(-1),
                                  *planner.BRANCHES[b])
        joints[sel], ok[sel] = q.reshape(len(sel), count, 5), reached.reshape(len(sel), count)
    drivable = ok.all(axis=1) & within_limits(kin.model, joints).all(axis=1)
    drivable &= np.max(np.abs(np.diff(joints, axis=1)), axis=(1, 2)) <= planner.MAX_STEP_DEG
    arc = np.cumsum(np.linalg.norm(np.diff(positions, axis=1), axis=2), axis=1)[:, -1]
    drivable &= arc > 0  # on the spot: timed by the joints, left to the gate
    keep = np.flatnonzero(drivable)
    planned = planner.timed_segments_batch(kin, positions[keep], pitch[keep], roll[keep], joints[keep],
                                           starts[rows[keep]], gripper_deg, speed)
    for k, segments in zip(keep.tolist(), planned):
        out[int(rows[k])] = tuple(segments)


def _joint_paths_fail(kin: Kinematics, starts: np.ndarray, segments: Sequence[tuple[planner.Segment, ...]]) -> np.ndarray:
    """Which moves fail the gate's check of every segment's joint path (joint_path_problems): (m,) bool."""
    per_move = np.array([len(segs) for segs in segments], dtype=int)
    fails = np.zeros(len(segments), dtype=bool)
    if not per_move.sum():
        return fails
    move_of = np.repeat(np.arange(len(segments)), per_move)
    end = np.array([seg.joints_deg for segs in segments for seg in segs], dtype=np.float64)
    begin = np.empty_like(end)  # a move's first segment starts at its start, the others where the last ended
    begin[1:] = end[:-1]
    first = np.concatenate([[0], np.cumsum(per_move)[:-1]])[per_move > 0]
    begin[first] = starts[per_move > 0]
    bad = ~within_limits(kin.model, end)
    samples = joint_path_sample_counts(begin, end)
    for n in np.unique(samples).tolist():
        rows = np.flatnonzero(samples == n)
        qs = joint_path_samples(begin[rows], end[rows], n)
        flagged = points_flagged(kin, kin.frame_points_batch(qs.reshape(-1, 5))).reshape(len(rows), n)
        bad[rows] |= flagged.any(axis=1)
    fails[np.unique(move_of[bad])] = True
    return fails
