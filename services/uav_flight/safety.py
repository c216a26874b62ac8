"""The safety layer in front of the flight driver: no setpoint leaves without passing the fence.

The flight service holds its driver only through this object, so there is one path for
setpoints and it is guarded. Refusals are logged (rate-limited) and counted by reason.
"""

from __future__ import annotations

import logging

from drivers.mavlink.driver import FlightDriver
from runtime import BrickworkError

from .geofence import SetpointGuard


class SetpointRefused(BrickworkError):
    """A setpoint was outside the geofence or the altitude limits; nothing was sent."""


class SafeFlight:
    def __init__(self, driver: FlightDriver, guard: SetpointGuard, log: logging.Logger) -> None:
        self.driver = driver
        self.guard = guard
        self.log = log
        self.last_refused = ""

    def _current(self) -> tuple[float, float, float] | None:
        n, e, d = self.driver.state.position
        return (n, e, -d) if self.driver.state.link_up else None

    def check(self, north: float, east: float, altitude: float) -> str | None:
        """Guard one point; log and count a refusal. None means it may be sent."""
        reason = self.guard.check((north, east, altitude), self._current())
        if reason is not None:
            self.last_refused = f"({north:.2f}, {east:.2f}, {altitude:.2f}): {reason}"
            total = self.guard.refused_total
            if total <= 10 or total % 100 == 0:  # rate-limited: a runaway planner floods logs
                self.log.warning(
                    "setpoint refused %s [%d refused so far]", self.last_refused, total
                )
        return reason

    def require(self, north: float, east: float, altitude: float) -> None:
        reason = self.check(north, east, altitude)
        if reason is not None:
            f = self.guard.fence
            raise SetpointRefused(
                f"setpoint north={north:.2f} east={east:.2f} altitude={altitude:.2f} refused: "
                f"{reason} (fence: {len(f.polygon)}-gon, altitude {f.floor:g}..{f.ceiling:g} m)"
            )

    async def offer(self, north: float, east: float, altitude: float, yaw_deg: float) -> str | None:
        """Send the setpoint if the fence allows it; return the refusal reason otherwise."""
        reason = self.check(north, east, altitude)
        if reason is None:
            await self.driver.set_setpoint(north, east, -altitude, yaw_deg)
        return reason

    async def start_offboard(
        self, north: float, east: float, altitude: float, yaw_deg: float
    ) -> None:
        self.require(north, east, altitude)
        await self.driver.start_offboard(north, east, -altitude, yaw_deg)

    async def upload_fence(self) -> None:
        f = self.guard.fence
        await self.driver.upload_geofence(
            [(float(n), float(e)) for n, e in f.polygon], f.floor, f.ceiling
        )
