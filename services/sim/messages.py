"""Wire messages of the world service: ground truth, events, and the hardware peers' RPCs."""

from __future__ import annotations

import msgspec
import numpy as np

from runtime.messages import Message, Pose, Quaternion, Time, Vector3
from services.sim.geometry import matrix_from_quat, quat_from_matrix

# Keys under the namespace, robot "sim": bw/sim/world/...
TRUTH = "world/truth"
EVENTS = "world/events"
RPC_SET_ROBOT_POSE = "world/rpc/set_robot_pose"
RPC_SET_TCP = "world/rpc/set_tcp"
RPC_SET_UAV = "world/rpc/set_uav"
RPC_SCORE = "world/rpc/score"
RPC_TRUTH = "world/rpc/truth"


def to_pose(T: np.ndarray) -> Pose:
    x, y, z, w = quat_from_matrix(T[:3, :3])
    p = T[:3, 3]
    return Pose(
        position=Vector3(x=float(p[0]), y=float(p[1]), z=float(p[2])),
        orientation=Quaternion(x=x, y=y, z=z, w=w),
    )


def from_pose(p: Pose) -> np.ndarray:
    T = np.eye(4)
    q = p.orientation
    T[:3, :3] = matrix_from_quat(q.x, q.y, q.z, q.w)
    T[:3, 3] = (p.position.x, p.position.y, p.position.z)
    return T


class BrickTruth(msgspec.Struct, kw_only=True):
    id: str
    type: str  # R | G | B | O
    status: str  # pile | held | placed | dropped | stored
    pose: Pose


class HolderTruth(msgspec.Struct, kw_only=True):
    name: str
    magnet: bool = False
    brick: str = ""  # id of the held brick, "" if none


class RobotTruth(msgspec.Struct, kw_only=True):
    name: str
    pose: Pose


class WorldTruth(Message):
    """Ground truth for scoring and evaluation; never an input to perception."""

    __schema__ = "bw.sim.WorldTruth"
    timestamp: Time = msgspec.field(default_factory=Time)
    bricks: list[BrickTruth] = msgspec.field(default_factory=list)
    robots: list[RobotTruth] = msgspec.field(default_factory=list)
    holders: list[HolderTruth] = msgspec.field(default_factory=list)


class WorldEvent(Message):
    __schema__ = "bw.sim.WorldEvent"
    timestamp: Time = msgspec.field(default_factory=Time)
    brick: str = ""
    what: str = ""  # grasped | placed | dropped | stored
    pose: Pose = msgspec.field(default_factory=Pose)


class SetRobotPose(Message):
    """From the base peer: where a robot's base frame is in the world."""

    __schema__ = "bw.sim.SetRobotPose"
    robot: str = "ugv"
    pose: Pose = msgspec.field(default_factory=Pose)


class SetTcp(Message):
    """From the arm peer: the TCP in the arm's base frame, and the magnet (None = unchanged)."""

    __schema__ = "bw.sim.SetTcp"
    holder: str = "ugv_gripper"
    pose: Pose = msgspec.field(default_factory=Pose)
    magnet: bool | None = None


class SetUav(Message):
    """From the autopilot peer: the UAV's body pose in the world, and its gripper: the magnet
    (None = unchanged) and how far the compliant plate is pushed up towards the body (m)."""

    __schema__ = "bw.sim.SetUav"
    pose: Pose = msgspec.field(default_factory=Pose)
    gripper: bool | None = None
    plate_lift: float = 0.0


class WorldReply(Message):
    __schema__ = "bw.sim.WorldReply"
    events: list[WorldEvent] = msgspec.field(default_factory=list)
    holding: str = ""  # what the addressed gripper holds after the command


class ScoreRequest(Message):
    __schema__ = "bw.sim.ScoreRequest"


class ScoreReply(Message):
    __schema__ = "bw.sim.ScoreReply"
    points: int = 0
    matched: dict[str, str] = msgspec.field(default_factory=dict)  # slot -> brick
    unmatched_bricks: list[str] = msgspec.field(default_factory=list)
    placed: int = 0
    dropped: int = 0
