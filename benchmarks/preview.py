"""Write the offline preview of a long drawing program; print its size and the time of each phase.

    .venv/bin/python benchmarks/preview.py [--moves N] [--tolerance-mm T] [--json] [--keep FILE.html]
                                           [--against ROOT [--repeat R]]

The default, 100 000 moves, is the drawing of a class's pen-plotting lesson; RASM binaries beyond 65 536
instructions have wide (32-bit) records, so a drawing of a million moves converts, runs and is previewed
whole too.

The program is what RoboDK's curve follow or SVG drawing generates for a pen on the arm: strokes of short
MoveL's on the table (pen down at z = 30 mm, pointing straight down), lifted between strokes and moved to
the next with a MoveJ. Its joints come from this arm's IK, so every target is valid and the whole drawing is
checked and previewed. The phases are those of `postproc prog.py --html preview.html`: convert (read,
validate, emit), the trajectory (the RASM run through the interpreter and the motion gate), and the page.
With --gate the drawing's moves go straight to the motion gate (no RASM), and only the trajectory and
the page are timed. `--against ROOT` also times the trajectory by the code of another checkout (say, the
main branch before a change), each in turn in a fresh process, and prints the ratio.
"""
from __future__ import annotations

import argparse
import json
import math
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from postproc import convert, poses  # noqa: E402
from runtime.kinematics import default  # noqa: E402

PEN_Z_MM = 40.0
LIFT_MM = 10.0
STROKE_MOVES = 250
STEP_MM = 1.0


def drawing_points(moves: int) -> list[np.ndarray]:
    """Strokes (each an (n,3) array of tool points, mm) of a rose curve drawn in small pieces."""
    strokes, left, k = [], moves, 0
    while left > 0:
        n = min(STROKE_MOVES, left)
        centre = np.array([140.0 + 3 * math.cos(0.37 * k), 20 * math.sin(0.61 * k), PEN_Z_MM])
        radius = 11.0 + 3 * math.sin(k)
        t = np.arange(n + 1) * STEP_MM / radius + 0.3 * k
        pts = np.column_stack([radius * np.cos(3 * t) * np.cos(t), radius * np.cos(3 * t) * np.sin(t),
                               np.zeros_like(t)]) + centre
        strokes.append(pts)
        left -= n
        k += 1
    return strokes


def drawing_program(moves: int, name: str = "Drawing") -> str:
    """A RoboDK intermediate program drawing `moves` MoveL pieces, with the pen lifted between strokes."""
    kin = default()
    lines = ['r = RobotPost(r"""RASM_Dofbot5""",r"""Dofbot 5-axis""",5)', f'r.ProgStart(r"""{name}""")',
             "r.setSpeedJoints(60.000)", "r.setSpeed(40.000)", "r.MoveJ(None,[0,30,40,-70,0],None)"]

    def solve(points: np.ndarray) -> np.ndarray:
        q, ok = kin.ik_batch(points, np.full(len(points), 90.0), np.zeros(len(points)), False, 1)
        if not np.all(ok):
            raise ValueError("a drawing point is out of reach")
        return q

    def move(kind: str, q: np.ndarray) -> str:
        pose = "p(" + ",".join("%.4f" % v for v in poses.to_posepp(kin.fk(q))) + ")"
        return f"r.Move{kind}({pose},[" + ",".join("%.6f" % v for v in q) + "],[0,0,0])"

    for k, stroke in enumerate(drawing_points(moves)):
        up = stroke[[0, -1]] + [0.0, 0.0, LIFT_MM]
        q_up, q = solve(up), solve(stroke)
        lines.append(f'r._TargetName = r"""Stroke{k}"""')
        lines.append(move("J", q_up[0]))
        lines.append(move("L", q[0]))
        lines.extend(move("L", qi) for qi in q[1:])
        lines.append(move("L", q_up[1]))
    lines += [f'r.ProgFinish(r"""{name}""")', f'r.ProgSave(r"""C:/out""",r"""{name}""")']
    return "\n".join(lines) + "\n"


def gate_trajectory(moves: int, model):
    """The drawing's motion recorded from the real motion gate, without the RASM binary in between (the
    trajectory and the page alone): the same MoveJ lifts and MoveL pieces at the program's speeds, and a
    marker per move's end."""
    from postproc.preview import Marker
    from runtime.motion import planner
    from runtime.motion.trajectory import record_motion
    from runtime.robot import Speed

    kin = default()
    speed = Speed(joint_deg_s=60.0, linear_mm_s=40.0)
    strokes = drawing_points(moves)
    markers = []

    def solve(points):
        q, ok = kin.ik_batch(points, np.full(len(points), 90.0), np.zeros(len(points)), False, 1)
        return q

    def drive(gate):
        gate.move_joints([0, 30, 40, -70, 0], speed)
        for k, stroke in enumerate(strokes):
            up = solve(stroke[[0, -1]] + [0.0, 0.0, LIFT_MM])
            gate.move_joints(up[0].tolist(), speed)
            for q in solve(stroke):
                gate.move_linear(planner.target_of(kin, q), speed)
            gate.move_linear(planner.target_of(kin, up[1]), speed)
            markers.extend(Marker(f"Stroke{k}", tuple(p)) for p in stroke)

    return record_motion(model, drive), markers


def gate_main(args) -> None:
    from postproc.preview import command
    from robot_description import load

    model = load()
    t0 = time.perf_counter()
    trajectory, markers = gate_trajectory(args.moves, model)
    t1 = time.perf_counter()
    page = command.html_page(trajectory, markers, [], "drawing.html", model=model, tolerance_mm=args.tolerance_mm)
    t2 = time.perf_counter()
    if args.keep:
        Path(args.keep).write_text(page)
    out = {"moves": args.moves, "through": "gate", "outcome": trajectory.outcome,
           "robot_time_s": round(trajectory.duration_s, 1), "segments": len(trajectory.segments),
           "markers": len(markers), "html_bytes": len(page.encode()),
           "seconds": {"trajectory": round(t1 - t0, 2), "page": round(t2 - t1, 2)}}
    out.update(against_limits(args.moves, t1 - t0, t2 - t1, len(page.encode())))
    if args.json:
        print(json.dumps(out))
        return
    print(f"preview benchmark (through the gate): {args.moves} moves, {trajectory.duration_s:.0f} s of robot "
          f"time in {len(trajectory.segments)} servo commands")
    print_against_limits(out)


# The trajectory of a drawing (converted, then from_conversion: assembled, loaded, run, its markers) by the
# code of one checkout, in a fresh process: seconds (JSON)
_TRAJECTORY = """
import json, sys, time
sys.path.insert(0, sys.argv[2])
from postproc import convert
from postproc.preview.conversion import from_conversion
from robot_description import load
model = load()
result = convert.convert_file(sys.argv[1])
t0 = time.perf_counter()
from_conversion(result, model)
print(json.dumps({"trajectory": time.perf_counter() - t0}))
"""


def side_by_side(source: Path, against: str, repeat: int) -> dict:
    """The trajectory by this checkout and by `against` in turn (ABAB..., then BABA...): the medians and
    the median of the per-pair ratios."""
    here = str(Path(__file__).resolve().parent.parent)
    runs: dict[str, list[float]] = {"here": [], "against": []}
    for k in range(repeat):
        order = (("here", here), ("against", against)) if k % 2 == 0 else (("against", against), ("here", here))
        for name, root in order:
            done = subprocess.run([sys.executable, "-W", "ignore", "-c", _TRAJECTORY, str(source), root],
                                  capture_output=True, text=True, check=True)
            runs[name].append(json.loads(done.stdout.strip().splitlines()[-1])["trajectory"])
    return {"root": against, "repeat": repeat, "trajectory_s": round(statistics.median(runs["here"]), 2),
            "against_trajectory_s": round(statistics.median(runs["against"]), 2),
            "speedup": round(statistics.median(a / h for h, a in zip(runs["here"], runs["against"])), 2)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--moves", type=int, default=100_000)
    ap.add_argument("--repeat", type=int, default=1)
    ap.add_argument("--tolerance-mm", type=float, default=None, help="decimation tolerance (default: the preview's)")
    ap.add_argument("--keep", metavar="FILE.html", help="also write the page here")
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--against", metavar="ROOT", help="also time the trajectory by the code of this checkout")
    ap.add_argument("--gate", action="store_true",
                    help="record the drawing from the motion gate instead of converting and running it "
                         "(times the trajectory and the page only)")
    args = ap.parse_args()
    if args.gate:
        return gate_main(args)
    from postproc.preview import command
    from postproc.preview.conversion import from_conversion
    from robot_description import load

    model = load()
    times = {"convert": [], "trajectory": [], "page": [], "total": []}
    with tempfile.TemporaryDirectory() as tmp:
        src = Path(tmp) / "drawing.py"
        src.write_text(drawing_program(args.moves))
        for _ in range(args.repeat):
            t0 = time.perf_counter()
            result = convert.convert_file(src)
            t1 = time.perf_counter()
            preview = from_conversion(result, model)
            t2 = time.perf_counter()
            extra = {} if args.tolerance_mm is None else {"tolerance_mm": args.tolerance_mm}
            page = command.html_page(preview.trajectory, preview.markers, preview.failed, "drawing.html",
                                     model=model, **extra)
            t3 = time.perf_counter()
            for k, v in zip(times, (t1 - t0, t2 - t1, t3 - t2, t3 - t0)):
                times[k].append(v)
        compared = side_by_side(src, args.against, max(args.repeat, 3)) if args.against else None
    if args.keep:
        Path(args.keep).write_text(page)
    trajectory = preview.trajectory
    med = {k: statistics.median(v) for k, v in times.items()}
    size = len(page.encode())
    out = {"moves": result.program.move_count(), "errors": result.errors, "outcome": trajectory.outcome,
           "robot_time_s": round(trajectory.duration_s, 1), "segments": len(trajectory.segments),
           "html_bytes": size, "median_s": {k: round(v, 2) for k, v in med.items()}}
    out.update(against_limits(args.moves, med["trajectory"], med["page"], size))
    if compared:
        out["against"] = compared
    if args.json:
        print(json.dumps(out))
        return
    print(f"preview benchmark: {out['moves']} moves, {result.errors} errors, {trajectory.duration_s:.0f} s of "
          f"robot time in {len(trajectory.segments)} servo commands ({trajectory.outcome}); median of {args.repeat}")
    print(f"  convert    {med['convert']:7.2f} s   (postproc's own phases: benchmarks/postproc.py)")
    print_against_limits(out)
    if compared:
        print(f"  side by side with {compared['root']}, each in turn in a fresh process (median of "
              f"{compared['repeat']}): trajectory {compared['trajectory_s']:.2f} s vs "
              f"{compared['against_trajectory_s']:.2f} s: {compared['speedup']:.2f}x")


# What the offline page of a 100 000-move drawing must stay within: at most this big, and the trajectory and
# the page (what `postproc prog.py --html` adds after converting) written in at most this long.
LIMIT_MB = 10.0
LIMIT_S = 10.0
LIMIT_MOVES = 100_000
# This drawing at 100 000 moves before the preview animated each joint on its own track (the same machine):
# the trajectory scaled from 10 000 moves converted and run on a quiet machine (11.70 s; a binary held no
# more than 65 536 instructions then), the page and its size through the gate (load 4: the machine busy).
# The trajectory's code is the same since, so its ratio says how busy the machine is.
BEFORE = {"trajectory_s": 117.0, "page_s": 26.6, "html_mb": 23.3}


def against_limits(moves: int, trajectory_s: float, page_s: float, html_bytes: int) -> dict:
    """At 100 000 moves: the figures against the limits, and against before."""
    if moves != LIMIT_MOVES:
        return {}
    preview_s = trajectory_s + page_s
    html_mb = html_bytes / 1e6
    return {"limits": {"preview_s": LIMIT_S, "html_mb": LIMIT_MB},
            "within": {"preview_s": preview_s <= LIMIT_S, "html_mb": html_mb <= LIMIT_MB},
            "before": BEFORE,
            "speedup_vs_before": {"trajectory": round(BEFORE["trajectory_s"] / trajectory_s, 2),
                                  "page": round(BEFORE["page_s"] / page_s, 2)},
            "size_vs_before": round(html_mb / BEFORE["html_mb"], 3)}


def print_against_limits(out: dict) -> None:
    s = out.get("median_s") or out["seconds"]
    size = out["html_bytes"] / 1e6
    if "limits" not in out:
        print(f"  trajectory {s['trajectory']:7.2f} s\n  page       {s['page']:7.2f} s\n  page size  {size:7.2f} MB"
              f"   (the limits, {LIMIT_S:g} s and {LIMIT_MB:g} MB, are for {LIMIT_MOVES} moves)")
        return
    before, limit, within = out["before"], out["limits"], out["within"]
    print(f"  trajectory {s['trajectory']:7.2f} s   before {before['trajectory_s']:7.2f} s: "
          f"{out['speedup_vs_before']['trajectory']:5.2f}x faster")
    print(f"  page       {s['page']:7.2f} s   before {before['page_s']:7.2f} s: "
          f"{out['speedup_vs_before']['page']:5.2f}x faster")
    total = s["trajectory"] + s["page"]
    verdict = "within" if within["preview_s"] else "OVER"
    print(f"  both       {total:7.2f} s   limit {limit['preview_s']:g} s: {verdict}")
    print(f"  page size  {size:7.2f} MB  before {before['html_mb']:7.2f} MB ({out['size_vs_before']:.2f} of it); "
          f"limit {limit['html_mb']:g} MB: {'within' if within['html_mb'] else 'OVER'}")


if __name__ == "__main__":
    main()
