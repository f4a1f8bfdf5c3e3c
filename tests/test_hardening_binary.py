"""Hardening of the binary boundary (.rbin): valid binaries from random programs, then truncated, bit-flipped,
re-checksummed, re-fingerprinted, with huge or reshaped header counts and forged records.

Invariants: the loader answers every input with a loaded program or one line (`error: ...`, or
`file: error: ...` for a path, exit code 2), quickly; whatever it accepts, the disassembler prints and the
interpreter runs on the simulated board without an exception other than the runtime's own errors, and no
out-of-range position ever reaches the board.
"""
from __future__ import annotations

import math
import struct
import time
import zlib

import pytest
from hypothesis import given
from hypothesis import strategies as st

from runtime.errors import UserError
from runtime.interpreter import Interpreter
from runtime.rasm.assembler import assemble
from runtime.rasm.binary import CONSTANT, HEADER, HEADER_SIZE, load_program
from runtime.rasm.disassembler import disassemble
from runtime.robot import MotionRefused, RobotFault
from test_hardening_rasm import BUDGET_S, examples, rasm_programs

COUNT_OFFSETS = (16, 20, 24, 28, 32)  # n, k, m, v, d


def fix_crc(data: bytes) -> bytes:
    """The checksum the header should carry, so a forged body gets past the CRC to the deeper checks."""
    crc = zlib.crc32(data[HEADER_SIZE:], zlib.crc32(data[:36]))
    return data[:36] + struct.pack("<I", crc) + data[40:]


@st.composite
def valid_binaries(draw, model, kin) -> bytes:
    asm = assemble(draw(rasm_programs(model, kin, max_statements=12)), model, kin, filename="t.rasm")
    if draw(st.booleans()):
        asm.program.debug = None
    return asm.to_bytes()


@st.composite
def broken_binaries(draw, model, kin) -> bytes:
    data = bytearray(draw(valid_binaries(model, kin)))
    for _ in range(draw(st.integers(1, 3))):
        kind = draw(st.integers(0, 9))
        if kind == 0:  # truncated anywhere
            data = data[:draw(st.integers(0, max(len(data) - 1, 0)))]
        elif kind == 1 and data:  # bit flips, checksum left as it was
            for _ in range(draw(st.integers(1, 4))):
                i = draw(st.integers(0, len(data) - 1))
                data[i] ^= 1 << draw(st.integers(0, 7))
        elif kind == 2 and len(data) >= HEADER_SIZE:  # bit flips past the checksum (re-computed)
            i = draw(st.integers(0, len(data) - 1))
            data[i] ^= 1 << draw(st.integers(0, 7))
            data = bytearray(fix_crc(bytes(data)))
        elif kind == 3 and len(data) >= HEADER_SIZE:  # wrong checksum
            data[36:40] = struct.pack("<I", draw(st.integers(0, 2**32 - 1)))
        elif kind == 4 and len(data) >= HEADER_SIZE:  # another robot's fingerprint, valid checksum
            data[8:16] = draw(st.binary(min_size=8, max_size=8))
            data = bytearray(fix_crc(bytes(data)))
        elif kind == 5 and len(data) >= HEADER_SIZE:  # a huge count in the header
            off = draw(st.sampled_from(COUNT_OFFSETS))
            data[off:off + 4] = struct.pack("<I", draw(st.sampled_from([2**32 - 1, 2**31, 65536, 10**6,
                                                                          draw(st.integers(0, 2**32 - 1))])))
            if draw(st.booleans()):
                data = bytearray(fix_crc(bytes(data)))
        elif kind == 6 and len(data) >= HEADER_SIZE:  # counts reshaped so the total size still fits
            n, k, m = struct.unpack_from("<III", data, 16)
            shift = draw(st.sampled_from([(3, -1, 0), (-3, 1, 0), (1, 0, -1), (-1, 0, 1)]))
            n2, k2, m2 = n + shift[0], k + shift[1], m + shift[2]
            if min(n2, k2, m2) >= 0 and max(n2, k2, m2) < 2**32:  # (a huge count may be there already)
                struct.pack_into("<III", data, 16, n2, k2, m2)
                data = bytearray(fix_crc(bytes(data)))
        elif kind == 7 and len(data) > HEADER_SIZE + 8:  # a forged instruction record, valid checksum
            n = struct.unpack_from("<I", data, 16)[0]
            i = draw(st.integers(0, max(n - 1, 0)))
            if n and HEADER_SIZE + 8 * i + 8 <= len(data):
                data[HEADER_SIZE + 8 * i:HEADER_SIZE + 8 * i + 8] = draw(st.binary(min_size=8, max_size=8))
                data = bytearray(fix_crc(bytes(data)))
        elif kind == 8 and len(data) >= HEADER_SIZE:  # a forged constant, valid checksum
            n, k = struct.unpack_from("<II", data, 16)
            off = HEADER_SIZE + 8 * n + CONSTANT.size * draw(st.integers(0, max(k - 1, 0)))
            if k and off + CONSTANT.size <= len(data):  # (an earlier mutation may have changed the counts)
                kind_byte = draw(st.integers(0, 4))
                values = [draw(st.one_of(st.floats(width=32), st.floats(-200, 200, width=32))) for _ in range(5)]
                CONSTANT.pack_into(data, off, kind_byte, *values)
                data = bytearray(fix_crc(bytes(data)))
        else:  # junk appended, or a version / flags change
            if draw(st.booleans()):
                data += draw(st.binary(min_size=1, max_size=16))
            elif len(data) >= HEADER_SIZE:
                struct.pack_into("<HH", data, 4, draw(st.integers(0, 3)), draw(st.integers(0, 7)))
                data = bytearray(fix_crc(bytes(data)))
    return bytes(data)


def load_or_refuse(data: bytes, model):
    t0 = time.monotonic()
    try:
        return load_program(data, model)
    except UserError as exc:
        text = str(exc)
        assert "\n" not in text and text.startswith("error: ") and len(text) < 300, text
        assert exc.exit_code == 2
        return None
    finally:
        assert time.monotonic() - t0 < BUDGET_S


def run_on_the_simulated_board(program, model) -> None:
    """Anything the loader accepts runs safely: the runtime's own errors only, nothing out of range sent."""
    from runtime.arm import open_arm
    arm = open_arm(sim=True, realtime=False, model=model)
    try:
        Interpreter(program, arm.gate, io=arm.io, step_budget=500).run()
    except (UserError, MotionRefused, RobotFault):
        pass
    finally:
        arm.close()
    assert not arm.driver.bus.violations


COUNTS = {"valid": 0, "broken": 0, "broken_refused": 0}


@examples(50)
@given(data=st.data())
def test_valid_binaries_load_and_run(model, kin, data):
    binary = data.draw(valid_binaries(model, kin))
    program = load_program(binary, model)
    assert assemble(disassemble(program), model, kin).to_bytes() == binary
    run_on_the_simulated_board(program, model)
    COUNTS["valid"] += 1


@examples(120)
@given(data=st.data())
def test_broken_binaries_are_refused_in_one_line_or_run_safely(model, kin, data):
    binary = data.draw(broken_binaries(model, kin))
    program = load_or_refuse(binary, model)
    COUNTS["broken"] += 1
    if program is None:
        COUNTS["broken_refused"] += 1
        return
    assert isinstance(disassemble(program), str)
    run_on_the_simulated_board(program, model)


@examples(200)
@given(blob=st.binary(max_size=200))
def test_random_bytes_are_refused_in_one_line(model, blob):
    assert load_or_refuse(blob, model) is None or len(blob) >= HEADER_SIZE


@pytest.mark.parametrize("count_offset", COUNT_OFFSETS)
@pytest.mark.parametrize("strip", [False, True])
def test_maximal_counts_are_refused_before_anything_is_allocated(model, kin, count_offset, strip):
    asm = assemble("MOVJ J(0, 0, 0, -90, 0)\nHALT", model, kin)
    if strip:
        asm.program.debug = None
    data = bytearray(asm.to_bytes())
    data[count_offset:count_offset + 4] = b"\xff\xff\xff\xff"
    # the variable count is the one count no bytes stand behind: a stripped binary announcing 2**32-1
    # variables used to load, and the interpreter then built a list of four billion cells
    expected = ("variables, the format holds|debug section" if count_offset == 28 else "truncated")
    with pytest.raises(UserError, match="truncated|checksum" if count_offset != 28 else "checksum"):
        load_program(bytes(data), model)
    with pytest.raises(UserError, match=expected):
        load_program(fix_crc(bytes(data)), model)


def test_forged_binaries_cannot_smuggle_non_finite_or_out_of_limit_values(model, kin):
    data = bytearray(assemble("MOVJ J(0, 0, 0, -90, 0)\nWAIT 2.5\nHALT", model, kin).to_bytes())
    n, k = struct.unpack_from("<II", data, 16)
    number_at = HEADER_SIZE + 8 * n + CONSTANT.size * k
    for forged, message in ((struct.pack("<d", math.nan), "not finite"), (struct.pack("<d", math.inf), "not finite")):
        blob = bytearray(data)
        blob[number_at:number_at + 8] = forged
        with pytest.raises(UserError, match=message):
            load_program(fix_crc(bytes(blob)), model)
    blob = bytearray(data)
    CONSTANT.pack_into(blob, HEADER_SIZE + 8 * n, 1, 0, 95, 0, -90, 0)
    with pytest.raises(UserError, match="joint limits"):
        load_program(fix_crc(bytes(blob)), model)


# ---- end to end: the commands a user runs --------------------------------------------------------------------
@examples(3)
@given(data=st.data())
def test_rasm_dis_and_armctl_run_refuse_broken_binaries_in_one_line(model, kin, data, tmp_path_factory):
    from conftest import run_cmd
    blob = data.draw(broken_binaries(model, kin).filter(lambda b: load_or_refuse(b, model) is None))
    folder = tmp_path_factory.mktemp("bin")
    path = folder / "job.rbin"
    path.write_bytes(blob)
    listing = folder / "job.rasm"
    listing.write_text("; the previous listing\n")
    for argv in (("rasm", "dis", path, "-o", listing), ("armctl", "run", path, "--sim")):
        r = run_cmd(*argv, timeout=60)
        assert r.returncode == 2, r.stderr
        assert r.stderr.startswith(f"{path}: error: ") and r.stderr.count("\n") == 1, r.stderr
    assert listing.read_text() == "; the previous listing\n"


@pytest.mark.parametrize("op, pose", [("MOVL", (1e12, 0, 100, 0, 0)), ("MOVL", (150, 0, 100, 0, 1e15)),
                                      ("MOVC", (1e12, 5e11, 100, 0, 0))])
def test_a_forged_pose_far_outside_the_reach_is_refused_not_sampled(op, pose, model, kin):
    # a bit flip with a recomputed checksum gave a pose 1e12 mm away; MOVL then asked numpy for 4.7 TiB of
    # path samples (MemoryError; nearer values quietly took gigabytes)
    source = {"MOVL": "MOVL P(150, 0, 30, 90, 0)\nHALT", "MOVC": "MOVC P(130, -60, 40, 90, 0), P(120, 70, 42, 90, 0)\nHALT"}[op]
    data = bytearray(assemble(source, model, kin).to_bytes())
    n = struct.unpack_from("<I", data, 16)[0]
    CONSTANT.pack_into(data, HEADER_SIZE + 8 * n + (CONSTANT.size if op == "MOVC" else 0), 2, *pose)
    program = load_program(fix_crc(bytes(data)), model)  # finite: the loader takes it, as documented
    from runtime.arm import open_arm
    arm = open_arm(sim=True, realtime=False, model=model)
    try:
        with pytest.raises(MotionRefused, match="outside the arm's reach|unreachable|not reachable"):
            Interpreter(program, arm.gate, io=arm.io, step_budget=50).run()
    finally:
        arm.close()
    assert not arm.driver.bus.violations
