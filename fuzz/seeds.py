"""Seed corpora for the fuzzers: the sample programs, as text and as binaries (with and without debug)."""
from __future__ import annotations

import hashlib
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
CORPUS = Path(__file__).resolve().parent / "corpus"


def rasm_seeds() -> list[bytes]:
    return [p.read_bytes() for p in sorted((ROOT / "samples").glob("*.rasm"))]


def rbin_seeds() -> list[bytes]:
    from robot_description import load
    from runtime.rasm.assembler import assemble

    model, out = load(), []
    for text in rasm_seeds():
        asm = assemble(text.decode(), model)
        out.append(asm.to_bytes())
        asm.program.debug = None
        out.append(asm.to_bytes())
    return out + [b"\x01" + b for b in out]  # the loader harness's "recompute the checksum" form


def with_corpus(argv: list[str], name: str, seeds: list[bytes]) -> list[str]:
    """argv with a corpus directory (seeded when new) unless the command line names one."""
    if any(not a.startswith("-") for a in argv[1:]):
        return argv
    folder = CORPUS / name
    folder.mkdir(parents=True, exist_ok=True)
    for seed in seeds:
        path = folder / hashlib.sha1(seed).hexdigest()
        if not path.exists():
            path.write_bytes(seed)
    return [*argv, str(folder)]


if __name__ == "__main__":
    sys.exit("import this module from the fuzzers")
