"""The flight driver: one MAVLink autopilot through the mavsdk client.

It knows nothing of fences or cones: that is the safety layer above (services/uav_flight),
which is the only thing that should call `set_setpoint`. Every failed command comes back
as a `FlightCommandError` naming the command, MAVSDK's result and the link.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import logging
import math
import time
from collections.abc import AsyncIterator, Awaitable, Callable
from dataclasses import dataclass
from typing import Any, TypeVar

from mavsdk.asyncio import ComponentType, Configuration, Mavsdk, MavsdkError
from mavsdk.asyncio.plugins.action import ActionAsync
from mavsdk.asyncio.plugins.geofence import FenceType, GeofenceAsync, GeofenceData, Point, Polygon
from mavsdk.asyncio.plugins.gripper import GripperAsync
from mavsdk.asyncio.plugins.mavlink_direct import MavlinkDirectAsync
from mavsdk.asyncio.plugins.offboard import OffboardAsync, PositionNedYaw
from mavsdk.asyncio.plugins.param import ParamAsync
from mavsdk.asyncio.plugins.telemetry import TelemetryAsync

from runtime import DeviceError

from .geo import to_geodetic
from .rawlink import parse_udp_url

T = TypeVar("T")
log = logging.getLogger("mavsdk")
_LEVELS = (logging.DEBUG, logging.INFO, logging.WARNING, logging.ERROR)


def _route_mavsdk_log(level: int, message: str, file: str | None, line: int) -> bool:
    log.log(_LEVELS[min(int(level), 3)], "%s", message)
    return True  # MAVSDK would print to stdout otherwise


class FlightCommandError(DeviceError):
    """The autopilot refused or did not answer a command."""

    def __init__(self, command: str, result: str, url: str) -> None:
        super().__init__(f"autopilot on {url}: {command} failed: {result}")
        self.command = command
        self.result = result


class AutopilotNotFound(DeviceError):
    """No autopilot heartbeat on the link within the connect timeout."""


@dataclass
class FlightState:
    """Latest telemetry. Position/velocity are local NED metres around home."""

    position: tuple[float, float, float] = (math.nan, math.nan, math.nan)
    velocity: tuple[float, float, float] = (0.0, 0.0, 0.0)
    attitude_deg: tuple[float, float, float] = (0.0, 0.0, 0.0)  # roll, pitch, yaw
    armed: bool = False
    flight_mode: str = "UNKNOWN"
    landed_state: str = "UNKNOWN"
    battery_voltage: float = math.nan
    battery_percent: float = math.nan
    health_ok: bool = False
    home: tuple[float, float, float] | None = None  # lat, lon, amsl
    grasp_switch: bool = False
    magnet: bool = False
    link_up: bool = False
    last_rx: float = -math.inf  # monotonic time of the last telemetry message


class FlightDriver:
    """Connects on `connect()`; `link_timeout` s without telemetry means the link is lost."""

    def __init__(
        self,
        url: str,
        *,
        connect_timeout: float = 10.0,
        link_timeout: float = 0.5,
        on_link: Callable[[bool], None] | None = None,
    ) -> None:
        parse_udp_url(url)  # fail early on a bad or all-interfaces URL
        self.url = url
        self.connect_timeout = connect_timeout
        self.link_timeout = link_timeout
        self.on_link = on_link
        self.state = FlightState()
        self._tasks: list[asyncio.Task[Any]] = []
        self._mavsdk: Mavsdk | None = None

    async def connect(self) -> None:
        from mavsdk.logging import log_subscribe

        log_subscribe(_route_mavsdk_log)
        self._mavsdk = Mavsdk(
            Configuration.create_with_component_type(ComponentType.GROUND_STATION)
        )
        try:
            await self._mavsdk.add_any_connection(self.url)
        except MavsdkError as e:
            raise DeviceError(f"autopilot link {self.url}: {e}") from None
        system = await self._mavsdk.first_autopilot(timeout_s=self.connect_timeout)
        if system is None:
            self._mavsdk.destroy()
            self._mavsdk = None
            raise AutopilotNotFound(
                f"no autopilot heartbeat on {self.url} within {self.connect_timeout:g} s"
            )
        self.system = system
        self.telemetry = TelemetryAsync(system)
        self.action = ActionAsync(system)
        self.offboard = OffboardAsync(system)
        self.geofence = GeofenceAsync(system)
        self.gripper = GripperAsync(system)
        self.params = ParamAsync(system)
        self.direct = MavlinkDirectAsync(system)
        s = self.state
        self._follow(self.telemetry.subscribe_position_velocity_ned(), self._on_pvn)
        self._follow(
            self.telemetry.subscribe_attitude_euler(),
            lambda a: setattr(s, "attitude_deg", (a.roll_deg, a.pitch_deg, a.yaw_deg)),
        )
        self._follow(self.telemetry.subscribe_armed(), lambda v: setattr(s, "armed", bool(v)))
        self._follow(
            self.telemetry.subscribe_flight_mode(), lambda m: setattr(s, "flight_mode", m.name)
        )
        self._follow(
            self.telemetry.subscribe_landed_state(), lambda m: setattr(s, "landed_state", m.name)
        )
        self._follow(self.telemetry.subscribe_battery(), self._on_battery)
        self._follow(
            self.telemetry.subscribe_health_all_ok(), lambda v: setattr(s, "health_ok", bool(v))
        )
        self._follow(
            self.telemetry.subscribe_home(),
            lambda h: setattr(s, "home", (h.latitude_deg, h.longitude_deg, h.absolute_altitude_m)),
        )
        self._follow(self.direct.subscribe_message("NAMED_VALUE_INT"), self._on_named)
        self._tasks.append(asyncio.create_task(self._watch_link()))

    def _follow(self, stream: AsyncIterator[T], apply: Callable[[T], Any]) -> None:
        async def run() -> None:
            async for item in stream:
                apply(item)

        self._tasks.append(asyncio.create_task(run()))

    def _on_pvn(self, pvn: Any) -> None:
        p, v = pvn.position, pvn.velocity
        self.state.position = (p.north_m, p.east_m, p.down_m)
        self.state.velocity = (v.north_m_s, v.east_m_s, v.down_m_s)
        self.state.last_rx = time.monotonic()

    def _on_battery(self, b: Any) -> None:
        self.state.battery_voltage, self.state.battery_percent = b.voltage_v, b.remaining_percent

    def _on_named(self, msg: Any) -> None:
        f = json.loads(msg.fields_json)
        name = str(f.get("name", "")).rstrip("\x00")
        if name == "GRASP":
            self.state.grasp_switch = bool(f.get("value"))
        elif name == "MAGNET":
            self.state.magnet = bool(f.get("value"))

    async def _watch_link(self) -> None:
        while True:
            await asyncio.sleep(0.02)
            up = time.monotonic() - self.state.last_rx <= self.link_timeout
            if up != self.state.link_up:
                self.state.link_up = up
                if not up:
                    self.state.flight_mode = "UNKNOWN"  # until the next heartbeat says
                if self.on_link is not None:
                    try:
                        self.on_link(up)
                    except Exception:  # a broken callback must not stop the watchdog
                        log.exception("link callback failed")

    async def wait_position(self, timeout: float = 5.0) -> tuple[float, float, float]:
        deadline = time.monotonic() + timeout
        while not self.state.link_up or self.state.home is None:
            if time.monotonic() > deadline:
                raise DeviceError(
                    f"autopilot on {self.url}: no position/home telemetry within {timeout:g} s"
                )
            await asyncio.sleep(0.02)
        return self.state.position

    async def _do(self, command: str, call: Awaitable[T]) -> T:
        try:
            return await call
        except MavsdkError as e:
            result = getattr(e, "result", None)
            raise FlightCommandError(command, getattr(result, "name", str(e)), self.url) from None

    async def arm(self) -> None:
        await self._do("arm", self.action.arm())

    async def disarm(self) -> None:
        await self._do("disarm", self.action.disarm())

    async def takeoff(self, altitude: float) -> None:
        await self._do("set_takeoff_altitude", self.action.set_takeoff_altitude(altitude))
        await self._do("takeoff", self.action.takeoff())

    async def land(self) -> None:
        await self._do("land", self.action.land())

    async def hold(self) -> None:
        await self._do("hold", self.action.hold())

    async def start_offboard(self, north: float, east: float, down: float, yaw_deg: float) -> None:
        """Send a first setpoint, then switch to offboard (the autopilot wants a live stream)."""
        await self.set_setpoint(north, east, down, yaw_deg)
        await self._do("offboard start", self.offboard.start())

    async def set_setpoint(self, north: float, east: float, down: float, yaw_deg: float) -> None:
        """One position-NED + yaw setpoint; MAVSDK repeats the last one at 20 Hz by itself."""
        await self._do(
            "offboard setpoint",
            self.offboard.set_position_ned(PositionNedYaw(north, east, down, yaw_deg)),
        )

    async def stop_offboard(self) -> None:
        await self._do("offboard stop", self.offboard.stop())

    async def grip(self, on: bool) -> None:
        if on:
            await self._do("gripper grab", self.gripper.grab(0))
        else:
            await self._do("gripper release", self.gripper.release(0))

    async def set_param(self, name: str, value: float, required: bool = True) -> bool:
        """Set a float parameter. With required=False a refusal is logged, not raised (our
        peer's BW_* parameters do not exist on a stock PX4)."""
        try:
            await self._do(f"set param {name}", self.params.set_param_float(name, value))
        except FlightCommandError as e:
            if required:
                raise
            log.warning("%s (ignored: optional parameter)", e)
            return False
        return True

    async def upload_geofence(
        self, polygon_ne: list[tuple[float, float]], floor: float, ceiling: float
    ) -> None:
        """Upload the inclusion polygon (local metres -> WGS84 around home) and altitude limits."""
        await self.wait_position()
        assert self.state.home is not None
        pts = [Point(*to_geodetic(self.state.home, n, e, 0.0)[:2]) for n, e in polygon_ne]
        data = GeofenceData([Polygon(pts, FenceType.INCLUSION)], [])
        await self._do("geofence upload", self.geofence.upload_geofence(data))
        await self.set_param("GF_MAX_VER_DIST", ceiling)
        await self.set_param("BW_GF_MIN_ALT", floor, required=False)

    async def close(self) -> None:
        for t in self._tasks:
            t.cancel()
        for t in self._tasks:
            with contextlib.suppress(BaseException):
                await t
        self._tasks.clear()
        if self._mavsdk is not None:
            self._mavsdk.destroy()
            self._mavsdk = None
