"""The RPCs and topics the two machines drive the robots through, and their message types.

The machines never import a service: these keys and types are the whole contract. Keys are
relative to `<namespace>/<robot>` (the node adds them); an RPC's error comes back as a
`RemoteError` whose `kind` names what happened (`ProtectiveStop`, `Geofence`, `LostTrack`...).
"""

from __future__ import annotations

from typing import Final

import msgspec

from runtime import Message

# ---- UGV --------------------------------------------------------------------------------
DETECT_PILE: Final = "perception/rpc/detect_pile"
ALIGN_PILE: Final = "perception/rpc/align_pile"
DETECT_MARKER: Final = "perception/rpc/detect_marker"
ALIGN_WALL: Final = "perception/rpc/align_wall"
INSPECT_BIN: Final = "perception/rpc/inspect_bin"
MOVE_L: Final = "arm/rpc/move_l"
ARM_UNLOCK: Final = "arm/rpc/unlock"
GRIP: Final = "gripper/rpc/grip"
GRIPPER_STATE: Final = "gripper/rpc/state"
MOVE_COMPARTMENT: Final = "storage/rpc/move_compartment"
DRIVE_TO: Final = "base/rpc/drive_to"
BASE_STOP: Final = "base/rpc/stop"
BASE_STATE: Final = "base/rpc/state"
PLAN: Final = "planning/rpc/plan"

# ---- UAV --------------------------------------------------------------------------------
FLY_TO: Final = "flight/rpc/goto"
DESCEND: Final = "flight/rpc/descend"  # inside the cone of descent
ASCEND: Final = "flight/rpc/ascend"
TAKEOFF: Final = "flight/rpc/takeoff"
LAND: Final = "flight/rpc/land"
FLIGHT_STATE: Final = "flight/rpc/state"
RELEASE: Final = "gripper/rpc/release"
UAV_GRIPPER_STATE: Final = "gripper/rpc/state"
FIND_WALL: Final = "perception/rpc/find_wall"
TRACKS: Final = "tracker/bricks"

FSM_STATE: Final = "fsm/state"  # both robots publish their machine here


class Empty(Message):
    __schema__ = "bw.fsm.Empty"


# ---- UGV perception ---------------------------------------------------------------------
class DetectPile(Message):
    __schema__ = "bw.ugv.perception.DetectPile"
    pile: list[float]  # the world model's guess of the pile pose x, y, yaw
    known: list[list[float]] = []  # poses of bricks the store believes are in the pile


class BrickPose(msgspec.Struct, kw_only=True):
    type: str  # R/G/B/O
    pose: list[float]  # x, y, z, yaw (arena frame)
    confidence: float = 0.0


class PileBricks(Message):
    __schema__ = "bw.ugv.perception.PileBricks"
    bricks: list[BrickPose]


class AlignPile(Message):
    __schema__ = "bw.ugv.perception.AlignPile"
    bricks: list[BrickPose]  # rough poses to refine


class DetectMarker(Message):
    __schema__ = "bw.ugv.perception.DetectMarker"
    guess: list[float]  # expected marker corner x, y, yaw


class MarkerPose(Message):
    __schema__ = "bw.ugv.perception.MarkerPose"
    found: bool
    pose: list[float] = []


class AlignWall(Message):
    __schema__ = "bw.ugv.perception.AlignWall"
    marker: list[float]
    slots: list[str]  # slots whose occupancy to report


class WallView(Message):
    __schema__ = "bw.ugv.perception.WallView"
    found: bool
    occupied: dict[str, str] = {}  # slot -> brick type seen there


class InspectBin(Message):
    __schema__ = "bw.ugv.perception.InspectBin"
    bin: int


class BinView(Message):
    __schema__ = "bw.ugv.perception.BinView"
    count: int


# ---- UGV actuators ----------------------------------------------------------------------
class MoveL(Message):
    __schema__ = "bw.ugv.arm.MoveL"
    pose: list[float]  # x, y, z, yaw; frame below
    frame: str = "arena"  # or "storage": pose relative to the storage rack
    speed: float = 0.25
    until_contact: bool = False  # stop when the gripper's contact switch closes


class ArmResult(Message):
    __schema__ = "bw.ugv.arm.ArmResult"
    reached: bool
    contact: bool = False


class Grip(Message):
    __schema__ = "bw.ugv.gripper.Grip"
    on: bool


class GripperState(Message):
    __schema__ = "bw.ugv.gripper.GripperState"
    magnet: bool
    contact: bool  # the switch that says a brick is held securely


class MoveCompartment(Message):
    __schema__ = "bw.ugv.storage.MoveCompartment"
    compartment: int
    bin: int  # which of its five bins to bring into the arm's reach


class StorageState(Message):
    __schema__ = "bw.ugv.storage.StorageState"
    positions: list[int]  # bin in reach, per compartment


class DriveTo(Message):
    __schema__ = "bw.ugv.base.DriveTo"
    pose: list[float]  # x, y, yaw


class BaseState(Message):
    __schema__ = "bw.ugv.base.BaseState"
    pose: list[float]


# ---- UGV planning -----------------------------------------------------------------------
class PlanRequest(Message):
    __schema__ = "bw.ugv.planning.PlanRequest"
    segment: str  # "orange" or "colour"
    blueprint: list[str]  # one line per layer, top first (colour segment)
    wall: list[float]  # expected marker corner x, y, yaw


class SlotPlan(msgspec.Struct, kw_only=True):
    slot: str
    type: str
    pose: list[float]  # arena frame
    bin: int  # storage bin 0..14 (compartment = bin // 5)
    level: int  # 0 = bottom of the bin's stack


class Stand(msgspec.Struct, kw_only=True):
    pose: list[float]  # base x, y, yaw
    slots: list[str]  # in build order


class BuildPlan(Message):
    __schema__ = "bw.ugv.planning.BuildPlan"
    stands: list[Stand]
    slots: list[SlotPlan]


# ---- UAV --------------------------------------------------------------------------------
class FlyTo(Message):
    __schema__ = "bw.uav.flight.FlyTo"
    pose: list[float]  # x, y, z, yaw
    speed: float = 2.0


class Descend(Message):
    __schema__ = "bw.uav.flight.Descend"
    target: list[float]  # pose to descend onto
    cone_deg: float = 10.0
    hysteresis_deg: float = 3.0
    radius: float = 0.09  # cone radius at the target height
    track: int = -1  # the tracked brick to follow (-1: a fixed target)


class Ascend(Message):
    __schema__ = "bw.uav.flight.Ascend"
    altitude: float


class FlightState(Message):
    __schema__ = "bw.uav.flight.FlightState"
    pose: list[float]
    in_air: bool
    battery: float  # 0..1


class UavGripper(Message):
    __schema__ = "bw.uav.gripper.UavGripper"
    grasped: bool  # the grasp switch


class Track(msgspec.Struct, kw_only=True):
    id: int
    type: str
    pose: list[float]
    confidence: float


class BrickTracks(Message):
    __schema__ = "bw.uav.tracker.BrickTracks"
    stamp: float
    tracks: list[Track]


class FindWall(Message):
    __schema__ = "bw.uav.perception.FindWall"
    guess: list[float]  # expected segment pose x, y, z, yaw
    slot: str = ""  # if set, also report whether this slot holds a brick


class WallSegment(Message):
    __schema__ = "bw.uav.perception.WallSegment"
    found: bool
    pose: list[float] = []
    slot_occupied: bool = False


class MachineState(Message):
    __schema__ = "bw.fsm.MachineState"
    robot: str
    state: str  # nested name, e.g. manipulation.grip
    source: str  # the state it came from
    event: str
    seq: int
    stamp: float
