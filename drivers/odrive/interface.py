"""Hub-motor drive interface: what the base service needs from the ODrive boards.

The UGV's four direct-drive hub motors run on two ODrive boards (two axes each). This
project has no ODrive library yet (the `odrive` package talks USB/native protocol to real
boards and has no protocol-level peer here), so the base service programs against this small
interface, and `SimulatedHubMotors` implements it. A real implementation (odrive's
`axis.controller.input_vel`, `axis.encoder.vel_estimate`, `pos_estimate`) slots in behind the
same four methods.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Protocol

from runtime.errors import DeviceError


class HubMotorError(DeviceError):
    """A hub-motor axis reports an error, or the boards cannot be reached."""


class HubMotors(Protocol):
    """Four wheel speeds in, four measured speeds and travelled distances out (FL, FR, RL, RR)."""

    async def start(self) -> None:
        """Connect and arm the axes (closed-loop velocity control)."""

    async def set_speeds(self, speeds: Sequence[float]) -> None:
        """Commanded rolling speed per wheel in m/s (positive = the wheel's forward)."""

    async def measured(self) -> tuple[list[float], list[float]]:
        """(speeds m/s, distances m since start) per wheel, from the encoders."""

    async def stop(self) -> None:
        """Command zero speed and disarm (idle). Safe to call more than once."""
