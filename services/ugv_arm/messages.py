"""Messages of the arm and gripper services (`bw/ugv/arm/...`, `bw/ugv/gripper/...`)."""

from __future__ import annotations

from runtime import Message


class MoveL(Message):
    """Straight TCP line to `pose` ([x, y, z, rx, ry, rz], base frame, m and rotation vector)."""

    __schema__ = "bw.ugv.arm.MoveL"
    pose: list[float]
    speed: float = 0.25  # m/s
    accel: float = 1.2  # m/s^2
    until_contact: bool = False  # stop as soon as the gripper's contact switch closes


class MoveJ(Message):
    """Joint-space move, to joint targets `q` or to a TCP `pose` (the service solves the IK:
    the solution that moves the leading joint least). Give one of the two. The path is a
    straight line in joint space, which is what transfers between far-apart poses need (a
    straight TCP line between them may pass through the base column)."""

    __schema__ = "bw.ugv.arm.MoveJ"
    q: list[float] = []  # rad, base to wrist 3
    pose: list[float] = []  # [x, y, z, rx, ry, rz], base frame, as MoveL's
    speed: float = 1.05  # rad/s of the leading joint
    accel: float = 1.4  # rad/s^2


class Stop(Message):
    __schema__ = "bw.ugv.arm.Stop"
    decel: float = 3.0  # m/s^2


class Recover(Message):
    __schema__ = "bw.ugv.arm.Recover"


class MoveResult(Message):
    __schema__ = "bw.ugv.arm.MoveResult"
    q: list[float]
    tcp_pose: list[float]
    contact: bool
    duration: float  # s the motion took (node clock)


class ArmState(Message):
    __schema__ = "bw.ugv.arm.ArmState"
    connected: bool
    q: list[float]
    tcp_pose: list[float]
    moving: bool
    protective_stop: bool
    program_running: bool
    error: str = ""


class Grip(Message):
    __schema__ = "bw.ugv.gripper.Grip"
    require_contact: bool = True  # fail (magnets off again) if the contact switch is open


class Release(Message):
    __schema__ = "bw.ugv.gripper.Release"


class GripperState(Message):
    __schema__ = "bw.ugv.gripper.GripperState"
    magnets: bool  # all magnets on
    contact: bool  # contact switch closed: a brick is against the plate
    connected: bool = True
