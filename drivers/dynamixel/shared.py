"""One AsyncBus per serial port per process, shared by the services that use that port.

On the UGV the steering servos (base) and the belt drives (storage) may hang on one RS-485
bus; two PortHandlers on one port would interleave their packets. Services ask for the bus
by port, and the first one opens it; the last release closes it.
"""

from __future__ import annotations

from collections.abc import Iterable

from drivers.dynamixel.driver import AsyncBus, Bus, ServoSpec
from drivers.dynamixel.errors import DynamixelError

_buses: dict[str, tuple[AsyncBus, int]] = {}


async def acquire(port: str, servos: Iterable[ServoSpec], baudrate: int = 1_000_000) -> AsyncBus:
    entry = _buses.get(port)
    if entry is None:
        bus = AsyncBus(Bus(port, servos, baudrate))
        _buses[port] = (bus, 1)
        try:
            await bus.open()
        except BaseException:
            del _buses[port]
            await bus.close()
            raise
        return bus
    bus, users = entry
    if bus.bus.baudrate != baudrate:
        raise DynamixelError(
            port, None, f"already open at {bus.bus.baudrate} baud, asked for {baudrate}"
        )
    for s in servos:
        known = bus.bus.servos.get(s.dxl_id)
        if known is not None and known.model != s.model:
            raise DynamixelError(
                port, s.dxl_id, f"configured as both {known.model.name} and {s.model.name}"
            )
        bus.bus.servos[s.dxl_id] = s
    _buses[port] = (bus, users + 1)
    return bus


async def release(bus: AsyncBus) -> None:
    port = bus.bus.port_name
    entry = _buses.get(port)
    if entry is None or entry[0] is not bus:
        return
    if entry[1] > 1:
        _buses[port] = (bus, entry[1] - 1)
        return
    del _buses[port]
    await bus.close()
