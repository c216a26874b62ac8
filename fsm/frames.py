"""The frames the machines translate between (pure; lists in, lists out; no numpy).

UGV: a brick or wall pose is known in the arena frame ([x, y, z, yaw]); the base reports its
pose in the odometry frame ([x, y, yaw]); the arm is bolted to the base at `mount`
([x, y, z, yaw] in the base frame); the arm service takes UR TCP poses in the arm base frame
([x, y, z, rx, ry, rz], a rotation vector). The gripper always points down, so a TCP pose is
a position and a yaw about the vertical.

UAV: perception and the tracker speak world ENU ([x east, y north, z up], yaw from east,
counter-clockwise); the flight service speaks north, east, altitude around the autopilot's
home and a yaw in degrees from north, clockwise.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

Vec = Sequence[float]


def wrap(a: float) -> float:
    """An angle in (-pi, pi]."""
    a = math.fmod(a + math.pi, 2 * math.pi)
    return a + math.pi if a <= 0 else a - math.pi


def compose2(a: Vec, b: Vec) -> list[float]:
    """SE(2): the pose `b` (given in frame `a`) in the frame `a` is given in."""
    c, s = math.cos(a[2]), math.sin(a[2])
    return [a[0] + c * b[0] - s * b[1], a[1] + s * b[0] + c * b[1], wrap(a[2] + b[2])]


def inverse2(a: Vec) -> list[float]:
    c, s = math.cos(a[2]), math.sin(a[2])
    return [-c * a[0] - s * a[1], s * a[0] - c * a[1], wrap(-a[2])]


def in_frame(frame: Vec, rel: Vec) -> list[float]:
    """[x, y, z, yaw] given relative to `frame` ([x, y, z, yaw], z-up, yaw only) -> outer."""
    x, y, yaw = compose2([frame[0], frame[1], frame[3]], [rel[0], rel[1], rel[3]])
    return [x, y, frame[2] + rel[2], yaw]


def relative_to(frame: Vec, pose: Vec) -> list[float]:
    """The inverse of `in_frame`: `pose` expressed in `frame`."""
    x, y, yaw = compose2(inverse2([frame[0], frame[1], frame[3]]), [pose[0], pose[1], pose[3]])
    return [x, y, pose[2] - frame[2], yaw]


def arm_frame(base_odom: Vec, mount: Vec, odom_origin: Vec = (0.0, 0.0, 0.0)) -> list[float]:
    """The arm base frame in the arena, [x, y, z, yaw]: arena -> odometry -> base -> mount."""
    base = compose2(odom_origin, base_odom)
    x, y, yaw = compose2(base, [mount[0], mount[1], mount[3]])
    return [x, y, mount[2], yaw]


def dist2(a: Vec, b: Vec) -> float:
    """Distance in the plane between two poses or points."""
    return math.hypot(a[0] - b[0], a[1] - b[1])


def rotvec_down(yaw: float) -> list[float]:
    """The UR rotation vector of a tool pointing down and turned `yaw` about the vertical:
    R = Rz(yaw) Rx(pi), a half turn about the horizontal axis (cos yaw/2, sin yaw/2, 0)."""
    return [math.pi * math.cos(yaw / 2), math.pi * math.sin(yaw / 2), 0.0]


def rotvec_tilted(yaw: float, tilt: float) -> list[float]:
    """The UR rotation vector of R = Rz(yaw) Ry(tilt): the tool's z leans `tilt` from the
    vertical towards `yaw` (the wrist scanner's spin axis, leaning towards what it scans)."""
    cy, sy, ct, st = math.cos(yaw), math.sin(yaw), math.cos(tilt), math.sin(tilt)
    r = [[cy * ct, -sy, cy * st], [sy * ct, cy, sy * st], [-st, 0.0, ct]]
    angle = math.acos(max(-1.0, min(1.0, (r[0][0] + r[1][1] + r[2][2] - 1.0) / 2.0)))
    if angle < 1e-9:
        return [0.0, 0.0, 0.0]
    k = angle / (2.0 * math.sin(angle))  # angle < pi here: the tilt stays below a half turn
    return [k * (r[2][1] - r[1][2]), k * (r[0][2] - r[2][0]), k * (r[1][0] - r[0][1])]


def scan_poses(radius: float, height: float, yaws_deg: Vec, tilts_deg: Vec) -> list[list[float]]:
    """TCP poses (arm base frame) of a scan sweep: the wrist at `radius` from the base axis
    and `height` over the arm base, turned to each yaw and leaning by each tilt, in an order
    that moves the arm least (the yaws back and forth, one tilt after the other)."""
    out = []
    for i, tilt in enumerate(tilts_deg):
        for yaw in yaws_deg if i % 2 == 0 else list(reversed(yaws_deg)):
            a = math.radians(yaw)
            out.append([round(radius * math.cos(a), 4), round(radius * math.sin(a), 4), height,
                        *(round(v, 5) for v in rotvec_tilted(a, math.radians(tilt)))])  # fmt: skip
    return out


def yaw_of_rotvec_down(rv: Vec) -> float:
    """The yaw of a pointing-down rotation vector (the inverse of `rotvec_down`)."""
    return wrap(2 * math.atan2(rv[1], rv[0]))


def grip_yaw(yaw: float) -> float:
    """A brick is symmetric under a half turn: grip it with the wrist turned least."""
    y = wrap(yaw)
    if y > math.pi / 2:
        y -= math.pi
    elif y <= -math.pi / 2:
        y += math.pi
    return y


def tcp_pose(arm: Vec, arena_pose: Vec, dz: float = 0.0) -> list[float]:
    """The UR TCP pose (arm base frame) that puts the gripper on `arena_pose`, `dz` above."""
    x, y, z, yaw = relative_to(arm, arena_pose)
    return [x, y, z + dz, *rotvec_down(grip_yaw(yaw))]


def tcp_in_arena(arm: Vec, tcp: Vec) -> list[float]:
    """A UR TCP pose (arm base frame) -> [x, y, z, yaw] in the arena."""
    return in_frame(arm, [tcp[0], tcp[1], tcp[2], yaw_of_rotvec_down(tcp[3:6])])


# ---- UAV ------------------------------------------------------------------------------------
def enu_to_flight(home: Vec, pose: Vec) -> tuple[float, float, float, float]:
    """World ENU [x, y, z, yaw] -> (north, east, altitude, yaw_deg) around `home` (ENU x, y, z)."""
    return (
        pose[1] - home[1],
        pose[0] - home[0],
        pose[2] - home[2],
        math.degrees(wrap(math.pi / 2 - pose[3])),
    )


def flight_to_enu(home: Vec, north: float, east: float, altitude: float) -> list[float]:
    return [home[0] + east, home[1] + north, home[2] + altitude]
