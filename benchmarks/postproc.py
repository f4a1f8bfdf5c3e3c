"""Convert and validate a 100 000-move RoboDK program; print the time of each phase.

    .venv/bin/python benchmarks/postproc.py [--moves N] [--repeat R] [--json] [--against ROOT]

Each phase is also compared with the figures of the reader and checker before they worked in bulk
(BEFORE_S, measured at 100 000 moves on the same machine). The peak memory is that of one conversion in a
fresh process (its own high-water mark, VmHWM, and how much of it the conversion added over the imports),
so that it can be compared across program sizes: it should grow no faster than the program.

`--against ROOT` also times the code of another checkout (say, the main branch before a change) on the same
program: the two are run in turn (ABAB, then BABA), each in a fresh process, and each phase is printed with
both medians and the median of the pairwise ratios, with both peaks. On a shared machine only these
interleaved ratios mean much; the absolute times move with the load.

The program is generated with the arm's own kinematics (poses from FK of random reachable joints,
MoveJ / MoveL / MoveC in a cycle) so that every target is valid and every path is really checked.
The side-by-side ratio compares the vectorised path check with checking moves one at a time the way
the robot's planner does (runtime.motion.planner.sample_linear + solve_path), measured on a subset.
"""
from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from postproc import convert, poses, robodk_reader  # noqa: E402
from postproc.validate import PATH_THREADS, Options, validate  # noqa: E402
from postproc.emit import emit  # noqa: E402
from runtime.kinematics import default  # noqa: E402
from runtime.motion import planner  # noqa: E402


def generate(moves: int, seed: int = 1) -> str:
    """A RoboDK intermediate program with `moves` moves around reachable targets."""
    kin = default()
    rng = np.random.default_rng(seed)
    base = np.column_stack([rng.uniform(-60, 60, 400), rng.uniform(20, 50, 400), rng.uniform(30, 60, 400),
                            rng.uniform(-60, -20, 400), rng.uniform(-45, 45, 400)])
    lines = ['r = RobotPost(r"""RASM_Dofbot5""",r"""Dofbot 5-axis""",5)', 'r.ProgStart(r"""Bench""")',
             "r.setSpeed(50.000)"]

    def pose_of(q):
        return "p(%.4f,%.4f,%.4f,%.4f,%.4f,%.4f)" % poses.to_posepp(kin.fk(q))

    def jtext(q):
        return "[" + ",".join("%.6f" % v for v in q) + "]"

    cache = {}
    i = 0
    while i < moves:
        k = (i // 4) % len(base)
        a = base[k]
        b = a + np.array([2.0, 3.0, -2.0, 4.0, 5.0])  # a few degrees away: short valid paths
        c = a + np.array([4.0, 1.0, 1.0, 2.0, 0.0])
        for q in (a, b, c):
            key = q.tobytes()
            if key not in cache:
                cache[key] = (pose_of(q), jtext(q))
        (pa, ja), (pb, jb), (pc, jc) = cache[a.tobytes()], cache[b.tobytes()], cache[c.tobytes()]
        lines.append(f'r._TargetName = r"""T{k}"""')
        lines.append(f"r.MoveJ({pa},{ja},[0,0,0])")
        lines.append(f"r.MoveL({pb},{jb},[0,0,0])")
        lines.append(f"r.MoveC({pc},{jc},{pa},{ja},[0,0,0],[0,0,0])")
        lines.append(f"r.MoveL({pb},{jb},[0,0,0])")
        i += 4
    lines += ['r.ProgFinish(r"""Bench""")', 'r.ProgSave(r"""C:/out""",r"""Bench""")']
    return "\n".join(lines) + "\n"


# The phases at 100 000 moves before reading and checking in bulk (the same program and machine).
BEFORE_S = {"read": 5.4, "validate": 4.2, "emit": 1.0, "total": 10.7}


# One timed read / validate / emit of a file by the code of a checkout, in a fresh process (phase seconds, JSON)
_PHASES = """
import gc, json, sys, time
sys.path.insert(0, sys.argv[2])
from postproc import robodk_reader
from postproc.emit import emit
from postproc.validate import Options, validate
from runtime.kinematics import default
kin = default()
gc.disable()  # as convert.no_gc does
t0 = time.perf_counter()
program = robodk_reader.read_file(sys.argv[1])
t1 = time.perf_counter()
validation = validate(program, kin, Options())
t2 = time.perf_counter()
rasm = emit(program, validation, "bench.py")
t3 = time.perf_counter()
print(json.dumps({"read": t1 - t0, "validate": t2 - t1, "emit": t3 - t2, "total": t3 - t0}))
"""


def phases_in(root: str, path: Path) -> dict:
    done = subprocess.run([sys.executable, "-c", _PHASES, str(path), root], capture_output=True, text=True,
                          check=True)
    return json.loads(done.stdout)


def side_by_side(path: Path, against: str, repeat: int) -> dict:
    """This checkout and `against` timed in turn (ABAB..., then BABA... so neither always goes first): the
    medians of each and the median of the per-pair ratios, per phase."""
    here = str(Path(__file__).resolve().parent.parent)
    runs: dict[str, list] = {"here": [], "against": []}
    for k in range(repeat):
        order = (("here", here), ("against", against)) if k % 2 == 0 else (("against", against), ("here", here))
        for name, root in order:
            runs[name].append(phases_in(root, path))
    phases = ("read", "validate", "emit", "total")
    return {"median_s": {p: round(statistics.median(r[p] for r in runs["here"]), 3) for p in phases},
            "against_median_s": {p: round(statistics.median(r[p] for r in runs["against"]), 3) for p in phases},
            "speedup_vs_against": {p: round(statistics.median(a[p] / h[p] for h, a in zip(runs["here"],
                                                                                           runs["against"])), 2)
                                   for p in phases}}


def peak_memory(path: Path, root: str | None = None) -> dict:
    """Convert `path` once in a fresh process: its peak resident size and what the conversion added (MB)."""
    # VmHWM is this process's own high-water mark; ru_maxrss would count the parent's size at the fork
    code = ("import json, sys; sys.path.insert(0, sys.argv[2]); "
            "from postproc import convert; from runtime.kinematics import default; default(); "
            "mb = lambda key: int(next(l for l in open('/proc/self/status') if l.startswith(key)).split()[1]) / 1024; "
            "base = mb('VmRSS:'); "
            "convert.convert_file(sys.argv[1]); "
            "peak = mb('VmHWM:'); "
            "print(json.dumps({'peak_mb': round(peak), 'added_mb': round(peak - base)}))")
    root = root or str(Path(__file__).resolve().parent.parent)
    done = subprocess.run([sys.executable, "-c", code, str(path), root], capture_output=True, text=True, check=True)
    return json.loads(done.stdout)


def one_at_a_time(kin, program, validation, limit: int) -> tuple[float, int]:
    """Seconds to check `limit` MoveL paths one by one with the planner's own functions."""
    moves = [ins for _, ins in program.instructions() if type(ins).__name__ == "Move"]
    t0 = time.perf_counter()
    done = 0
    prev = None
    for ins in moves:
        q = validation.joints.get(id(ins.target))
        if ins.kind == "L" and prev is not None:
            path = planner.sample_linear(planner.target_of(kin, prev), planner.target_of(kin, q))
            planner.solve_path(kin, path, prev)
            done += 1
            if done >= limit:
                break
        prev = q
    return time.perf_counter() - t0, done


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--moves", type=int, default=100_000)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--against", metavar="ROOT",
                    help="another checkout of the project (e.g. the main branch's): its code and this one's are "
                         "timed in turn, each run in a fresh process, and compared phase by phase (medians)")
    args = ap.parse_args()
    kin = default()
    text = generate(args.moves)
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "bench.py"
        path.write_text(text)
        times = {"read": [], "validate": [], "emit": [], "total": []}
        program = validation = rasm = None
        for _ in range(args.repeat):
            program = validation = rasm = None  # each conversion alone, as one run of postproc holds one
            with convert.no_gc():  # as convert_file does
                t0 = time.perf_counter()
                program = robodk_reader.read_file(path)
                t1 = time.perf_counter()
                validation = validate(program, kin, Options())
                t2 = time.perf_counter()
                rasm = emit(program, validation, path.name)
                t3 = time.perf_counter()
            for k, v in zip(times, (t1 - t0, t2 - t1, t3 - t2, t3 - t0)):
                times[k].append(v)
        result = convert.Result(program, validation, rasm)
        memory = peak_memory(path)
        compared = side_by_side(path, args.against, args.repeat) if args.against else None
        memory_against = peak_memory(path, args.against) if args.against else None
    moves = program.move_count()
    linear = sum(1 for _, i in program.instructions() if type(i).__name__ == "Move" and i.kind == "L")
    sub_t, sub_n = one_at_a_time(kin, program, validation, 1000)
    per_move_loop = sub_t / max(sub_n, 1)
    med = {k: statistics.median(v) for k, v in times.items()}
    vector_per_path = med["validate"] / moves
    out = {"moves": moves, "lines": text.count("\n"), "errors": result.errors, "path_samples": validation.samples,
           "median_s": {k: round(v, 3) for k, v in med.items()},
           "peak_memory_mb": memory["peak_mb"], "conversion_memory_mb": memory["added_mb"],
           "source_mb": round(len(text) / 2**20, 1),
           "moves_per_s": round(moves / med["total"]),
           "one_at_a_time_MoveL_ms": round(per_move_loop * 1e3, 3),
           "vectorised_per_move_ms": round(vector_per_path * 1e3, 4),
           "speedup_vs_one_at_a_time": round(per_move_loop / vector_per_path, 1),
            "one_at_a_time_estimate_s": round(per_move_loop * linear * 2 + med["read"] + med["emit"], 1),
            "kinematics": kin.backend, "kernel": kin.kernel, "path_threads": PATH_THREADS}
    if args.moves == 100_000:
        out["speedup_vs_before"] = {k: round(BEFORE_S[k] / med[k], 1) for k in BEFORE_S}
    if compared:
        out["against"] = {"root": args.against, **compared, "peak_memory_mb": memory_against["peak_mb"],
                          "conversion_memory_mb": memory_against["added_mb"]}
    if args.json:
        print(json.dumps(out))
        return
    print(f"postproc benchmark: {moves} moves ({out['lines']} lines), {validation.samples} path samples, "
          f"{result.errors} errors; median of {args.repeat}; kinematics {kin.backend}"
          + (f" (kernel {kin.kernel})" if kin.kernel else "") + f"; paths solved on {PATH_THREADS} thread(s)")
    for k in ("read", "validate", "emit", "total"):
        before = f"   before {BEFORE_S[k]:5.1f} s: {BEFORE_S[k] / med[k]:4.1f}x" if "speedup_vs_before" in out else ""
        print(f"  {k:9s} {med[k]:7.3f} s{before}")
    print(f"  memory    peak {memory['peak_mb']} MB, {memory['added_mb']} MB of it for the conversion "
          f"(the source is {out['source_mb']} MB)")
    if compared:
        print(f"  side by side with {args.against}, each in turn in a fresh process (median of {args.repeat}):")
        for k in ("read", "validate", "emit", "total"):
            print(f"    {k:9s} {compared['median_s'][k]:7.3f} s  vs {compared['against_median_s'][k]:7.3f} s: "
                  f"{compared['speedup_vs_against'][k]:4.2f}x")
        print(f"    memory    peak {memory['peak_mb']} MB vs {memory_against['peak_mb']} MB "
              f"({memory['added_mb']} MB vs {memory_against['added_mb']} MB for the conversion)")
    print(f"  throughput {out['moves_per_s']} moves/s")
    print(f"  path check per move: vectorised {vector_per_path * 1e3:.4f} ms vs one at a time (planner) "
          f"{per_move_loop * 1e3:.3f} ms per MoveL: {out['speedup_vs_one_at_a_time']}x")
    print(f"  estimated one-at-a-time total: {out['one_at_a_time_estimate_s']} s vs {med['total']:.1f} s")


if __name__ == "__main__":
    main()
