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
    """argv with a corpus directory: the first one the command line names, else fuzz/corpus/NAME; seeded
    with the samples when empty."""
    named = [a for a in argv[1:] if not a.startswith("-")]
    folder = Path(named[0]) if named else CORPUS / name
    folder.mkdir(parents=True, exist_ok=True)
    if not any(folder.iterdir()):
        for seed in seeds:
            (folder / hashlib.sha1(seed).hexdigest()).write_bytes(seed)
    return argv if named else [*argv, str(folder)]


if __name__ == "__main__":
    sys.exit("import this module from the fuzzers")
