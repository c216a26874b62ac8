"""Messages of the base service: its RPC requests and its state topic. The state machine
imports these types (fsm/interfaces.py); `Empty` keeps its historical schema name."""

from __future__ import annotations

import msgspec

from runtime import Message


class Empty(Message):
    __schema__ = "bw.fsm.Empty"


class DriveTo(Message):
    __schema__ = "bw.ugv.base.DriveTo"
    pose: list[float]  # x, y, yaw in the odometry frame (m, m, rad)
    max_speed: float = 0.0  # m/s; 0 = the service's configured limit
    timeout: float = 0.0  # s; 0 = from the distance and the speed limit


class BaseState(Message):
    __schema__ = "bw.ugv.base.BaseState"
    pose: list[float]
    twist: list[float] = msgspec.field(default_factory=lambda: [0.0, 0.0, 0.0])
    steering: list[float] = msgspec.field(default_factory=list)  # rad, measured
    wheel_speeds: list[float] = msgspec.field(default_factory=list)  # m/s, measured
    goal: list[float] = msgspec.field(default_factory=list)  # empty when idle
    status: str = "idle"  # idle | driving | arrived | fault
    error: str = ""
