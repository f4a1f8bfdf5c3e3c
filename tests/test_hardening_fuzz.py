"""A short run of each coverage-guided fuzzer (atheris), seeded with the samples. fuzz/README.md has the long run.

A finding makes the fuzzer exit non-zero and write the input as crash-<sha1> in the working directory; the
test shows the fuzzer's report.
"""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

FUZZ = Path(__file__).resolve().parent.parent / "fuzz"
SECONDS = 3

pytest.importorskip("atheris")


@pytest.mark.parametrize("harness", ["fuzz_assembler.py", "fuzz_loader.py"])
def test_short_fuzz_run_finds_nothing(harness, tmp_path):
    corpus = tmp_path / "corpus"
    r = subprocess.run([sys.executable, str(FUZZ / harness), f"-max_total_time={SECONDS}", "-print_final_stats=1",
                        str(corpus)], capture_output=True, text=True, cwd=tmp_path, timeout=SECONDS + 60)
    assert r.returncode == 0, r.stderr[-3000:]
    assert not list(tmp_path.glob("crash-*"))
    runs = int(next(line.rsplit(":", 1)[1] for line in r.stderr.splitlines() if line.startswith("stat::number_of_executed_units")))
    assert runs > 50, r.stderr[-2000:]  # the fuzzer did run, from the seeded corpus
    assert any(corpus.iterdir())
