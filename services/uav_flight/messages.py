"""Flight service messages: the state topic, the safety counters, the RPC requests and reply.

Positions are local metres around the autopilot's home: north, east, and altitude (up).
"""

from __future__ import annotations

import msgspec

from runtime import Message
from runtime.messages import Time


class FlightState(Message):
    __schema__ = "bw.uav.flight.State"
    stamp: Time = msgspec.field(default_factory=Time)
    north: float = 0.0
    east: float = 0.0
    altitude: float = 0.0
    velocity_ned: list[float] = []
    roll_deg: float = 0.0
    pitch_deg: float = 0.0
    yaw_deg: float = 0.0
    armed: bool = False
    flight_mode: str = "UNKNOWN"
    landed_state: str = "UNKNOWN"
    battery_voltage: float = 0.0
    battery_percent: float = 0.0
    health_ok: bool = False
    link_up: bool = False
    failsafe: bool = False
    offboard: bool = False
    descending: bool = False  # inside the cone of descent, going down
    grasp_switch: bool = False
    magnet: bool = False


class SafetyStats(Message):
    __schema__ = "bw.uav.flight.Safety"
    stamp: Time = msgspec.field(default_factory=Time)
    accepted: int = 0
    refused: int = 0
    refused_by_reason: dict[str, int] = {}
    last_refused: str = ""


class Empty(Message):
    __schema__ = "bw.uav.flight.Empty"


class Takeoff(Message):
    __schema__ = "bw.uav.flight.Takeoff"
    altitude: float = 0.0  # 0 = the configured takeoff altitude


class Goto(Message):
    __schema__ = "bw.uav.flight.Goto"
    north: float
    east: float
    altitude: float
    yaw_deg: float = 0.0
    wait: bool = True  # answer when there (within goto_tolerance) or on timeout
    timeout: float = 30.0


class DescendTo(Message):
    """Descend onto a target through the cone of descent (grasping, placing)."""

    __schema__ = "bw.uav.flight.DescendTo"
    north: float
    east: float
    altitude: float
    yaw_deg: float = 0.0
    timeout: float = 30.0


class Grip(Message):
    __schema__ = "bw.uav.flight.Grip"
    on: bool = True


class FlightResult(Message):
    __schema__ = "bw.uav.flight.Result"
    ok: bool = True
    message: str = ""
    north: float = 0.0
    east: float = 0.0
    altitude: float = 0.0
    flight_mode: str = ""
