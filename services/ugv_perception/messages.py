"""Wire messages of the UGV perception service (RPC requests and answers).

Poses on the wire are [x, y, z, yaw] in the arena frame (the frame of the clouds' poses);
brick poses in requests and answers are relative to the pile / wall frame.
"""

from __future__ import annotations

import msgspec

from runtime import Message


class BrickGuessMsg(msgspec.Struct, kw_only=True):
    id: str
    type: str  # R/G/B/O
    pose: list[float]  # x, y, z, yaw relative to the target


class Align(Message):
    """Trigger with the world model's guess: target pose and the bricks relative to it."""

    __schema__ = "bw.ugv.perception.Align"
    target: str = "pile"  # pile | wall
    pose: list[float] = []  # x, y, z, yaw of the target frame
    bricks: list[BrickGuessMsg] = []
    line_dir: list[float] = []  # the marker's front line (wall only), x, y
    refine_bricks: bool = True
    exclude: list[str] = []  # brick ids not to optimise (far away, not of interest)
    since: float = 0.0  # use the clouds received from then on (a sweep's start); 0 = the window


class BrickEstimate(msgspec.Struct, kw_only=True):
    id: str
    type: str
    pose: list[float]  # x, y, z, yaw relative to the corrected target
    world: list[float]  # x, y, z, yaw in the arena frame
    confidence: float


class AlignResult(Message):
    __schema__ = "bw.ugv.perception.AlignResult"
    found: bool
    reason: str = ""
    pose: list[float] = []  # corrected target pose
    bricks: list[BrickEstimate] = []


class DetectPile(Message):
    __schema__ = "bw.ugv.perception.DetectPileGuess"
    guess: list[float] = []  # optional x, y, yaw of the pile the world model expects
    since: float = 0.0  # as Align's


class PileResult(Message):
    __schema__ = "bw.ugv.perception.PileResult"
    found: bool
    reason: str = ""
    pose: list[float] = []  # x, y, z, yaw; X along the pile's long axis
    extent: list[float] = []  # m, along / across


class DetectMarker(Message):
    __schema__ = "bw.ugv.perception.DetectMarkerRequest"
    window: float = 10.0  # s of camera projections to use


class MarkerResult(Message):
    __schema__ = "bw.ugv.perception.MarkerResult"
    found: bool
    reason: str = ""
    pose: list[float] = []  # x, y, z, yaw of the L's inner corner, x along the front line
    line_dir: list[float] = []


class Capture(Message):
    """Let `revolutions` clouds in from where the scanner stands now: the answer comes once
    that many, received after the request and taken standing still, are kept (one stop of a
    sweep: move the arm, capture, move on; then align with `since` = the sweep's start)."""

    __schema__ = "bw.ugv.perception.Capture"
    revolutions: int = 2
    timeout: float = 5.0  # s (node clock)


class CaptureResult(Message):
    __schema__ = "bw.ugv.perception.CaptureResult"
    found: bool  # that many clouds came in
    reason: str = ""
    clouds: int = 0  # kept since the request
    points: int = 0
    moving: int = 0  # clouds dropped since the request because the scanner moved
