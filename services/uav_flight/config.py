"""The flight service's config. There is deliberately no default geofence.

Every other field has a default that works on the simulator; the geofence polygon and the
altitude limits must be written down for the arena at hand, or the service will not start.
"""

from __future__ import annotations

import msgspec

from runtime import ConfigError

from .cone import ConeOfDescent
from .geofence import FenceError, Geofence

SECTION = "services.uav_flight"


class FlightConfig(msgspec.Struct, kw_only=True, forbid_unknown_fields=True):
    mavlink: str = "udpin://127.0.0.1:14540"  # where the autopilot's MAVLink arrives
    connect_timeout: float = 10.0  # s to wait for the autopilot's heartbeat
    link_timeout: float = 0.5  # s without telemetry = link lost -> failsafe
    failsafe_land_after: float = 5.0  # s the autopilot holds after link loss before it lands
    # [[north, east], ...] metres around the autopilot's home: the allowed area. Required.
    geofence: list[list[float]] = msgspec.field(default_factory=list)
    altitude_floor: float | None = None  # m above home; setpoints below are refused. Required.
    altitude_ceiling: float | None = None  # m above home; setpoints above are refused. Required.
    check_path: bool = True  # also refuse a setpoint whose straight path leaves the polygon
    takeoff_altitude: float = 2.5  # m
    setpoint_hz: float = 25.0  # offboard setpoint stream (>= 20 Hz; 25 leaves a margin)
    telemetry_hz: float = 20.0  # state topic rate
    goto_tolerance: float = 0.2  # m: a goto is done within this distance and below 0.2 m/s
    descent_rate: float = 0.3  # m/s inside the cone of descent
    cone_half_angle_deg: float = 10.0
    cone_hysteresis_deg: float = 3.0
    cone_radius_at_target: float = 0.09  # m
    # arena x (east), y (north) of the autopilot's home, m: the body pose on `<name>/tf` is in
    # the arena frame, where perception and the world model work
    home: list[float] = msgspec.field(default_factory=lambda: [0.0, 0.0])


def build_fence(cfg: FlightConfig, source: str = "<config>") -> Geofence:
    """The checked geofence, or a ConfigError that says what is missing and where."""
    where = f"{source}: {SECTION}"
    if not cfg.geofence:
        raise ConfigError(
            f"{where}.geofence: no geofence polygon given; the UAV will not fly "
            "without one (list [north, east] vertices in metres around home)"
        )
    missing = [n for n in ("altitude_floor", "altitude_ceiling") if getattr(cfg, n) is None]
    if missing:
        raise ConfigError(
            f"{where}.{missing[0]}: no altitude limit given; the UAV will not fly "
            "without altitude_floor and altitude_ceiling (m above home)"
        )
    try:
        return Geofence(cfg.geofence, float(cfg.altitude_floor), float(cfg.altitude_ceiling))  # type: ignore[arg-type]
    except FenceError as e:
        raise ConfigError(f"{where}.geofence: {e}") from None


def check(cfg: FlightConfig, source: str = "<config>") -> Geofence:
    """Validate everything that can be checked without a link; return the fence."""
    fence = build_fence(cfg, source)
    where = f"{source}: {SECTION}"
    if cfg.setpoint_hz < 20.0:
        raise ConfigError(
            f"{where}.setpoint_hz: expected >= 20 (offboard needs a live stream), got {cfg.setpoint_hz}"
        )
    if (
        fence.violation(
            float(fence.polygon[:, 0].mean()),
            float(fence.polygon[:, 1].mean()),
            cfg.takeoff_altitude,
        )
        == "above ceiling"
        or cfg.takeoff_altitude < fence.floor
    ):
        raise ConfigError(
            f"{where}.takeoff_altitude: {cfg.takeoff_altitude} m is outside the "
            f"altitude limits [{fence.floor}, {fence.ceiling}]"
        )
    try:
        ConeOfDescent(cfg.cone_half_angle_deg, cfg.cone_hysteresis_deg, cfg.cone_radius_at_target)
    except ValueError as e:
        raise ConfigError(f"{where}.cone_half_angle_deg: {e}") from None
    return fence
