"""Interpreter speed next to plain Python, and the size of a 1000-instruction program on disk and in memory.

    python benchmarks/interp.py [--json] [--iterations N] [--repeat R]

The arithmetic loop is `top: ADD i, i, 1 / CMP i, N / BLT top`: three instructions per iteration. The
same loop in plain Python (`i += 1; if i < n: continue`) is counted as three instructions per iteration
too, so the two rates compare like for like. Medians of R runs; the machine is noisy.
"""
from __future__ import annotations

import argparse
import gc
import json
import statistics
import sys
import time
import tracemalloc
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import numpy as np  # noqa: E402

from robot_description import load  # noqa: E402
from runtime.interpreter import Interpreter  # noqa: E402
from runtime.rasm.assembler import assemble  # noqa: E402
from runtime.rasm.binary import encode, load_program  # noqa: E402


class NullMotion:
    """A Motion that only records where it was sent: the benchmark measures the interpreter alone."""

    def __init__(self, home):
        self._j = np.asarray(home, float)
        self._g = 30.0

    def move_joints(self, joints_deg, speed):
        self._j = np.asarray(joints_deg, float)

    def move_linear(self, target, speed):
        pass

    def move_circular(self, via, end, speed):
        pass

    def grip(self, angle_deg):
        self._g = angle_deg

    def wait(self, ms):
        pass

    def joints(self):
        return self._j

    def gripper(self):
        return self._g

    def stop(self):
        pass


def loop_source(iterations: int) -> str:
    return f"""
        MOV i, 0
top:    ADD i, i, 1
        CMP i, {iterations}
        BLT top
        HALT
"""


def python_loop(n: int) -> int:
    i = 0
    while True:
        i += 1
        if i < n:
            continue
        return i


def thousand_instruction_program(targets: int = 150) -> str:
    """1000 instructions in the shape `postproc` emits: named targets, moves, gripper, waits, a counted loop."""
    lines = [f".target t{k} J({(k * 7) % 160 - 80}, {(k * 11) % 100 - 50}, {(k * 13) % 120 - 60}, "
             f"{-((k * 17) % 170) - 5}, {(k * 19) % 200 - 80})" for k in range(targets)]
    lines.append("        SPEED 90, 300, 80, 400")
    count, k = 1, 0
    body = ["MOVJ t{a}", "MOVL t{b}", "GRIP CLOSE", "WAIT 200", "MOVJ t{c}", "GRIP OPEN", "ADD parts, 1",
            "CMP parts, 100", "BGE done"]
    while count < 999:
        a, b, c = k % targets, (k + 1) % targets, (k + 2) % targets
        for template in body:
            if count >= 999:
                break
            lines.append("        " + template.format(a=a, b=b, c=c))
            count += 1
        k += 3
    lines.append("done:   HALT")
    return "\n".join(lines) + "\n"


def _median_rate(fn, count: int, repeat: int) -> float:
    rates = []
    for _ in range(repeat):
        gc.collect()
        t0 = time.perf_counter()
        fn()
        rates.append(count / (time.perf_counter() - t0))
    return statistics.median(rates)


def measure(iterations: int = 200_000, repeat: int = 5) -> dict:
    model = load()
    program = load_program(assemble(loop_source(iterations), model).to_bytes(), model)
    interp = Interpreter(program, NullMotion(model.home_deg))
    executed = interp.run().instructions_executed
    assert executed == 3 * iterations + 2
    rasm = _median_rate(interp.run, executed, repeat)
    python = _median_rate(lambda: python_loop(iterations), 3 * iterations, repeat)

    big = assemble(thousand_instruction_program(), model).program
    file_bytes = len(encode(big))
    big.debug = None
    stripped_bytes = len(encode(big))
    data = assemble(thousand_instruction_program(), model).to_bytes()
    gc.collect()
    tracemalloc.start()
    before = tracemalloc.get_traced_memory()[0]
    loaded = load_program(data, model)
    loaded_bytes = tracemalloc.get_traced_memory()[0] - before
    ready = Interpreter(loaded, NullMotion(model.home_deg))
    memory = tracemalloc.get_traced_memory()[0] - before
    tracemalloc.stop()
    del ready
    return {
        "rasm_instr_per_s": round(rasm),
        "python_loop_per_s": round(python),
        "python_over_rasm": round(python / rasm, 2),
        "bytes_per_1000_instr_file": file_bytes,
        "bytes_per_1000_instr_file_stripped": stripped_bytes,
        "bytes_per_1000_instr_memory": memory,
        "bytes_per_1000_instr_memory_loaded_only": loaded_bytes,
        "iterations": iterations,
        "repeat": repeat,
    }


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", action="store_true")
    parser.add_argument("--iterations", type=int, default=200_000)
    parser.add_argument("--repeat", type=int, default=5)
    args = parser.parse_args(argv)
    r = measure(args.iterations, args.repeat)
    if args.json:
        print(json.dumps(r))
        return 0
    print(f"arithmetic loop (ADD/CMP/BLT), median of {r['repeat']}:")
    print(f"  RASM interpreter  {r['rasm_instr_per_s']:>14,} instr/s")
    print(f"  plain Python      {r['python_loop_per_s']:>14,} instr/s   (Python is {r['python_over_rasm']}x faster)")
    print("1000-instruction program (150 targets):")
    print(f"  on disk           {r['bytes_per_1000_instr_file']:>8,} bytes ({r['bytes_per_1000_instr_file_stripped']:,} stripped;"
          f" limit 16,384)")
    print(f"  in memory         {r['bytes_per_1000_instr_memory']:>8,} bytes loaded and compiled "
          f"({r['bytes_per_1000_instr_memory_loaded_only']:,} loaded only; the paper: about 40 kB)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
