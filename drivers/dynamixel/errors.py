"""Typed errors of the Dynamixel driver: each says which port, which servo, what happened."""

from __future__ import annotations

from runtime.errors import DeviceError


class DynamixelError(DeviceError):
    """Something went wrong talking to a servo on a Dynamixel bus."""

    def __init__(self, port: str, dxl_id: int | None, what: str) -> None:
        where = f"{port} id {dxl_id}" if dxl_id is not None else port
        super().__init__(f"dynamixel {where}: {what}")
        self.port = port
        self.dxl_id = dxl_id


class PortError(DynamixelError):
    """The serial port could not be opened or configured."""


class NoReply(DynamixelError):
    """No status packet arrived before dynamixel-sdk's timeout (cable, power, wrong ID)."""


class CorruptReply(DynamixelError):
    """A status packet arrived but failed its CRC or framing check."""


class HardwareError(DynamixelError):
    """The servo reports a hardware error (alert bit); torque is off until it is rebooted."""

    def __init__(self, port: str, dxl_id: int, bits: int, names: str) -> None:
        super().__init__(port, dxl_id, f"hardware error 0x{bits:02x} ({names}); reboot to clear")
        self.bits = bits


class ServoRejected(DynamixelError):
    """The servo answered with an error number (data limit, access, ...)."""

    def __init__(self, port: str, dxl_id: int, code: int, text: str) -> None:
        super().__init__(port, dxl_id, f"rejected the instruction: {text} (error {code})")
        self.code = code


class ModelMismatch(DynamixelError):
    """The servo at an ID is not the model the configuration says."""


class OutOfRange(DynamixelError):
    """A commanded value lies outside the servo's limits; nothing was sent."""
