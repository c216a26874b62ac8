"""What the peer tells the world, through MAVSDK's TelemetryServer (20-50 Hz) and NAMED_VALUE_INT."""

from __future__ import annotations

import json
import math
from typing import TYPE_CHECKING

from mavsdk.plugins.mavlink_direct_server import MavlinkDirectServer, MavlinkMessage
from mavsdk.plugins.telemetry_server import (
    AngularVelocityBody,
    Battery,
    EulerAngle,
    Heading,
    LandedState,
    Position,
    PositionNed,
    PositionVelocityNed,
    TelemetryServer,
    VelocityNed,
    VtolState,
)

from .geo import to_geodetic

if TYPE_CHECKING:
    from .autopilot import AutopilotPeer


# PX4 custom modes as (main, sub); MAVSDK's server encodes them as main << 16 | sub << 24.
PX4_CODE = {"READY": (4, 1), "TAKEOFF": (4, 2), "HOLD": (4, 3), "LAND": (4, 6), "OFFBOARD": (6, 0)}
MAV_MODE_FLAG_CUSTOM, MAV_MODE_FLAG_ARMED = 1, 128


class TelemetryOut:
    """Synchronous server plugins: each publish is one quick C call, no executor hop."""

    def __init__(self, server_component: object, home: tuple[float, float, float]) -> None:
        self._tel = TelemetryServer(server_component)
        self._direct = MavlinkDirectServer(server_component)
        self.home = home
        self._boot_ms = 0
        self._tick = 0

    def publish(self, peer: AutopilotPeer, slow: bool) -> None:
        if peer.link.down:
            return  # nothing gets out anyway; skip the work
        uav = peer.uav
        n, e, d = (float(x) for x in uav.p)
        vn, ve, vd = (float(x) for x in uav.v)
        lat, lon, amsl = to_geodetic(self.home, n, e, d)
        vel = VelocityNed(vn, ve, vd)
        self._tel.publish_position(
            Position(lat, lon, amsl, -d), vel, Heading(math.degrees(uav.yaw) % 360)
        )
        self._tel.publish_position_velocity_ned(PositionVelocityNed(PositionNed(n, e, d), vel))
        roll, pitch = uav.attitude()
        self._tel.publish_attitude(
            EulerAngle(math.degrees(roll), math.degrees(pitch), math.degrees(uav.yaw), 0),
            AngularVelocityBody(0.0, 0.0, 0.0),
        )
        g = peer.gripper
        self._named("GRASP", int(g.switch))
        self._tick += 1
        if self._tick % 5 == 0:
            self._heartbeat(peer)
        if not slow:
            return
        self._tel.publish_home(Position(self.home[0], self.home[1], self.home[2], 0.0))
        # MAVSDK's server wants the remaining charge as a fraction, the client reports percent.
        self._tel.publish_battery(Battery(uav.battery.voltage, uav.battery.fraction))
        self._tel.publish_sys_status(
            Battery(uav.battery.voltage, uav.battery.fraction), True, True, True, True, True
        )
        landed = (
            LandedState.ON_GROUND
            if uav.on_ground
            else (
                LandedState.LANDING
                if peer.mode == "LAND"
                else LandedState.TAKING_OFF
                if peer.mode == "TAKEOFF"
                else LandedState.IN_AIR
            )
        )
        self._tel.publish_extended_sys_state(VtolState.UNDEFINED, landed)
        self._named("MAGNET", int(g.magnet))

    def _heartbeat(self, peer: AutopilotPeer) -> None:
        """Extra heartbeats, encoded exactly as MAVSDK's own 1 Hz ones, so a mode or arming
        change reaches the client within 0.1 s instead of up to a second."""
        main, sub = PX4_CODE[peer.mode]
        fields = {
            "type": 0,
            "autopilot": 0,
            "system_status": 0,
            "mavlink_version": 3,
            "base_mode": MAV_MODE_FLAG_CUSTOM | (MAV_MODE_FLAG_ARMED if peer.uav.armed else 0),
            "custom_mode": main << 16 | sub << 24,
        }
        self._direct.send_message(MavlinkMessage("HEARTBEAT", 1, 1, 0, 0, json.dumps(fields)))

    def _named(self, name: str, value: int) -> None:
        self._boot_ms += 1
        fields = {"time_boot_ms": self._boot_ms, "name": name, "value": value}
        self._direct.send_message(MavlinkMessage("NAMED_VALUE_INT", 1, 1, 0, 0, json.dumps(fields)))
