"""The UAV's body pose in the arena frame, from the autopilot's local telemetry.

The autopilot reports north, east, altitude around its home and roll/pitch/yaw (NED, FRD
body, degrees; yaw clockwise from north). The arena frame is x east, y north, z up, and the
body frame the cameras are mounted on is FLU (x forward, y left, z up). `home` is where the
autopilot's home lies in the arena (x east, y north).
"""

from __future__ import annotations

import math

import numpy as np


def body_in_arena(
    north: float,
    east: float,
    altitude: float,
    roll_deg: float,
    pitch_deg: float,
    yaw_deg: float,
    home: tuple[float, float] = (0.0, 0.0),
) -> np.ndarray:
    """T_arena_body (4x4) of an FLU body from NED telemetry."""
    yaw = math.pi / 2 - math.radians(yaw_deg)  # CCW from east
    pitch = -math.radians(pitch_deg)  # FRD nose-up pitch is FLU negative rotation about y
    roll = math.radians(roll_deg)  # FRD and FLU share the x axis
    cy, sy = math.cos(yaw), math.sin(yaw)
    cp, sp = math.cos(pitch), math.sin(pitch)
    cr, sr = math.cos(roll), math.sin(roll)
    Rz = np.array([[cy, -sy, 0.0], [sy, cy, 0.0], [0.0, 0.0, 1.0]])
    Ry = np.array([[cp, 0.0, sp], [0.0, 1.0, 0.0], [-sp, 0.0, cp]])
    Rx = np.array([[1.0, 0.0, 0.0], [0.0, cr, -sr], [0.0, sr, cr]])
    T = np.eye(4)
    T[:3, :3] = Rz @ Ry @ Rx
    T[:3, 3] = [home[0] + east, home[1] + north, altitude]
    return T
