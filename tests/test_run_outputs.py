"""`armctl run`'s outputs and summary: traces never replace an input or each other, an unwritable output
fails before anything moves and leaves every output as it was, --json always ends with the summary, and
--address is checked and honoured by the simulated board."""
from __future__ import annotations

import json
import subprocess

import pytest

from conftest import BIN


@pytest.fixture
def binary(sample_binary):
    return sample_binary


def _assemble(tmp_path, name: str, source: str):
    src, out = tmp_path / f"{name}.rasm", tmp_path / f"{name}.rbin"
    src.write_text(source)
    r = subprocess.run([str(BIN / "rasm"), "asm", str(src), "-o", str(out)], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    return out


def _one_line(r) -> str:
    assert "Traceback" not in r.stderr and "[Errno" not in r.stderr, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1, r.stderr
    return lines[0]


# ---- outputs that would replace an input ---------------------------------------------------------------
@pytest.mark.parametrize("flags", [["--trace", "{prog}"], ["--bus-trace", "{prog}"],
                                   ["--trace", "{out}", "--bus-trace", "{out}"]])
def test_an_output_never_replaces_the_program_or_the_other_trace(cmd, binary, tmp_path, flags):
    prog = tmp_path / "j2.rbin"
    prog.write_bytes(binary.read_bytes())
    out = tmp_path / "t.jsonl"
    out.write_text("OLD\n")
    argv = [f.format(prog=prog, out=out) for f in flags]
    r = cmd("armctl", "run", prog, "--sim", *argv)
    assert r.returncode == 2 and "would overwrite" in _one_line(r)
    assert prog.read_bytes() == binary.read_bytes() and out.read_text() == "OLD\n"


# ---- unwritable outputs -------------------------------------------------------------------------------------
@pytest.mark.parametrize("bad", ["/proc/x", "{tmp}/missing/b.jsonl", "{tmp}"])
def test_an_unwritable_bus_trace_fails_before_the_run_and_touches_no_output(cmd, binary, tmp_path, bad):
    trace = tmp_path / "t.jsonl"
    trace.write_text("OLD\n")
    bad = bad.format(tmp=tmp_path)
    r = cmd("armctl", "run", binary, "--sim", "--trace", trace, "--bus-trace", bad, "--json")
    line = _one_line(r)
    assert r.returncode == 2 and line.startswith(f"armctl: error: cannot write --bus-trace {bad}: ")
    summary = json.loads(r.stdout)  # nothing ran: the summary says why
    assert summary["instructions_executed"] == 0 and summary["error"].startswith("cannot write --bus-trace")
    assert trace.read_text() == "OLD\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["t.jsonl"]  # no staged file left behind


def test_an_unwritable_trace_fails_before_the_bus_trace_is_touched(cmd, binary, tmp_path):
    bus = tmp_path / "b.jsonl"
    bus.write_text("OLD\n")
    r = cmd("armctl", "run", binary, "--sim", "--trace", tmp_path / "no" / "t.jsonl", "--bus-trace", bus)
    assert r.returncode == 2 and "cannot write --trace" in _one_line(r)
    assert bus.read_text() == "OLD\n" and sorted(p.name for p in tmp_path.iterdir()) == ["b.jsonl"]


def test_a_run_that_cannot_start_leaves_the_traces_as_they_were(cmd, binary, tmp_path):
    trace, bus = tmp_path / "t.jsonl", tmp_path / "b.jsonl"
    trace.write_text("OLD\n")
    bus.write_text("OLD\n")
    r = cmd("armctl", "run", binary, "--bus", "97", "--trace", trace, "--bus-trace", bus)
    assert r.returncode == 3 and "/dev/i2c-97" in r.stderr
    assert trace.read_text() == bus.read_text() == "OLD\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["b.jsonl", "t.jsonl"]


def test_both_traces_replace_their_targets_when_the_run_ends(cmd, binary, tmp_path):
    from runtime.cliutil import new_file_mode
    trace, bus = tmp_path / "t.jsonl", tmp_path / "b.jsonl"
    trace.write_text("OLD\n")
    bus.write_text("OLD\n")
    r = cmd("armctl", "run", binary, "--sim", "--trace", trace, "--bus-trace", bus)
    assert r.returncode == 0, r.stderr
    for path in (trace, bus):
        records = [json.loads(line) for line in path.read_text().splitlines()]
        assert records and "OLD" not in path.read_text()
        assert path.stat().st_mode & 0o777 == new_file_mode()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["b.jsonl", "t.jsonl"]


# ---- --json after a runtime error -------------------------------------------------------------------------
@pytest.mark.parametrize("name, source, executed, message", [
    ("grip", "MOVJ J(10, 0, 0, -90, 0)\nMOV g, 500\nGRIP g\nHALT\n", 2, "grip.rasm:3: error: GRIP: "),
    ("deep", "CALL deep\nHALT\n.sub deep\nCALL deep\n.endsub\n", 64, "deep.rasm:4: error: CALL: "),
    ("wait", "MOVJ J(10, 0, 0, -90, 0)\nIO WAIT 8, 1\nHALT\n", 1, "wait.rasm:2: error: IO: "),
])
def test_json_summary_after_a_runtime_error(cmd, tmp_path, name, source, executed, message):
    prog = _assemble(tmp_path, name, source)
    r = cmd("armctl", "run", prog, "--sim", "--json")
    assert r.returncode == 1
    assert message in _one_line(r)
    summary = json.loads(r.stdout)
    assert summary["error"].startswith(message) and summary["stopped"] is True
    assert summary["instructions_executed"] == executed
    assert len(summary["joints_deg"]) == 5


def test_json_summary_of_a_refused_move_counts_what_ran(cmd, tmp_path):
    prog = _assemble(tmp_path, "low", "MOVJ J(10, 0, 0, -90, 0)\nMOVJ J(20, 0, 0, -90, 0)\n"
                                      "MOVJ J(0, 90, 60, 0, 0)\nHALT\n")  # the last one is under the table
    r = cmd("armctl", "run", prog, "--sim", "--json")
    assert r.returncode == 3 and "stopped safely" in _one_line(r)
    summary = json.loads(r.stdout)
    assert summary["instructions_executed"] == 2 and summary["error"]
    assert summary["joints_deg"][0] == pytest.approx(20, abs=0.1)


def test_json_summary_when_the_program_cannot_be_loaded(cmd, tmp_path):
    junk = tmp_path / "junk.rbin"
    junk.write_bytes(b"junk")
    r = cmd("armctl", "run", junk, "--sim", "--json")
    assert r.returncode == 2 and "not a RASM binary" in _one_line(r)
    summary = json.loads(r.stdout)
    assert summary["joints_deg"] is None and summary["instructions_executed"] == 0
    assert "not a RASM binary" in summary["error"]


# ---- --address ------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("address, problem", [("zz", "not an I2C address: 'zz'"), ("-1", "0x03..0x77, not -1"),
                                              ("0x200", "0x03..0x77, not 0x200"), ("0x02", "0x03..0x77")])
def test_address_is_checked_at_parsing(cmd, binary, address, problem):
    r = cmd("armctl", "run", binary, "--sim", f"--address={address}")
    line = _one_line(r)
    assert r.returncode == 2 and "--address" in line and problem in line and "lambda" not in line


def test_the_simulated_board_answers_only_at_its_address(cmd, binary, tmp_path):
    bus = tmp_path / "b.jsonl"
    r = cmd("armctl", "run", binary, "--sim", "--address", "0x16", "--json", "--bus-trace", bus)
    line = _one_line(r)
    assert r.returncode == 3 and "address 0x16" in line and "errno 121 EREMOTEIO" in line and "0x15" in line
    summary = json.loads(r.stdout)
    assert summary["error"] and summary["instructions_executed"] == 0 and summary["joints_deg"] is None
    assert not bus.exists()  # the run never started
    ok = cmd("armctl", "run", binary, "--sim", "--address", "21", "--json")  # 0x15 in decimal
    assert ok.returncode == 0 and json.loads(ok.stdout)["error"] is None
