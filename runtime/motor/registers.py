"""The kit coprocessor's I2C protocol as data: registers, how each is transferred, byte layouts, delays.

Read from the public drivers of the board (see docs/pi.md); nothing else in the runtime spells a register
number or a byte order, so a correction made here reaches the motor module, the simulator and the trace
decoder at once.
"""
from __future__ import annotations

from dataclasses import dataclass
from enum import Enum

DEFAULT_BUS = 1  # /dev/i2c-1 on a Raspberry Pi (7 on a Jetson Orin Nano)
DEFAULT_ADDRESS = 0x15  # 7-bit
I2C_ADDRESSES = range(0x03, 0x78)  # the 7-bit addresses a device may answer at (the rest are reserved)
SERVO_IDS = (1, 2, 3, 4, 5, 6)  # 1-5: joints J1-J5, 6: gripper
MAX_DURATION_MS = 0xFFFF  # durations travel as 16 bits


class Transfer(Enum):
    """The SMBus transaction a register is used with (the names are the trace's `op` values)."""

    WRITE_BYTE_DATA = "write_byte_data"
    WRITE_BLOCK = "write_block"
    REQUEST_THEN_READ_WORD = "read_word"  # write a byte to the register, wait, read a word back
    REQUEST_THEN_READ_BYTE = "read_byte_data"  # write a byte to the register, wait, read a byte back


@dataclass(frozen=True)
class Register:
    name: str
    address: int
    transfer: Transfer
    length: int = 1  # bytes written (block writes) or bytes read back
    delay_s: float = 0.0  # wait between the request and the read
    avoid: bool = False  # known to hang the board: the motor module never writes it


# Per-servo registers are a base plus the servo id (1-6).
MOVE_ONE_BASE = Register("move_one", 0x10, Transfer.WRITE_BLOCK, 4)  # [posH, posL, timeH, timeL]
READ_POS_BASE = Register("read_position", 0x30, Transfer.REQUEST_THEN_READ_WORD, 2, delay_s=0.003)

VERSION = Register("version", 0x01, Transfer.REQUEST_THEN_READ_BYTE, 1, delay_s=0.001)
LED = Register("led", 0x02, Transfer.WRITE_BLOCK, 3)  # [R, G, B]
RESET = Register("reset", 0x05, Transfer.WRITE_BYTE_DATA, avoid=True)  # observed to hang the board
BUZZER = Register("buzzer", 0x06, Transfer.WRITE_BYTE_DATA)  # 0 off, 1-50 n x 100 ms, 0xFF continuous
TORQUE = Register("torque", 0x1A, Transfer.WRITE_BYTE_DATA)  # 1 on, 0 off (the arm moves by hand)
CALIBRATE_STATUS = Register("calibrate_status", 0x1B, Transfer.REQUEST_THEN_READ_BYTE, 1)
CALIBRATE_MID = Register("calibrate_mid", 0x1C, Transfer.WRITE_BYTE_DATA)  # write a servo id
MOVE_ALL = Register("move_all", 0x1D, Transfer.WRITE_BLOCK, 12)  # p1H, p1L ... p6H, p6L
MOVE_ALL_TIME = Register("move_all_time", 0x1E, Transfer.WRITE_BLOCK, 2)  # [timeH, timeL], sent before 0x1D
PING = Register("ping", 0x38, Transfer.REQUEST_THEN_READ_BYTE, 1, delay_s=0.003)  # write id, read 0xDA

REGISTERS = (VERSION, LED, RESET, BUZZER, TORQUE, CALIBRATE_STATUS, CALIBRATE_MID, MOVE_ALL, MOVE_ALL_TIME, PING)
BY_ADDRESS = {r.address: r for r in REGISTERS}

READ_REQUEST = 0x00  # the byte written to 0x30+id before reading the position back
VERSION_REQUEST = 0x01
PING_OK = 0xDA
BUZZER_CONTINUOUS = 0xFF
BUZZER_MAX_TENTHS = 50
NO_REPLY = 0  # a raw position (or ping answer) of 0 means the board or servo did not answer

# Timing seen on real boards: reads right after a move fail or take > 20 ms; waiting about 100 ms and
# retrying up to three times removed the failures.
READ_RETRY_DELAY_S = 0.100
READ_RETRIES = 3


def move_one_register(servo_id: int) -> int:
    _check_id(servo_id)
    return MOVE_ONE_BASE.address + servo_id


def read_position_register(servo_id: int) -> int:
    _check_id(servo_id)
    return READ_POS_BASE.address + servo_id


def servo_of_register(reg: int, base: Register) -> int | None:
    """The servo id a per-servo register addresses, or None if it is not one of base's."""
    servo_id = reg - base.address
    return servo_id if servo_id in SERVO_IDS else None


def _check_id(servo_id: int) -> None:
    if servo_id not in SERVO_IDS:
        raise ValueError(f"servo id {servo_id} is not one of {SERVO_IDS}")


# Byte layouts. 16-bit values travel high byte first.
def u16_be(value: int) -> list[int]:
    if not 0 <= value <= 0xFFFF:
        raise ValueError(f"{value} does not fit in 16 bits")
    return [(value >> 8) & 0xFF, value & 0xFF]


def from_be(high: int, low: int) -> int:
    return (high << 8) | low


def move_one_payload(raw: int, duration_ms: int) -> list[int]:
    return u16_be(raw) + u16_be(duration_ms)


def move_all_payload(raws) -> list[int]:
    out: list[int] = []
    for raw in raws:
        out += u16_be(raw)
    return out


def decode_move_all(data) -> list[int]:
    return [from_be(data[i], data[i + 1]) for i in range(0, len(data), 2)]


def raw_from_word(word: int) -> int:
    """SMBus read_word_data is little-endian, but the board sends the high byte first: swap."""
    return ((word & 0xFF) << 8) | ((word >> 8) & 0xFF)


def word_from_raw(raw: int) -> int:
    """What read_word_data returns when the board answers `raw` (the simulator's side of the swap)."""
    return raw_from_word(raw)


def word_wire_bytes(word: int) -> list[int]:
    """The two bytes of a read_word_data reply in the order they crossed the wire."""
    return [word & 0xFF, (word >> 8) & 0xFF]
