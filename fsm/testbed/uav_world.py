"""A simulated UAV, its brick pile and the wall behind the UAV machine's interfaces.

Ground truth: every pile brick's location (`pile`, `held`, `wall:<slot>`, `dropped`), the wall
slots, and placements into a full slot. Faults are seeded: failed grasps, lost tracks,
dropped bricks, a wall not found, geofence refusals and the battery running low.
"""

from __future__ import annotations

import asyncio
import time
from pathlib import Path
from typing import Any

from fsm import interfaces as api
from fsm.bricks import pile_key
from fsm.testbed.common import Faults, Geofence, LostTrack, Unreachable, dist2, write_truth

DEFAULT_RATES = {
    "grasp": 0.3,  # a descent ends without the grasp switch closing (the paper: 16.7 % success)
    "lost": 0.08,  # the track is lost during the descent
    "drop": 0.04,  # the brick falls off on the way to the wall
    "wall": 0.1,  # one look finds no wall segment
    "geofence": 0.03,  # the target brick lies beyond the geofence
    "slip": 0.03,  # the brick falls off the wall
}
PILE = {"R": 24, "G": 12, "B": 6}
DRAIN_PER_M = 0.0015  # battery fraction per metre flown
DRAIN_PER_ACTION = 0.002
VIEW_RADIUS = 5.0  # m: the down camera sees bricks this far from below the UAV


class UavWorld:
    def __init__(self, seed: int = 0, *, rates: dict[str, float] | None = None, time_scale: float = 0.0,
                 truth: Path | None = None, config: Any = None, drain: float = 1.0) -> None:  # fmt: skip
        from fsm.uav import UavMissionConfig, at_wall, uav_slots

        self.cfg = config or UavMissionConfig()
        self.faults = Faults(seed, DEFAULT_RATES if rates is None else rates)
        self.time_scale = time_scale
        self.truth_path = truth
        self.drain = drain
        self.bricks: dict[str, dict[str, Any]] = {}
        px, py = self.cfg.pile
        i = 0
        for t, n in PILE.items():
            for _ in range(n):
                pose = [
                    round(px - 3 + (i % 7) * 1.0, 3),
                    round(py - 3 + (i // 7) * 1.0, 3),
                    0.1,
                    0.0,
                ]
                self.bricks[pile_key(pose)] = {"type": t, "pose": pose, "loc": "pile"}
                i += 1
        self.slots = {s["slot"]: at_wall(self.cfg.wall, s["rel"]) for s in uav_slots(self.cfg)}
        self.wall: dict[str, str] = {}
        self.pose = list(self.cfg.home)
        self.in_air = False
        self.battery = 1.0
        self.held: str | None = None
        self.n = {"grasps": 0, "looks": 0, "gotos": 0, "places": 0}
        self.placed_twice = 0
        self.save()

    def snapshot(self) -> dict[str, Any]:
        return {"robot": "uav", "bricks": self.bricks, "wall": self.wall, "slots": sorted(self.slots),
                "placed_twice": self.placed_twice, "battery": self.battery}  # fmt: skip

    def save(self) -> None:
        write_truth(self.truth_path, self.snapshot())

    async def wait(self, seconds: float) -> None:
        if self.time_scale > 0:
            await asyncio.sleep(seconds * self.time_scale)

    def reset(self) -> None:
        """An MBZIRC reset: the crew brings the UAV home, takes off any brick, swaps the battery."""
        self.pose, self.in_air, self.battery = list(self.cfg.home), False, 1.0
        if self.held is not None:
            self.bricks[self.held]["loc"] = "dropped"
            self.held = None
        self.save()

    def handlers(self) -> dict[str, Any]:
        return {api.FLY_TO: self.goto, api.DESCEND: self.descend, api.ASCEND: self.ascend,
                api.TAKEOFF: self.takeoff, api.LAND: self.land, api.FLIGHT_STATE: self.state,
                api.RELEASE: self.release, api.UAV_GRIPPER_STATE: self.gripper, api.FIND_WALL: self.find_wall}  # fmt: skip

    def tracks(self) -> api.BrickTracks:
        out = []
        if self.in_air:
            for i, (key, b) in enumerate(sorted(self.bricks.items())):
                if b["loc"] == "pile" and dist2(b["pose"], self.pose) < VIEW_RADIUS:
                    out.append(api.Track(id=i, type=b["type"], pose=b["pose"],
                                         confidence=0.5 + 0.5 * self.faults.roll("conf", key)))  # fmt: skip
        return api.BrickTracks(stamp=time.time(), tracks=out)

    def _state(self) -> api.FlightState:
        return api.FlightState(pose=self.pose, in_air=self.in_air, battery=round(self.battery, 4))

    def _move(self, pose: list[float]) -> None:
        self.battery = max(
            0.0,
            self.battery - self.drain * (DRAIN_PER_M * dist2(self.pose, pose) + DRAIN_PER_ACTION),
        )
        self.pose = list(pose)

    def _key_below(self, pose: list[float], radius: float = 0.15) -> str | None:
        for key, b in self.bricks.items():
            if b["loc"] == "pile" and dist2(b["pose"], pose) < radius:
                return key
        return None

    async def goto(self, req: api.FlyTo) -> api.FlightState:
        if not self.in_air:
            raise Unreachable("not flying; take off first")
        key = self._key_below(req.pose) if req.pose[2] <= 2.5 else None  # approaching a brick
        if key is not None and self.faults.hit("geofence", key):
            raise Geofence(f"target {req.pose[:2]} is outside the geofence")
        await self.wait(dist2(self.pose, req.pose) / req.speed)
        self._move(req.pose)
        self.n["gotos"] += 1
        if self.held is not None and self.faults.hit("drop", self.held, self.n["gotos"]):
            self.bricks[self.held]["loc"], self.held = "dropped", None
            self.save()
        return self._state()

    async def descend(self, req: api.Descend) -> api.FlightState:
        if not self.in_air:
            raise Unreachable("not flying")
        if dist2(self.pose, req.target) > req.radius + 2.0 * 0.18:  # outside the cone of descent
            raise Unreachable(
                f"descent from {self.pose[:2]} is outside the cone onto {req.target[:2]}"
            )
        await self.wait(4.0)
        self.n["grasps"] += 1
        key = self._key_below(req.target)
        if req.track >= 0 and key is not None and self.faults.hit("lost", key, self.n["grasps"]):
            raise LostTrack(f"track {req.track} lost during the descent")
        self._move(req.target)
        if (
            self.held is None
            and key is not None
            and not self.faults.hit("grasp", key, self.n["grasps"])
        ):
            self.bricks[key]["loc"], self.held = "held", key
            self.save()
        return self._state()

    async def ascend(self, req: api.Ascend) -> api.FlightState:
        await self.wait(2.0)
        self._move([self.pose[0], self.pose[1], req.altitude, self.pose[3]])
        return self._state()

    async def takeoff(self, req: api.Ascend) -> api.FlightState:
        await self.wait(3.0)
        self.in_air = True
        self._move([self.pose[0], self.pose[1], req.altitude, self.pose[3]])
        return self._state()

    async def land(self, req: api.Empty) -> api.FlightState:
        await self.wait(3.0)
        self.in_air = False
        self._move([self.pose[0], self.pose[1], 0.0, self.pose[3]])
        if dist2(self.pose, self.cfg.home) < 1.0:  # landing at home is where the crew swaps it
            self.battery = 1.0
        return self._state()

    async def state(self, req: api.Empty) -> api.FlightState:
        return self._state()

    async def release(self, req: api.Empty) -> api.UavGripper:
        await self.wait(0.5)
        if self.held is not None:
            key, self.held = self.held, None
            self.bricks[key]["loc"] = "dropped"
            self.n["places"] += 1
            for slot, pose in self.slots.items():
                if dist2(pose, self.pose) < 0.05 and abs(pose[2] + 0.2 - self.pose[2]) < 0.05:
                    if slot in self.wall:
                        self.placed_twice += 1
                    elif not self.faults.hit("slip", slot, self.n["places"]):
                        self.wall[slot] = key
                        self.bricks[key]["loc"] = f"wall:{slot}"
                    break
            self.save()
        return api.UavGripper(grasped=False)

    async def gripper(self, req: api.Empty) -> api.UavGripper:
        return api.UavGripper(grasped=self.held is not None)

    async def find_wall(self, req: api.FindWall) -> api.WallSegment:
        await self.wait(1.0)
        self.n["looks"] += 1
        if dist2(self.pose, self.cfg.wall) > 25.0 or self.faults.hit("wall", self.n["looks"]):
            return api.WallSegment(found=False)
        return api.WallSegment(
            found=True, pose=list(self.cfg.wall), slot_occupied=req.slot in self.wall
        )
