"""The RPCs and topics the two machines drive the robots through: the real services' own.

Every key is the one the service serves (relative to `<namespace>/<robot>`; the node adds
that), and every request, reply and topic type is imported from the service's `messages`
module, never copied: `RPCS` and `TOPICS` are the whole contract, one table per machine,
checked against the running services by tests/fsm/test_contract.py. A simulated actuator
service that serves the same keys with the same types can stand in for any of them.

The `messages` modules are light (msgspec and runtime only); importing them is what the
machine's process pays for its contract. An RPC's error comes back as a `RemoteError` whose
`kind` is the remote exception's class name: the kinds the machines react to are below.
"""

from __future__ import annotations

from typing import Final

from runtime import Message
from services.planning.messages import PlanReply, PlanRequest
from services.tracking.messages import BrickTrackMsg, BrickTracks
from services.uav_flight.messages import DescendTo, FlightResult, FlightState, Goto, Takeoff
from services.uav_flight.messages import Empty as FlightEmpty
from services.uav_flight.messages import Grip as MagnetGrip
from services.uav_perception.messages import WallMsg
from services.ugv_arm.messages import (
    ArmState,
    Grip,
    GripperState,
    MoveJ,
    MoveL,
    MoveResult,
    Recover,
    Release,
    Stop,
)
from services.ugv_base.messages import BaseState, DriveTo
from services.ugv_base.messages import Empty as BaseEmpty
from services.ugv_perception.messages import (
    Align,
    AlignResult,
    BrickEstimate,
    BrickGuessMsg,
    Capture,
    CaptureResult,
    DetectMarker,
    DetectPile,
    MarkerResult,
    PileResult,
)
from services.ugv_storage.messages import Empty as StorageEmpty
from services.ugv_storage.messages import MoveCompartment, StorageState

__all__ = [
    "Align", "AlignResult", "ArmState", "BaseEmpty", "BaseState", "BrickEstimate",
    "BrickGuessMsg", "Capture", "CaptureResult", "BrickTrackMsg", "BrickTracks", "DescendTo", "DetectMarker", "DetectPile",
    "DriveTo", "FlightEmpty", "FlightResult", "FlightState", "Goto", "Grip", "GripperState",
    "MachineState", "MagnetGrip", "MarkerResult", "MoveCompartment", "MoveJ", "MoveL", "MoveResult",
    "PileResult", "PlanReply", "PlanRequest", "Recover", "Release", "StorageEmpty",
    "StorageState", "Stop", "Takeoff", "WallMsg",
]  # fmt: skip

# ---- UGV: services/ugv_base, ugv_storage, ugv_arm, ugv_perception, planning ---------------
DRIVE_TO: Final = "base/rpc/drive_to"
BASE_STOP: Final = "base/rpc/stop"
BASE_STATE: Final = "base/rpc/state"
MOVE_COMPARTMENT: Final = "storage/rpc/move_compartment"
STORAGE_STATE: Final = "storage/rpc/state"
MOVE_L: Final = "arm/rpc/move_l"
MOVE_J: Final = "arm/rpc/move_j"  # joint space, to a TCP pose: transfers between far poses
ARM_STOP: Final = "arm/rpc/stop"
ARM_RECOVER: Final = "arm/rpc/recover"
GRIP: Final = "gripper/rpc/grip"
RELEASE: Final = "gripper/rpc/release"
DETECT_PILE: Final = "perception/rpc/detect_pile"
DETECT_MARKER: Final = "perception/rpc/detect_marker"
ALIGN: Final = "perception/rpc/align"
CAPTURE: Final = "perception/rpc/capture"  # one stop of a scan sweep
PLAN: Final = "planning/rpc/plan"
# topics
GRIPPER_TOPIC: Final = "gripper/state"  # the contact switch
ARM_TOPIC: Final = "arm/state"
BASE_TOPIC: Final = "base/state"
STORAGE_TOPIC: Final = "storage/state"

# ---- UAV: services/uav_flight, tracking, uav_perception -----------------------------------
TAKEOFF: Final = "uav_flight/rpc/takeoff"
GOTO: Final = "uav_flight/rpc/goto"
DESCEND_TO: Final = "uav_flight/rpc/descend_to"  # inside the cone of descent
HOLD: Final = "uav_flight/rpc/hold"
LAND: Final = "uav_flight/rpc/land"
MAGNET: Final = "uav_flight/rpc/grip"
FLIGHT_TOPIC: Final = "uav_flight/state"  # pose, battery, landed state, the grasp switch
TRACKS: Final = "tracker/bricks"
WALL: Final = "perception/wall"

FSM_STATE: Final = "fsm/state"  # both robots publish their machine here

# ---- error kinds (the remote exception's class name) --------------------------------------
PROTECTIVE_STOP: Final = "ProtectiveStop"  # drivers.ur.errors.ProtectiveStop
GEOFENCE: Final = "SetpointRefused"  # services.uav_flight.safety.SetpointRefused
NOT_REACHED: Final = "NotReached"  # services.uav_flight.service.NotReached

# key -> (request type, reply type), per machine
UGV_RPCS: Final[dict[str, tuple[type[Message], type[Message]]]] = {
    DRIVE_TO: (DriveTo, BaseState),
    BASE_STOP: (BaseEmpty, BaseState),
    BASE_STATE: (BaseEmpty, BaseState),
    MOVE_COMPARTMENT: (MoveCompartment, StorageState),
    STORAGE_STATE: (StorageEmpty, StorageState),
    MOVE_L: (MoveL, MoveResult),
    MOVE_J: (MoveJ, MoveResult),
    ARM_STOP: (Stop, ArmState),
    ARM_RECOVER: (Recover, ArmState),
    GRIP: (Grip, GripperState),
    RELEASE: (Release, GripperState),
    DETECT_PILE: (DetectPile, PileResult),
    DETECT_MARKER: (DetectMarker, MarkerResult),
    ALIGN: (Align, AlignResult),
    CAPTURE: (Capture, CaptureResult),
    PLAN: (PlanRequest, PlanReply),
}
UGV_TOPICS: Final[dict[str, type[Message]]] = {
    GRIPPER_TOPIC: GripperState,
    ARM_TOPIC: ArmState,
    BASE_TOPIC: BaseState,
    STORAGE_TOPIC: StorageState,
}
UAV_RPCS: Final[dict[str, tuple[type[Message], type[Message]]]] = {
    TAKEOFF: (Takeoff, FlightResult),
    GOTO: (Goto, FlightResult),
    DESCEND_TO: (DescendTo, FlightResult),
    HOLD: (FlightEmpty, FlightResult),
    LAND: (FlightEmpty, FlightResult),
    MAGNET: (MagnetGrip, FlightResult),
}
UAV_TOPICS: Final[dict[str, type[Message]]] = {
    FLIGHT_TOPIC: FlightState,
    TRACKS: BrickTracks,
    WALL: WallMsg,
}


class MachineState(Message):
    """The machine's own topic (`bw/<robot>/fsm/state`): each committed state."""

    __schema__ = "bw.fsm.MachineState"
    robot: str
    state: str  # nested name, e.g. manipulation.grip
    source: str  # the state it came from
    event: str
    seq: int
    stamp: float
