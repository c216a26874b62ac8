"""A simulated UGV and its arena behind the UGV machine's RPCs, with seeded faults.

Ground truth: where every brick is (`pile`, `held`, `bin:k`, `wall:<slot>`, `dropped`),
the stacks in the 15 storage bins, the wall slots, and the count of placements into a slot
that was already full (a brick placed twice).
"""

from __future__ import annotations

import asyncio
from pathlib import Path
from typing import Any

from fsm import interfaces as api
from fsm.bricks import pile_key
from fsm.testbed.common import Faults, ProtectiveStop, Unreachable, dist2, dist3, write_truth
from services.vocab import BRICK_LENGTH, BrickType

DEFAULT_RATES = {
    "unusable": 0.04,  # a brick whose patch the magnets never hold
    "pick": 0.12,  # one pick attempt fails (contact switch stays open)
    "pstop": 0.01,  # a motion ends in a protective stop
    "block": 0.05,  # the place motion is blocked (wall not where it was perceived)
    "slip": 0.03,  # the brick falls off the wall when released
    "marker": 0.1,  # the marker is not found in one look
    "bingrip": 0.05,  # a grip on a stored brick does not hold
}
PILE_STOCK = {"O": 16, "R": 26, "G": 14, "B": 8}  # the stock the wall needs, plus spares
BIN_STEP = 0.205


class UgvWorld:
    def __init__(self, seed: int = 0, *, rates: dict[str, float] | None = None, time_scale: float = 0.0,
                 truth: Path | None = None, config: Any = None, stock: dict[str, int] | None = None) -> None:  # fmt: skip
        from fsm.ugv import UgvMissionConfig

        self.cfg = config or UgvMissionConfig()
        self.faults = Faults(seed, DEFAULT_RATES if rates is None else rates)
        self.time_scale = time_scale
        self.truth_path = truth
        self.bricks: dict[str, dict[str, Any]] = {}
        px, py = self.cfg.pile[0], self.cfg.pile[1]
        i = 0
        for t, n in (stock or PILE_STOCK).items():
            for _ in range(n):
                pose = [round(px + (i // 12) * 2.0, 3), round(py + (i % 12) * 0.3, 3), 0.1, 0.0]
                self.bricks[pile_key(pose)] = {"type": t, "pose": pose, "loc": "pile"}
                i += 1
        self.bins: list[list[str]] = [[] for _ in range(15)]
        self.wall: dict[str, str] = {}
        self.slot_poses: dict[str, list[float]] = {}
        self.base = list(self.cfg.start)
        self.compartments = [0, 0, 0]
        self.tcp: tuple[str, list[float]] = ("arena", [0.0, 0.0, 1.0, 0.0])
        self.magnet = False
        self.held: str | None = None
        self.pstop = False
        self.n = {"moves": 0, "looks": 0, "places": 0, "grips": 0}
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
        self.base = list(self.cfg.start)
        self.tcp = ("arena", [self.base[0], self.base[1], 1.0, 0.0])
        if self.held is not None:
            self.bricks[self.held]["loc"] = "dropped"
            self.held = None
        self.magnet = False
        self.pstop = False
        self.save()

    def handlers(self) -> dict[str, Any]:
        return {api.DETECT_PILE: self.detect_pile, api.ALIGN_PILE: self.align_pile,
                api.DETECT_MARKER: self.detect_marker, api.ALIGN_WALL: self.align_wall,
                api.INSPECT_BIN: self.inspect_bin, api.MOVE_L: self.move_l, api.ARM_UNLOCK: self.unlock,
                api.GRIP: self.grip, api.GRIPPER_STATE: self.gripper_state,
                api.MOVE_COMPARTMENT: self.move_compartment, api.DRIVE_TO: self.drive_to,
                api.BASE_STOP: self.base_stop, api.BASE_STATE: self.base_state, api.PLAN: self.plan}  # fmt: skip

    # ---- perception ----------------------------------------------------------------------
    async def detect_pile(self, req: api.DetectPile) -> api.PileBricks:
        await self.wait(1.0)
        if dist2(self.base, req.pile) > 4.0:
            return api.PileBricks(bricks=[])
        return api.PileBricks(bricks=[
            api.BrickPose(type=b["type"], pose=b["pose"], confidence=0.3)
            for b in self.bricks.values() if b["loc"] == "pile"
        ])  # fmt: skip

    async def align_pile(self, req: api.AlignPile) -> api.PileBricks:
        await self.wait(2.0)
        out = []
        for d in req.bricks:
            b = self.bricks.get(pile_key(d.pose))
            if b is not None and b["loc"] == "pile":
                conf = 0.5 + 0.5 * self.faults.roll("conf", pile_key(d.pose))
                out.append(api.BrickPose(type=b["type"], pose=b["pose"], confidence=conf))
        return api.PileBricks(bricks=out)

    async def detect_marker(self, req: api.DetectMarker) -> api.MarkerPose:
        await self.wait(1.0)
        self.n["looks"] += 1
        if dist2(self.base, req.guess) > 6.0 or self.faults.hit("marker", self.n["looks"]):
            return api.MarkerPose(found=False)
        return api.MarkerPose(found=True, pose=list(self.cfg.marker))

    async def align_wall(self, req: api.AlignWall) -> api.WallView:
        await self.wait(1.0)
        if dist2(self.base, req.marker) > 6.0:
            return api.WallView(found=False)
        occ = {s: self.bricks[self.wall[s]]["type"] for s in req.slots if s in self.wall}
        return api.WallView(found=True, occupied=occ)

    async def inspect_bin(self, req: api.InspectBin) -> api.BinView:
        await self.wait(0.5)
        return api.BinView(count=len(self.bins[req.bin]))

    # ---- arm and gripper -----------------------------------------------------------------
    def _bin_at(self, pose: list[float]) -> int:
        b = round(pose[0] / BIN_STEP)
        if not 0 <= b < 15:
            raise Unreachable(f"storage pose {pose} is not over a bin")
        if self.compartments[b // 5] != b % 5:
            raise Unreachable(f"bin {b} is not in front of the arm (compartment {b // 5} shows bin "
                              f"{self.compartments[b // 5]})")  # fmt: skip
        return b

    async def move_l(self, req: api.MoveL) -> api.ArmResult:
        await self.wait(2.0)
        if self.pstop:
            raise ProtectiveStop("arm is in protective stop; unlock it first")
        self.n["moves"] += 1
        if self.faults.hit("pstop", self.n["moves"]):
            self.pstop = True
            raise ProtectiveStop("protective stop during move_l")
        contact = False
        if req.frame == "storage":
            b = self._bin_at(req.pose)
            contact = req.until_contact and len(self.bins[b]) > 0
        else:
            for brick in self.bricks.values():
                if brick["loc"] == "pile" and dist3(brick["pose"], req.pose) < 0.15:
                    contact = req.until_contact
                    break
            if not req.until_contact:
                for slot, pose in self.slot_poses.items():
                    if dist3(pose, req.pose) < 0.01:
                        self.n["places"] += 1
                        if self.faults.hit("block", slot, self.n["places"]):
                            return api.ArmResult(reached=False)
        self.tcp = (req.frame, list(req.pose))
        return api.ArmResult(reached=True, contact=contact)

    async def unlock(self, req: api.Empty) -> api.ArmResult:
        await self.wait(3.0)
        self.pstop = False
        return api.ArmResult(reached=True)

    def _under_tcp(self) -> str | None:
        frame, pose = self.tcp
        if frame == "storage":
            b = self._bin_at(pose)
            return self.bins[b][-1] if self.bins[b] else None
        for key, brick in self.bricks.items():
            if brick["loc"] == "pile" and dist3(brick["pose"], pose) < 0.15:
                return key
        return None

    async def grip(self, req: api.Grip) -> api.GripperState:
        await self.wait(0.5)
        self.magnet = req.on
        if req.on and self.held is None:
            key = self._under_tcp()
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
        elif not req.on and self.held is not None:
            self._release()
        self.save()
        return await self.gripper_state(api.Empty())

    def _release(self) -> None:
        key, self.held = self.held, None
        frame, pose = self.tcp
        if frame == "storage":
            b = self._bin_at(pose)
            self.bins[b].append(key)
            self.bricks[key]["loc"] = f"bin:{b}"
            return
        for slot, spose in self.slot_poses.items():
            if dist3(spose, pose) < 0.01:
                if slot in self.wall:
                    self.placed_twice += 1
                elif not self.faults.hit("slip", slot, self.n["places"]):
                    self.wall[slot] = key
                    self.bricks[key]["loc"] = f"wall:{slot}"
                    return
        self.bricks[key]["loc"] = "dropped"

    async def gripper_state(self, req: api.Empty) -> api.GripperState:
        return api.GripperState(magnet=self.magnet, contact=self.held is not None)

    async def move_compartment(self, req: api.MoveCompartment) -> api.StorageState:
        await self.wait(1.5)
        if not (0 <= req.compartment < 3 and 0 <= req.bin < 5):
            raise Unreachable(f"no compartment {req.compartment} bin {req.bin}")
        self.compartments[req.compartment] = req.bin
        return api.StorageState(positions=list(self.compartments))

    # ---- base ----------------------------------------------------------------------------
    async def drive_to(self, req: api.DriveTo) -> api.BaseState:
        await self.wait(0.5 * dist2(self.base, req.pose) + 1.0)
        self.base = list(req.pose)
        self.tcp = ("arena", [self.base[0], self.base[1], 1.0, 0.0])
        return api.BaseState(pose=self.base)

    async def base_stop(self, req: api.Empty) -> api.BaseState:
        return api.BaseState(pose=self.base)

    async def base_state(self, req: api.Empty) -> api.BaseState:
        return api.BaseState(pose=self.base)

    # ---- planning ------------------------------------------------------------------------
    async def plan(self, req: api.PlanRequest) -> api.BuildPlan:
        mx, my = req.wall[0], req.wall[1]
        slots: list[api.SlotPlan] = []
        stands: list[api.Stand] = []
        if req.segment == "orange":  # two stacks of five along the marker's y arm
            for s in range(2):
                y = my + 0.95 + 1.9 * s
                names = []
                for layer in range(5):
                    name = f"O:{s}:{layer}"
                    names.append(name)
                    slots.append(api.SlotPlan(slot=name, type="O", pose=[mx, y, 0.1 + 0.2 * layer, 1.5708],
                                              bin=5 * s + layer, level=0))  # fmt: skip
                stands.append(api.Stand(pose=[mx - 0.9, y, 0.0], slots=names))
        else:
            layers = [line.split() for line in reversed(req.blueprint)]  # bottom layer first
            by_stand: dict[int, list[api.SlotPlan]] = {0: [], 1: [], 2: []}
            for li, tokens in enumerate(layers):
                x = mx + 0.2
                for i, tok in enumerate(tokens):
                    length = BRICK_LENGTH[BrickType(tok)]
                    pose = [round(x + length / 2, 3), my - 0.2, 0.1 + 0.2 * li, 0.0]
                    x += length + 0.057
                    sp = api.SlotPlan(slot=f"C:{li}:{i}", type=tok, pose=pose, bin=0, level=0)
                    by_stand[min(2, int((pose[0] - mx) / 1.35))].append(sp)
            counters = {"R": 0, "G": 0, "B": 0}
            first_bin, per_bin = {"R": 0, "G": 5, "B": 10}, {"R": 4, "G": 2, "B": 1}
            for k in range(3):
                for sp in by_stand[k]:
                    sp.bin = first_bin[sp.type] + counters[sp.type] // per_bin[sp.type]
                    counters[sp.type] += 1
                    slots.append(sp)
                stands.append(api.Stand(pose=[mx + 0.675 + 1.35 * k, my - 1.0, 0.0],
                                        slots=[sp.slot for sp in by_stand[k]]))  # fmt: skip
        for sp in slots:
            self.slot_poses[sp.slot] = sp.pose
        self.save()
        return api.BuildPlan(stands=stands, slots=slots)
