"""`armctl ik X Y Z --pitch P --roll R`: every joint solution for a tool point and orientation."""
from __future__ import annotations

import json

from ..cliutil import ArgumentParser, finite_float


def register(sub) -> None:
    p: ArgumentParser = sub.add_parser(
        "ik", help="inverse kinematics: joint solutions for a tool point, pitch and roll",
        description="Every joint solution (elbow up/down, base front/flipped) for a tool point in mm. "
                    "Pitch is the tool's angle below the horizontal, heading away from the base "
                    "(J2+J3+J4 with the base in front); roll is J5. The yaw follows the base.")
    for axis in "xyz":
        p.add_argument(axis, type=finite_float, metavar=axis.upper(), help=f"tool {axis}, mm")
    p.add_argument("--pitch", type=finite_float, default=0.0, help="degrees (default 0: horizontal)")
    p.add_argument("--roll", type=finite_float, default=0.0, help="degrees (default 0)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=run)


def run(args) -> int:
    from ..kinematics import default

    result = default().ik((args.x, args.y, args.z), args.pitch, args.roll)
    if args.json:
        print(json.dumps({
            "solutions": [{"joints_deg": [float(v) for v in s.joints_deg], "within_limits": s.within_limits,
                           "base_flipped": s.base_flipped, "elbow_up": s.elbow_up,
                           "violations": list(s.violations), "singular": s.singular}
                          for s in result.solutions],
            "reason": result.reason,
        }))
        return 0 if result.valid else 1
    if not result.solutions:
        print(f"no solution: {result.reason}")
        return 1
    print("      J1        J2        J3        J4        J5   (deg)")
    for s in result.solutions:
        joints = "  ".join(f"{v:8.3f}" for v in s.joints_deg)
        branch = f"{'base flipped' if s.base_flipped else 'base front  '}  elbow {'up  ' if s.elbow_up else 'down'}"
        status = "ok" if s.within_limits else "outside limits: " + "; ".join(s.violations)
        extra = f"  (singular: {s.singular})" if s.singular else ""
        print(f"{joints}   {branch}  {status}{extra}")
    if result.reason:
        print(f"no solution within limits: {result.reason}")
    return 0 if result.valid else 1
