"""The README's first command: the whole pipeline on the bundled sample, each step a real command.

Every step is printed before it runs, so a new user sees what to type on their own program.
"""
from __future__ import annotations

import os
import shlex
import subprocess
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
OUT = HERE.parent / "out"
BIN = Path(sys.executable).parent


def step(title: str, *argv: str) -> None:
    print(f"\n== {title}\n$ {shlex.join(argv)}", flush=True)
    exe = BIN / argv[0]
    result = subprocess.run([str(exe) if exe.exists() else argv[0], *argv[1:]], cwd=HERE.parent)
    if result.returncode != 0:
        sys.exit(f"demo: step failed with exit code {result.returncode}: {shlex.join(argv)}")


def main() -> None:
    OUT.mkdir(exist_ok=True)
    os.chdir(HERE.parent)
    step("Forward kinematics of a sample pose", "armctl", "fk", "10", "20", "-30", "-60", "15")
    step("Inverse kinematics back to the joints", "armctl", "ik", "150", "30", "120", "--pitch", "45", "--roll", "15")
    print(f"\ndemo: done; outputs in {OUT}")


if __name__ == "__main__":
    main()
