"""The motor module through the real smbus2 driver: only the kernel is replaced.

`I2cDevKernel` stands where Linux's i2c-dev would be: smbus2's `os.open("/dev/i2c-N")` gets a descriptor from
it, and its `ioctl` calls (I2C_FUNCS, I2C_SLAVE, I2C_SMBUS, I2C_RDWR) are decoded from the raw bytes of the
structs smbus2 builds (i2c_smbus_ioctl_data and the union it points to, i2c_rdwr_ioctl_data and its i2c_msg
array), as the kernel's copy_from_user would see them, and carried out on a CoprocessorSim. Replies are
written back into smbus2's own buffers, and a failed transaction raises OSError with the sim's errno, as the
kernel's -EREMOTEIO does. Everything above the kernel (smbus2, runtime.motor.bus, MotorModule, the motion
gate, the interpreter) is the code that runs on the Pi.
"""
from __future__ import annotations

import ctypes
import errno
import os
import struct
import types

import numpy as np
import pytest
import smbus2
import smbus2.smbus2 as smbus2_impl

from conftest import ROOT
from runtime.motor import open_driver
from runtime.motor import registers as R
from runtime.motor.coprocessor_sim import CoprocessorSim
from runtime.motor.module import MotorModule
from runtime.robot import RobotFault, VirtualClock

# From <linux/i2c-dev.h> and <linux/i2c.h>: the numbers the kernel answers to, written out here rather than
# taken from smbus2, so that a wrong constant there would show.
I2C_SLAVE, I2C_SLAVE_FORCE, I2C_FUNCS, I2C_RDWR, I2C_SMBUS = 0x0703, 0x0706, 0x0705, 0x0707, 0x0720
SMBUS_WRITE, SMBUS_READ = 0, 1
SMBUS_BYTE, SMBUS_BYTE_DATA, SMBUS_WORD_DATA, SMBUS_I2C_BLOCK_DATA = 1, 2, 3, 8
SMBUS_BLOCK_MAX = 32
I2C_M_RD = 0x0001
I2C_FUNC_I2C, I2C_FUNC_SMBUS_EMUL = 0x00000001, 0x0EFF0008  # what an i2c-bcm2835 adapter reports
SMBUS_IOCTL = struct.Struct("@BBIP")  # struct i2c_smbus_ioctl_data {u8 read_write; u8 command; u32 size; union *data}
RDWR_IOCTL = struct.Struct("@PI")  # struct i2c_rdwr_ioctl_data {struct i2c_msg *msgs; u32 nmsgs}
I2C_MSG = struct.Struct("@HHHP")  # struct i2c_msg {u16 addr; u16 flags; u16 len; u8 *buf}
UNION_SIZE = SMBUS_BLOCK_MAX + 2  # union i2c_smbus_data


def _raw(obj) -> bytes:
    return ctypes.string_at(ctypes.addressof(obj), ctypes.sizeof(obj))


class I2cDevKernel:
    """/dev/i2c-<bus> with one CoprocessorSim on it, reached through smbus2's own os.open and ioctl."""

    def __init__(self, sim: CoprocessorSim, bus: int = 1):
        self.sim = sim
        self.path = f"/dev/i2c-{bus}"
        self._next_fd = 1000
        self._address: dict[int, int | None] = {}  # open descriptor -> address set by I2C_SLAVE
        self.ioctls: list[int] = []  # every request number, in order

    def install(self, monkeypatch) -> None:
        fake_os = types.SimpleNamespace(open=self.open, close=self.close, O_RDWR=os.O_RDWR)
        monkeypatch.setattr(smbus2_impl, "os", fake_os)
        monkeypatch.setattr(smbus2_impl, "ioctl", self.ioctl)

    # ---- the device node
    def open(self, path, flags, mode=0o777):
        if path != self.path:
            raise FileNotFoundError(errno.ENOENT, os.strerror(errno.ENOENT), path)
        assert flags & os.O_RDWR == os.O_RDWR
        fd, self._next_fd = self._next_fd, self._next_fd + 1
        self._address[fd] = None
        return fd

    def close(self, fd):
        if self._address.pop(fd, "closed") == "closed":
            raise OSError(errno.EBADF, os.strerror(errno.EBADF))

    # ---- ioctl(2)
    def ioctl(self, fd, request, arg=0, mutate_flag=True):
        if fd not in self._address:
            raise OSError(errno.EBADF, os.strerror(errno.EBADF))
        self.ioctls.append(request)
        if request == I2C_FUNCS:
            ctypes.memmove(ctypes.addressof(arg), struct.pack("@L", I2C_FUNC_I2C | I2C_FUNC_SMBUS_EMUL),
                           ctypes.sizeof(arg))
            return 0
        if request in (I2C_SLAVE, I2C_SLAVE_FORCE):
            address = int(arg)
            if not 0 <= address <= 0x7F:
                raise OSError(errno.EINVAL, os.strerror(errno.EINVAL))
            self._address[fd] = address
            return 0
        if request == I2C_SMBUS:
            return self._smbus(self._address_of(fd), arg)
        if request == I2C_RDWR:
            return self._rdwr(arg)
        raise OSError(errno.ENOTTY, os.strerror(errno.ENOTTY))

    def _address_of(self, fd) -> int:
        address = self._address[fd]
        if address is None:  # the kernel has no client address until I2C_SLAVE
            raise OSError(errno.EINVAL, os.strerror(errno.EINVAL))
        return address

    def _smbus(self, address: int, arg) -> int:
        read_write, command, size, data_ptr = SMBUS_IOCTL.unpack(_raw(arg)[:SMBUS_IOCTL.size])
        union = ctypes.string_at(data_ptr, UNION_SIZE)
        sim = self.sim
        if size == SMBUS_BYTE:
            if read_write == SMBUS_WRITE:
                sim.write_byte(address, command)
            else:
                self._reply(data_ptr, bytes([sim.read_byte(address)]))
        elif size == SMBUS_BYTE_DATA:
            if read_write == SMBUS_WRITE:
                sim.write_byte_data(address, command, union[0])
            else:
                self._reply(data_ptr, bytes([sim.read_byte_data(address, command)]))
        elif size == SMBUS_WORD_DATA:
            if read_write == SMBUS_WRITE:
                sim.write_word_data(address, command, struct.unpack("<H", union[:2])[0])
            else:
                self._reply(data_ptr, struct.pack("<H", sim.read_word_data(address, command)))  # host order: LE
        elif size == SMBUS_I2C_BLOCK_DATA:
            length = union[0]
            if not 1 <= length <= SMBUS_BLOCK_MAX:
                raise OSError(errno.EINVAL, os.strerror(errno.EINVAL))
            if read_write == SMBUS_WRITE:
                sim.write_i2c_block_data(address, command, list(union[1:1 + length]))
            else:
                self._reply(data_ptr, bytes([length, *sim.read_i2c_block_data(address, command, length)]))
        else:
            raise OSError(errno.EOPNOTSUPP, os.strerror(errno.EOPNOTSUPP))
        return 0

    def _rdwr(self, arg) -> int:
        """Combined transfers: [reg, data...] is a register write; [reg] then a read of n is a register read."""
        msgs_ptr, count = RDWR_IOCTL.unpack(_raw(arg)[:RDWR_IOCTL.size])
        msgs = [I2C_MSG.unpack(ctypes.string_at(msgs_ptr + i * ctypes.sizeof(smbus2.i2c_msg), I2C_MSG.size))
                for i in range(count)]
        i = 0
        while i < len(msgs):
            address, flags, length, buf = msgs[i]
            if flags & I2C_M_RD:
                raise OSError(errno.EOPNOTSUPP, "a read without a register first")
            sent = ctypes.string_at(buf, length)
            follower = msgs[i + 1] if i + 1 < len(msgs) else None
            if follower is not None and follower[1] & I2C_M_RD and length == 1:
                reply = self.sim.read_i2c_block_data(address, sent[0], follower[2])
                ctypes.memmove(follower[3], bytes(reply), follower[2])
                i += 2
            else:
                self.sim.write_i2c_block_data(address, sent[0], list(sent[1:]))
                i += 1
        return count

    @staticmethod
    def _reply(data_ptr: int, payload: bytes) -> None:
        ctypes.memmove(data_ptr, payload, len(payload))


# ---------------------------------------------------------------- fixtures
@pytest.fixture
def kernel(monkeypatch, model):
    clock = VirtualClock()
    k = I2cDevKernel(CoprocessorSim(model, clock))
    k.clock = clock
    k.install(monkeypatch)
    return k


def _wire(sim: CoprocessorSim) -> list[tuple]:
    """What reached the board, transaction by transaction: time, kind, register, bytes, error."""
    return [(round(tx.t, 9), tx.op, tx.reg, tuple(tx.data), tx.error) for tx in sim.log]


def _exercise(motor: MotorModule, clock: VirtualClock):
    """A bit of everything the module sends; returns the joints and gripper it reads back at the end."""
    motor.torque(True)
    motor.set_led((10, 200, 30))
    motor.buzzer(2)
    assert motor.firmware_version() == 0x05
    assert motor.ping(3)
    for joints, gripper, ms in [([10, 20, 30, -100, 40], 60, 700), ([-30, 10, 40, -120, 0], 120, 900)]:
        motor.move(joints, gripper, ms)
        clock.sleep(ms / 1000)
    motor.move_joint(0, 45.0, 300)
    motor.move_gripper(90.0, 200)
    clock.sleep(0.3)
    return motor.read_joints()


# ---------------------------------------------------------------- the same bytes as the direct path
def test_open_bus_gives_a_real_smbus2_bus_on_the_kernel(kernel):
    from runtime.motor.bus import open_bus
    bus = open_bus(1)
    assert type(bus) is smbus2.SMBus and bus.fd is not None
    assert kernel.ioctls == [I2C_FUNCS]  # smbus2 asks the adapter what it can do when it opens
    bus.close()
    assert bus.fd is None


def test_moves_and_reads_reach_the_board_byte_for_byte_as_on_the_direct_path(kernel, model, kin):
    through = open_driver(sim=False, bus=1, clock=kernel.clock, model=model, kin=kin)
    assert type(through.bus) is smbus2.SMBus
    joints, gripper = _exercise(through, kernel.clock)

    direct_clock = VirtualClock()
    direct_sim = CoprocessorSim(model, direct_clock)
    expected_joints, expected_gripper = _exercise(MotorModule(direct_sim, model, kin, clock=direct_clock),
                                                  direct_clock)

    assert _wire(kernel.sim) == _wire(direct_sim)
    assert {"write_byte_data", "write_block", "read_byte_data", "read_word"} <= {tx[1] for tx in _wire(direct_sim)}
    assert {I2C_SLAVE, I2C_SMBUS} <= set(kernel.ioctls)
    assert kernel.sim.led == (10, 200, 30) and not kernel.sim.violations
    assert np.allclose(kernel.sim.joints_deg(), direct_sim.joints_deg())
    assert np.array_equal(joints, expected_joints) and gripper == expected_gripper  # words decoded alike
    assert np.allclose(joints, [45, 10, 40, -120, 0], atol=0.1) and abs(gripper - 90) < 0.1
    through.close()


def test_a_program_runs_through_smbus2_as_it_does_on_the_simulated_board(kernel, model, kin, tmp_path):
    from runtime.interpreter import Interpreter
    from runtime.kit_io import KitIO
    from runtime.motion import MotionGate
    from runtime.rasm.assembler import assemble_file
    from runtime.rasm.binary import load_program

    binary = tmp_path / "pick.rbin"
    binary.write_bytes(assemble_file(ROOT / "samples" / "pick_and_place.rasm", model).to_bytes())
    program = load_program(binary, model)

    def run(driver, clock):
        joints, gripper = driver.read_joints()
        gate = MotionGate(kin, driver, clock, start_joints=joints, start_gripper=gripper)
        io = KitIO(gate, driver, clock, model.gripper.open_deg, model.gripper.closed_deg, {},
                   inputs_fixed=True)
        result = Interpreter(program, gate, io=io).run()
        driver.close()
        return result

    through = run(open_driver(sim=False, bus=1, clock=kernel.clock, model=model, kin=kin), kernel.clock)
    direct_clock = VirtualClock()
    direct = open_driver(sim=True, clock=direct_clock, model=model, kin=kin)
    direct_sim = direct.bus
    expected = run(direct, direct_clock)

    assert through.halted and through.instructions_executed == expected.instructions_executed
    assert _wire(kernel.sim) == _wire(direct_sim)
    moves = [tx for tx in kernel.sim.log if tx.op == "write_block" and tx.reg == R.MOVE_ALL.address]
    assert len(moves) > 5 and not kernel.sim.violations


def test_combined_transfers_are_decoded_too(kernel):
    bus = smbus2.SMBus(1)
    bus.i2c_rdwr(smbus2.i2c_msg.write(R.DEFAULT_ADDRESS, [R.LED.address, 1, 2, 3]))
    assert kernel.sim.led == (1, 2, 3) and kernel.ioctls[-1] == I2C_RDWR
    bus.close()


# ---------------------------------------------------------------- errors from the board, through smbus2
def test_a_remote_io_error_surfaces_as_oserror_121(kernel):
    bus = smbus2.SMBus(1)
    kernel.sim.fail_next(1)
    with pytest.raises(OSError) as info:
        bus.write_byte_data(R.DEFAULT_ADDRESS, R.TORQUE.address, 1)
    assert info.value.errno == errno.EREMOTEIO
    bus.write_byte_data(R.DEFAULT_ADDRESS, R.TORQUE.address, 0)  # the next one goes through
    assert kernel.sim.torque_on is False
    with pytest.raises(OSError) as info:  # nobody at another address
        bus.write_byte_data(0x16, R.TORQUE.address, 1)
    assert info.value.errno == errno.EREMOTEIO
    bus.close()


def test_the_module_retries_errors_from_smbus2_then_faults(kernel, model, kin):
    motor = open_driver(sim=False, bus=1, clock=kernel.clock, model=model, kin=kin)
    kernel.sim.fail_next(2)  # the first two tries fail, the third goes through
    motor.move([5, 5, 5, -90, 5], 40, 250)
    errors = [tx.error for tx in kernel.sim.log if tx.reg == R.MOVE_ALL_TIME.address]
    assert errors == [errno.EREMOTEIO, errno.EREMOTEIO, None] and motor.fault is None

    kernel.sim.fail_at(range(kernel.sim.transactions, kernel.sim.transactions + 100))
    with pytest.raises(RobotFault, match=r"/dev/i2c-1 address 0x15: .* failed 4 times: .*errno 121 EREMOTEIO") as info:
        motor.torque(True)
    assert info.value.errno == errno.EREMOTEIO and isinstance(info.value.__cause__, OSError)
    sent = kernel.sim.transactions
    kernel.sim.clear_faults()
    with pytest.raises(RobotFault, match="refusing to command a board that failed"):
        motor.move([0, 0, 0, -90, 0], 30, 300)
    assert kernel.sim.transactions == sent  # nothing more reached the board
    motor.close()


def test_a_wrong_address_faults_through_smbus2_as_on_the_simulator(kernel, model, kin):
    motor = open_driver(sim=False, bus=1, address=0x16, clock=kernel.clock, model=model, kin=kin)
    with pytest.raises(RobotFault, match=r"address 0x16: reading servo 1 .*errno 121 EREMOTEIO"):
        motor.read_joints()
    assert all(tx.error == errno.EREMOTEIO for tx in kernel.sim.log)
    motor.close()
