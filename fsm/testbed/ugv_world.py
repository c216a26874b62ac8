"""A simulated UGV and its arena behind the real services' keys and types, with seeded faults.

It answers what the base, storage, arm/gripper, perception and planning services answer
(the planner is the real one), and publishes their state topics. Ground truth: where every
brick is (`pile`, `held`, `bin:k`, `wall:<slot>`, `dropped`), the stacks in the 15 bins,
the wall slots, and the count of placements into a slot that was already full.
"""

from __future__ import annotations

import asyncio
import math
from pathlib import Path
from typing import Any

from drivers.ur import kinematics as kin
from fsm import frames
from fsm import interfaces as api
from fsm.layout import BINS_PER_COMPARTMENT, PileRow, pile_layout, segment_plan
from fsm.testbed.common import Faults, ProtectiveStop, Unreachable, write_truth
from services.vocab import BRICK_HEIGHT as H

DEFAULT_RATES = {
    "unusable": 0.04,  # a brick whose patch the magnets never hold
    "pick": 0.12,  # one pick attempt fails (contact switch stays open)
    "pstop": 0.01,  # a motion ends in a protective stop
    "block": 0.05,  # the place motion is blocked (wall not where it was perceived)
    "slip": 0.03,  # the brick falls off the wall when released
    "marker": 0.1,  # the marker is not found in one look
    "bingrip": 0.05,  # a grip on a stored brick does not hold
}
PILE_STOCK = {"O": 16, "B": 8, "G": 14, "R": 26}  # the stock the wall needs, plus spares
TOL_XY, TOL_Z = 0.05, 0.03
HOME_TCP = [0.3, 0.0, 0.5, *frames.rotvec_down(0.0)]


def stock_rows(stock: dict[str, int], per_row: int = 10) -> list[PileRow]:
    """Pile rows of at most `per_row` bricks holding `stock` (type -> count)."""
    rows = []
    for t, n in stock.items():
        while n > 0:
            rows.append(PileRow(type=t, count=min(n, per_row)))
            n -= per_row
    return rows


class GripFailed(Exception):
    """The gripper's contact switch is open: no brick at the plate (as the arm service says)."""


class UgvWorld:
    def __init__(self, seed: int = 0, *, rates: dict[str, float] | None = None, time_scale: float = 0.0,
                 truth: Path | None = None, config: Any = None) -> None:  # fmt: skip
        from fsm.ugv import UgvMissionConfig

        self.cfg = c = config or UgvMissionConfig()
        self.faults = Faults(seed, DEFAULT_RATES if rates is None else rates)
        self.time_scale = time_scale
        self.truth_path = truth
        jit = [0.4 * (self.faults.roll("jitter", i) - 0.5) for i in range(4)]
        # where the pile and the marker really are: near the machine's guess, not on it
        self.pile = [c.pile[0] + jit[0], c.pile[1] + jit[1], 0.0, c.pile[2] + 0.1 * jit[2]]
        self.marker_pose = [
            c.marker[0] + jit[1],
            c.marker[1] + jit[3],
            0.0,
            c.marker[2] + 0.1 * jit[0],
        ]
        self.bricks: dict[str, dict[str, Any]] = {
            n["id"]: {"type": n["type"], "pose": [round(v, 4) for v in frames.in_frame(self.pile, n["rel"])],
                      "loc": "pile"} for n in pile_layout(c.pile_rows, c.pile_row_gap)}  # fmt: skip
        self.bins: list[list[str]] = [[] for _ in range(3 * BINS_PER_COMPARTMENT)]
        self.wall: dict[str, str] = {}
        self.slot_poses: dict[str, list[float]] = {}
        self.base = frames.compose2(frames.inverse2(c.odom_origin), c.start)
        self.compartments = [0, 0, 0]
        self.tcp = list(HOME_TCP)
        self.magnet = False
        self.held: str | None = None
        self.pstop = False
        self.n = {"moves": 0, "looks": 0, "places": 0, "grips": 0, "captures": 0}
        self.attempts: dict[str, int] = {}
        self.placed_twice = 0
        self.save()

    # ---- truth ---------------------------------------------------------------------------
    def snapshot(self) -> dict[str, Any]:
        return {"robot": "ugv", "bricks": self.bricks, "bins": self.bins, "wall": self.wall,
                "placed_twice": self.placed_twice, "slots": sorted(self.slot_poses)}  # fmt: skip

    def save(self) -> None:
        write_truth(self.truth_path, self.snapshot())

    async def wait(self, seconds: float) -> None:
        if self.time_scale > 0:
            await asyncio.sleep(seconds * self.time_scale)

    def reset(self) -> None:
        """An MBZIRC reset: the crew carries the robot back to its start and takes any brick
        out of the gripper; the stored bricks stay where they are."""
        self.base = frames.compose2(frames.inverse2(self.cfg.odom_origin), self.cfg.start)
        self.tcp = list(HOME_TCP)
        if self.held is not None:
            self.bricks[self.held]["loc"] = "dropped"
            self.held = None
        self.magnet = False
        self.pstop = False
        self.save()

    def handlers(self) -> dict[str, Any]:
        return {api.DETECT_PILE: self.detect_pile, api.DETECT_MARKER: self.detect_marker,
                api.ALIGN: self.align, api.CAPTURE: self.capture, api.MOVE_L: self.move_l,
                api.MOVE_J: self.move_j, api.ARM_STOP: self.arm_stop, api.ARM_RECOVER: self.recover,
                api.GRIP: self.grip, api.RELEASE: self.release,
                api.MOVE_COMPARTMENT: self.move_compartment, api.STORAGE_STATE: self.storage_rpc,
                api.DRIVE_TO: self.drive_to, api.BASE_STOP: self.base_stop,
                api.BASE_STATE: self.base_rpc, api.PLAN: self.plan}  # fmt: skip

    def topics(self) -> dict[str, Any]:
        return {api.GRIPPER_TOPIC: self.gripper_state, api.ARM_TOPIC: self.arm_state,
                api.BASE_TOPIC: self.base_state, api.STORAGE_TOPIC: self.storage_state}  # fmt: skip

    # ---- geometry ------------------------------------------------------------------------
    def arm(self) -> list[float]:
        return frames.arm_frame(self.base, self.cfg.arm_mount, self.cfg.odom_origin)

    def base_in_arena(self) -> list[float]:
        return frames.compose2(self.cfg.odom_origin, self.base)

    def _bin_under(self, tcp: list[float]) -> int | None:
        """The bin (in reach) under a TCP pose in the arm base frame, or None."""
        for c, (x, y, _) in enumerate(self.cfg.storage_bins):
            if math.hypot(tcp[0] - x, tcp[1] - y) < TOL_XY:
                return c * BINS_PER_COMPARTMENT + self.compartments[c]
        return None

    def _stack_top(self, b: int) -> float:
        return self.cfg.storage_bins[b // BINS_PER_COMPARTMENT][2] + H * len(self.bins[b])

    def _pile_brick_at(self, p: list[float], below: bool = False) -> str | None:
        """The pile brick whose top is at `p` (arena), or under it when `below`."""
        for key, b in self.bricks.items():
            top = b["pose"][2] + H / 2
            if b["loc"] == "pile" and frames.dist2(b["pose"], p) < TOL_XY:
                if abs(p[2] - top) < TOL_Z or (below and p[2] <= top):
                    return key
        return None

    def _slot_at(self, p: list[float]) -> str | None:
        for slot, pose in self.slot_poses.items():
            if frames.dist2(pose, p) < 0.02 and abs(pose[2] + H / 2 - p[2]) < 0.02:
                return slot
        return None

    # ---- perception ----------------------------------------------------------------------
    def _near(self, pose: list[float], radius: float) -> bool:
        return frames.dist2(self.base_in_arena(), pose) <= radius

    async def detect_pile(self, req: api.DetectPile) -> api.PileResult:
        await self.wait(1.0)
        if not self._near(self.pile, 8.0):
            return api.PileResult(found=False, reason="no pile in the LiDAR's view")
        return api.PileResult(found=True, reason="ok", pose=list(self.pile), extent=[6.0, 4.0])

    async def detect_marker(self, req: api.DetectMarker) -> api.MarkerResult:
        await self.wait(1.0)
        self.n["looks"] += 1
        if not self._near(self.marker_pose, 6.0) or self.faults.hit("marker", self.n["looks"]):
            return api.MarkerResult(found=False, reason="no marker in the camera's view")
        m = self.marker_pose
        return api.MarkerResult(found=True, reason="ok", pose=list(m), line_dir=[math.cos(m[3]), math.sin(m[3])])  # fmt: skip

    async def capture(self, req: api.Capture) -> api.CaptureResult:
        """A stop of a scan sweep: the revolutions come in (this world's perception sees the
        pile from anywhere near it, so a sweep changes what it answers in no way)."""
        await self.wait(0.1 * req.revolutions)
        self.n["captures"] += 1
        return api.CaptureResult(found=True, reason="ok", clouds=req.revolutions)

    async def align(self, req: api.Align) -> api.AlignResult:
        await self.wait(2.0)
        frame = self.pile if req.target == "pile" else self.marker_pose
        if not self._near(frame, 8.0 if req.target == "pile" else 6.0):
            return api.AlignResult(found=False, reason=f"no {req.target} in the clouds")
        out = []
        for g in req.bricks:
            if req.target == "pile":
                b = self.bricks.get(g.id)
                there = b is not None and b["loc"] == "pile"
                world = list(b["pose"]) if there else frames.in_frame(frame, g.pose)
            else:
                key = self.wall.get(g.id)
                there = key is not None and self.bricks[key]["type"] == g.type
                world = frames.in_frame(frame, g.pose)
            conf = 0.5 + 0.5 * self.faults.roll("conf", g.id) if there else 0.05
            out.append(api.BrickEstimate(id=g.id, type=g.type, pose=frames.relative_to(frame, world),
                                         world=world, confidence=round(conf, 4)))  # fmt: skip
        return api.AlignResult(found=True, reason="ok", pose=list(frame), bricks=out)

    # ---- arm and gripper -----------------------------------------------------------------
    def _result(self, contact: bool = False) -> api.MoveResult:
        return api.MoveResult(q=[0.0] * 6, tcp_pose=list(self.tcp), duration=0.0,
                              contact=contact or self.held is not None)  # fmt: skip

    def _start_motion(self, what: str) -> None:
        if self.pstop:
            raise ProtectiveStop("arm is in protective stop; recover it first")
        self.n["moves"] += 1
        if self.faults.hit("pstop", self.n["moves"]):
            self.pstop = True
            raise ProtectiveStop(f"protective stop during {what}")

    async def move_j(self, req: api.MoveJ) -> api.MoveResult:
        """A joint-space transfer: no contact stop, and it ends where it was sent (the
        machine sends it between poses clear of everything)."""
        await self.wait(2.0)
        if bool(req.q) == bool(req.pose) or len(req.q or req.pose) != 6:
            raise ValueError("move_j: give 6 joint targets q or a 6-number TCP pose, one of them")
        self._start_motion("move_j")
        self.tcp = list(req.pose) if req.pose else kin.forward(req.q).tolist()
        return self._result()

    async def move_l(self, req: api.MoveL) -> api.MoveResult:
        await self.wait(2.0)
        if self.pstop:
            raise ProtectiveStop("arm is in protective stop; recover it first")
        if len(req.pose) != 6:
            raise ValueError(f"move_l: pose: expected 6 numbers, got {len(req.pose)}")
        self._start_motion("move_l")
        target = list(req.pose)
        b = self._bin_under(target)
        if req.until_contact and b is not None:
            top = self._stack_top(b)
            if self.bins[b] and target[2] <= top:  # the plate meets the stack's top brick
                self.tcp = [*target[:2], top, *target[3:]]
                return self._result(True)
        elif b is None:
            p = frames.tcp_in_arena(self.arm(), target)
            if req.until_contact and self._pile_brick_at(p, below=True) is not None:
                key = self._pile_brick_at(p, below=True)
                self.tcp = [*target[:2], target[2] + self.bricks[key]["pose"][2] + H / 2 - p[2], *target[3:]]  # fmt: skip
                return self._result(True)
            slot = self._slot_at(p) if not req.until_contact else None
            if slot is not None:
                self.n["places"] += 1
                if self.faults.hit("block", slot, self.n["places"]):  # stopped short of it
                    self.tcp = [*target[:2], target[2] + 0.05, *target[3:]]
                    return self._result()
        self.tcp = target
        return self._result()

    async def arm_stop(self, req: api.Stop) -> api.ArmState:
        return self.arm_state()

    async def recover(self, req: api.Recover) -> api.ArmState:
        await self.wait(3.0)
        self.pstop = False
        return self.arm_state()

    def _under_plate(self) -> str | None:
        b = self._bin_under(self.tcp)
        if b is not None:
            top = self._stack_top(b)
            return self.bins[b][-1] if self.bins[b] and abs(self.tcp[2] - top) < TOL_Z else None
        return self._pile_brick_at(frames.tcp_in_arena(self.arm(), self.tcp))

    async def grip(self, req: api.Grip) -> api.GripperState:
        await self.wait(0.5)
        self.magnet = True
        if self.held is None:
            key = self._under_plate()
            if key is not None:
                n = self.attempts[key] = self.attempts.get(key, 0) + 1
                stored = self.bricks[key]["loc"].startswith("bin:")
                fails = (
                    self.faults.hit("bingrip", key, n)
                    if stored
                    else (self.faults.hit("unusable", key) or self.faults.hit("pick", key, n))
                )
                if not fails:
                    if stored:
                        self.bins[int(self.bricks[key]["loc"][4:])].pop()
                    self.bricks[key]["loc"] = "held"
                    self.held = key
        self.save()
        if req.require_contact and self.held is None:
            self.magnet = False
            raise GripFailed("grip: contact switch open: no brick at the gripper")
        return self.gripper_state()

    async def release(self, req: api.Release) -> api.GripperState:
        await self.wait(0.5)
        self.magnet = False
        if self.held is not None:
            self._drop_held()
            self.save()
        return self.gripper_state()

    def _drop_held(self) -> None:
        key, self.held = self.held, None
        b = self._bin_under(self.tcp)
        if b is not None:
            if abs(self.tcp[2] - (self._stack_top(b) + H)) < TOL_Z:  # resting on the stack
                self.bins[b].append(key)
                self.bricks[key]["loc"] = f"bin:{b}"
                return
        else:
            slot = self._slot_at(frames.tcp_in_arena(self.arm(), self.tcp))
            if slot is not None:
                if slot in self.wall:
                    self.placed_twice += 1
                elif not self.faults.hit("slip", slot, self.n["places"]):
                    self.wall[slot] = key
                    self.bricks[key]["loc"] = f"wall:{slot}"
                    return
        self.bricks[key]["loc"] = "dropped"

    def gripper_state(self) -> api.GripperState:
        return api.GripperState(magnets=self.magnet, contact=self.held is not None)

    def arm_state(self) -> api.ArmState:
        return api.ArmState(connected=True, q=[0.0] * 6, tcp_pose=list(self.tcp), moving=False,
                            protective_stop=self.pstop, program_running=True)  # fmt: skip

    # ---- storage -------------------------------------------------------------------------
    async def move_compartment(self, req: api.MoveCompartment) -> api.StorageState:
        await self.wait(1.5)
        if not (0 <= req.compartment < 3 and 0 <= req.bin < BINS_PER_COMPARTMENT):
            raise Unreachable(f"no compartment {req.compartment} bin {req.bin}")
        self.compartments[req.compartment] = req.bin
        return self.storage_state()

    async def storage_rpc(self, req: api.StorageEmpty) -> api.StorageState:
        return self.storage_state()

    def storage_state(self) -> api.StorageState:
        return api.StorageState(positions=list(self.compartments))

    # ---- base ----------------------------------------------------------------------------
    async def drive_to(self, req: api.DriveTo) -> api.BaseState:
        await self.wait(0.5 * frames.dist2(self.base, req.pose) + 1.0)
        if len(req.pose) != 3:
            raise ValueError(f"drive_to: pose must be 3 finite numbers [x, y, yaw], got {req.pose}")
        self.base = list(req.pose)
        return api.BaseState(pose=list(self.base), status="arrived")

    async def base_stop(self, req: api.BaseEmpty) -> api.BaseState:
        return self.base_state()

    async def base_rpc(self, req: api.BaseEmpty) -> api.BaseState:
        return self.base_state()

    def base_state(self) -> api.BaseState:
        return api.BaseState(pose=list(self.base))

    # ---- planning: the real planner -------------------------------------------------------
    async def plan(self, req: api.PlanRequest) -> api.PlanReply:
        from services.planning.service import PlanningConfig, plan_reply

        reply = plan_reply(req, PlanningConfig())
        for segment in self.cfg.segments:
            for slot in segment_plan(reply, segment, self.cfg.stand_distance)["slots"].values():
                self.slot_poses[slot["slot"]] = frames.in_frame(self.marker_pose, slot["rel"])
        self.save()
        return reply
