"""A simulated UAV, its brick pile and the wall behind the real services' keys and types.

It answers the flight service's RPCs (north/east/altitude around home) and publishes what
the flight service, the tracker and the UAV perception publish (flight state with the
battery and the grasp switch, brick tracks in world ENU, the wall pose). Ground truth: every
pile brick's location (`pile`, `held`, `wall:<slot>`, `dropped`), the wall slots, and
placements into a full slot. Faults are seeded: failed grasps, tracks lost before a
descent, dropped bricks, a wall not seen, geofence refusals and the battery running low.
"""

from __future__ import annotations

import asyncio
import time
from pathlib import Path
from typing import Any

from fsm import frames
from fsm import interfaces as api
from fsm.bricks import pile_key
from fsm.testbed.common import Faults, Unreachable, write_truth
from runtime.messages import Time
from services.vocab import BRICK_HEIGHT

DEFAULT_RATES = {
    "grasp": 0.3,  # a descent ends without the grasp switch closing (the paper: 16.7 % success)
    "lost": 0.08,  # the track of a brick is lost right above it, before the descent
    "drop": 0.04,  # the brick falls off on the way to the wall
    "wall": 0.1,  # the wall is not seen from one waypoint
    "geofence": 0.03,  # the target brick lies beyond the geofence
    "slip": 0.03,  # the brick falls off the wall
}
PILE = {"R": 24, "G": 12, "B": 6}
DRAIN_PER_M = 0.0015  # battery fraction per metre flown
DRAIN_PER_ACTION = 0.002
VIEW_RADIUS = 5.0  # m: the down camera sees bricks this far from below the UAV


class SetpointRefused(Exception):
    """The flight service's safety layer refused a setpoint outside the geofence."""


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
        self.magnet = False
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
        self.magnet = False
        if self.held is not None:
            self.bricks[self.held]["loc"] = "dropped"
            self.held = None
        self.save()

    def handlers(self) -> dict[str, Any]:
        return {api.TAKEOFF: self.takeoff, api.GOTO: self.goto, api.DESCEND_TO: self.descend_to,
                api.HOLD: self.hold, api.LAND: self.land, api.MAGNET: self.grip}  # fmt: skip

    def topics(self) -> dict[str, Any]:
        return {
            api.FLIGHT_TOPIC: self.flight_state,
            api.TRACKS: self.tracks,
            api.WALL: self.wall_msg,
        }

    # ---- what the flight service, the tracker and perception publish ---------------------
    def flight_state(self) -> api.FlightState:
        n, e, alt, yaw = frames.enu_to_flight(self.cfg.home, self.pose)
        return api.FlightState(stamp=Time.from_seconds(time.time()), north=n, east=e, altitude=alt,
                               yaw_deg=yaw, armed=self.in_air, landed_state="IN_AIR" if self.in_air else "ON_GROUND",
                               battery_percent=round(100 * self.battery, 2), health_ok=True, link_up=True,
                               offboard=self.in_air, grasp_switch=self.held is not None, magnet=self.magnet)  # fmt: skip

    def tracks(self) -> api.BrickTracks:
        out = []
        if self.in_air:
            for i, (key, b) in enumerate(sorted(self.bricks.items())):
                if b["loc"] == "pile":
                    low = self.pose[2] - self.cfg.home[2] <= 2.5  # right above it, about to descend
                    if low and self.faults.hit("lost", key, self.n["gotos"]):
                        continue
                    pose = b["pose"]
                elif b["loc"].startswith("wall:"):
                    pose = self.slots[b["loc"][5:]]
                else:
                    continue
                if frames.dist2(pose, self.pose) < VIEW_RADIUS:
                    var = (0.02 * self.faults.roll("conf", key)) ** 2
                    cov = [var if k in (0, 5, 10) else 0.0 for k in range(16)]
                    out.append(api.BrickTrackMsg(id=i, type=b["type"], position=list(pose[:3]), yaw=pose[3],
                                                 covariance=cov, hits=5, sources=["down"]))  # fmt: skip
        return api.BrickTracks(timestamp=Time.from_seconds(time.time()), tracks=out)

    def wall_msg(self) -> api.WallMsg:
        w = self.cfg.wall
        seen = self.in_air and frames.dist2(self.pose, w) <= 25.0
        if not seen or self.faults.hit("wall", self.n["gotos"]):
            return api.WallMsg(timestamp=Time.from_seconds(time.time()), found=False)
        return api.WallMsg(
            timestamp=Time.from_seconds(time.time()), found=True, x=w[0], y=w[1], yaw=w[3]
        )

    # ---- flight RPCs ---------------------------------------------------------------------
    def _result(self, message: str) -> api.FlightResult:
        n, e, alt, _ = frames.enu_to_flight(self.cfg.home, self.pose)
        return api.FlightResult(ok=True, message=message, north=n, east=e, altitude=alt,
                                flight_mode="OFFBOARD" if self.in_air else "LAND")  # fmt: skip

    def _target(self, north: float, east: float, altitude: float, yaw_deg: float) -> list[float]:
        import math

        return [
            *frames.flight_to_enu(self.cfg.home, north, east, altitude),
            math.radians(90.0 - yaw_deg),
        ]

    def _move(self, pose: list[float]) -> None:
        self.battery = max(
            0.0,
            self.battery
            - self.drain * (DRAIN_PER_M * frames.dist2(self.pose, pose) + DRAIN_PER_ACTION),
        )
        self.pose = list(pose)

    def _key_below(self, pose: list[float], radius: float = 0.15) -> str | None:
        for key, b in self.bricks.items():
            if b["loc"] == "pile" and frames.dist2(b["pose"], pose) < radius:
                return key
        return None

    async def takeoff(self, req: api.Takeoff) -> api.FlightResult:
        await self.wait(3.0)
        self.in_air = True
        self._move(
            [self.pose[0], self.pose[1], self.cfg.home[2] + (req.altitude or 2.5), self.pose[3]]
        )
        return self._result("airborne")

    async def goto(self, req: api.Goto) -> api.FlightResult:
        if not self.in_air:
            raise Unreachable("flight: on the ground; call takeoff first")
        pose = self._target(req.north, req.east, req.altitude, req.yaw_deg)
        key = self._key_below(pose) if req.altitude <= 2.5 else None  # approaching a brick
        if key is not None and self.faults.hit("geofence", key):
            raise SetpointRefused(
                f"setpoint north={req.north:.2f} east={req.east:.2f} refused: outside the fence"
            )
        await self.wait(frames.dist2(self.pose, pose) / 2.0)
        # straight up off the pile (the brick keeps its pile pose while held)
        lifting = (
            self.held is not None and frames.dist2(self.bricks[self.held]["pose"], pose) < 0.05
        )
        self._move(pose)
        self.n["gotos"] += 1
        if self.held is not None and self.faults.hit("drop", self.held, self.n["gotos"]):
            # lifting, it falls back where it lay; on the way, it is lost
            self.bricks[self.held]["loc"], self.held = "pile" if lifting else "dropped", None
            self.save()
        return self._result("there")

    async def descend_to(self, req: api.DescendTo) -> api.FlightResult:
        if not self.in_air:
            raise Unreachable("flight: on the ground; call takeoff first")
        target = self._target(req.north, req.east, req.altitude, req.yaw_deg)
        await self.wait(4.0)
        self.n["grasps"] += 1
        self._move(target)
        key = self._key_below(target)
        if self.magnet and self.held is None and key is not None and not self.faults.hit("grasp", key, self.n["grasps"]):  # fmt: skip
            self.bricks[key]["loc"], self.held = "held", key
            self.save()
        return self._result("at target")

    async def hold(self, req: api.FlightEmpty) -> api.FlightResult:
        return self._result("holding")

    async def land(self, req: api.FlightEmpty) -> api.FlightResult:
        await self.wait(3.0)
        self.in_air = False
        self._move([self.pose[0], self.pose[1], self.cfg.home[2], self.pose[3]])
        if (
            frames.dist2(self.pose, self.cfg.home) < 1.0
        ):  # landing at home is where the crew swaps it
            self.battery = 1.0
        return self._result("landing")

    async def grip(self, req: api.MagnetGrip) -> api.FlightResult:
        await self.wait(0.5)
        self.magnet = req.on
        if not req.on and self.held is not None:
            key, self.held = self.held, None
            self.bricks[key]["loc"] = "dropped"
            self.n["places"] += 1
            for slot, pose in self.slots.items():
                if (
                    frames.dist2(pose, self.pose) < 0.05
                    and abs(pose[2] + 0.5 * BRICK_HEIGHT - self.pose[2]) < 0.05
                ):
                    if slot in self.wall:
                        self.placed_twice += 1
                    elif not self.faults.hit("slip", slot, self.n["places"]):
                        self.wall[slot] = key
                        self.bricks[key]["loc"] = f"wall:{slot}"
                    break
            self.save()
        return self._result("magnet on" if req.on else "magnet off")
