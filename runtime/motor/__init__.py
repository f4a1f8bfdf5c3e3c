"""The motor layer: the coprocessor's protocol (`registers`), the ServoDriver that speaks it (`module`),
the one smbus2 wrapper (`bus`), a byte-level simulator of the board (`coprocessor_sim`) and bus traces."""
from __future__ import annotations

from robot_description import RobotModel

from ..robot import Clock
from .module import MotorModule
from .registers import DEFAULT_ADDRESS, DEFAULT_BUS

__all__ = ["MotorModule", "open_driver", "DEFAULT_BUS", "DEFAULT_ADDRESS"]


def open_driver(*, sim: bool = False, bus: int = DEFAULT_BUS, address: int = DEFAULT_ADDRESS,
                clock: Clock | None = None, bus_trace: str | None = None, model: RobotModel | None = None,
                kin=None) -> MotorModule:
    """A MotorModule on /dev/i2c-<bus> (or on the simulated board), optionally tracing every transaction.

    Raises bus.BusUnavailable (a RobotFault) with a one-line reason when the bus cannot be opened.
    """
    clock = clock or Clock()
    if sim:
        from .coprocessor_sim import CoprocessorSim
        device, label = CoprocessorSim(model, clock, address=address), "simulated board"
    else:
        from .bus import device_path, open_bus
        device, label = open_bus(bus), device_path(bus)
    if bus_trace:
        from .trace import open_trace
        try:
            device = open_trace(bus_trace, device, clock)
        except OSError as exc:
            device.close()
            raise OSError(exc.errno, f"cannot write the bus trace {bus_trace}: {exc.strerror}") from None
    return MotorModule(device, model, kin, clock=clock, address=address, bus_label=label)
