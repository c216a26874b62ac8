"""The UAV mission machine (Lofty): search, grasp with the cone of descent, place on the wall.

The basic cycle (Lenz et al. 2020, UAV "High-level Control"): fly to the last known pile pose
and fly a search pattern until the brick the blueprint asks for next is tracked; grasp and
lift it; fly to the target relative to the last known wall pose and find the wall segment;
approach the projected place pose and place. Fallbacks: a failed grasp (retried, counted; a
failed attempt took 12 s on average), a lost track, a dropped brick, a lost wall, a geofence
refusal, low battery (return, land, swap, go on).
"""

from __future__ import annotations

import asyncio
import math
from typing import Any, ClassVar

import msgspec

from fsm import frames
from fsm import interfaces as api
from fsm.bricks import COLOUR, Status, pile_key
from fsm.machine import MachineFailed, MissionMachine, Row
from fsm.uav_wall import blueprint_slots
from runtime import RemoteError, RpcTimeout
from services.vocab import BRICK_HEIGHT

GROUPS: dict[str, list[str]] = {
    "": ["idle", "done", "failed"],
    "flight": ["takeoff", "return_home", "land", "swap_battery"],
    "search": ["fly_to_pile", "search_pattern", "select_target"],
    "grasp": ["approach", "descend", "lift", "check_grasp"],
    "transport": ["fly_to_wall", "find_segment", "approach_place", "place", "verify_place"],
    "fallback": [
        "retry_grasp",
        "lost_track",
        "dropped_brick",
        "lost_wall",
        "geofence_refused",
        "low_battery",
    ],
    "recover": ["check_status", "locate", "check_wall", "check_pile"],
}
FL, SE, GR, TR, F, R = "flight.", "search.", "grasp.", "transport.", "fallback.", "recover."
TRANSITIONS: list[Row] = [
    ("start", "idle", FL + "takeoff"),
    ("airborne", FL + "takeoff", SE + "fly_to_pile"),
    ("airborne_held", FL + "takeoff", TR + "fly_to_wall"),
    ("airborne_verify", FL + "takeoff", R + "check_wall"),
    ("airborne_check_pile", FL + "takeoff", R + "check_pile"),
    ("arrived", SE + "fly_to_pile", SE + "search_pattern"),
    ("seen", SE + "search_pattern", SE + "select_target"),
    ("not_seen", SE + "search_pattern", SE + "search_pattern"),
    ("target", SE + "select_target", GR + "approach"),
    ("none", SE + "select_target", SE + "search_pattern"),
    ("finished", SE + "select_target", FL + "return_home"),
    ("above", GR + "approach", GR + "descend"),
    ("touched", GR + "descend", GR + "lift"),
    ("lifted", GR + "lift", GR + "check_grasp"),
    ("held", GR + "check_grasp", TR + "fly_to_wall"),
    ("missed", GR + "check_grasp", F + "retry_grasp"),
    ("retry", F + "retry_grasp", GR + "approach"),
    ("give_up", F + "retry_grasp", SE + "select_target"),
    ("arrived", TR + "fly_to_wall", TR + "find_segment"),
    ("dropped", TR + "fly_to_wall", F + "dropped_brick"),
    ("found", TR + "find_segment", TR + "approach_place"),
    ("lost", TR + "find_segment", F + "lost_wall"),
    ("search", F + "lost_wall", TR + "find_segment"),
    ("above", TR + "approach_place", TR + "place"),
    ("released", TR + "place", TR + "verify_place"),
    ("next", TR + "verify_place", SE + "fly_to_pile"),
    ("missed", TR + "verify_place", F + "dropped_brick"),
    ("look_again", TR + "verify_place", TR + "verify_place"),
    ("search", F + "dropped_brick", SE + "fly_to_pile"),
    ("lost_track", "*", F + "lost_track"),
    ("search", F + "lost_track", SE + "search_pattern"),
    ("geofence", "*", F + "geofence_refused"),
    ("search", F + "geofence_refused", SE + "select_target"),
    ("low_battery", "*", F + "low_battery"),
    ("return", F + "low_battery", FL + "return_home"),
    ("arrived", FL + "return_home", FL + "land"),
    ("landed", FL + "land", FL + "swap_battery"),
    ("finished", FL + "land", "done"),
    ("charged", FL + "swap_battery", FL + "takeoff"),
    ("wait", FL + "swap_battery", FL + "swap_battery"),
    ("restart", "*", R + "check_status"),
    ("checked", R + "check_status", R + "locate"),
    ("resume_ground", R + "locate", FL + "swap_battery"),
    ("resume_held", R + "locate", TR + "fly_to_wall"),
    ("resume_verify", R + "locate", R + "check_wall"),
    ("resume_check_pile", R + "locate", R + "check_pile"),
    ("verified", R + "check_pile", SE + "fly_to_pile"),
    ("look_again", R + "check_pile", R + "check_pile"),
    ("resume_search", R + "locate", SE + "fly_to_pile"),
    ("resume_finish", R + "locate", FL + "return_home"),
    ("verified", R + "check_wall", SE + "fly_to_pile"),
    ("look_again", R + "check_wall", R + "check_wall"),
    ("abort", "*", "failed"),
]

HEIGHT_TOL = 0.1  # m between a track's height and the height a brick is looked for at
TOP = 0.5 * BRICK_HEIGHT  # m from a brick's centre up to its top face, where the plate meets it
SEARCH_PATTERN = [(0, 0), (4, 0), (4, 4), (0, 4), (-4, 4), (-4, 0), (-4, -4), (0, -4), (4, -4)]


class UavMissionConfig(msgspec.Struct, kw_only=True, forbid_unknown_fields=True):
    # world ENU x, y, z, yaw of the autopilot's home: the flight service's north/east origin
    home: list[float] = msgspec.field(default_factory=lambda: [0.0, 0.0, 0.0, 0.0])
    pile: list[float] = msgspec.field(default_factory=lambda: [15.0, -10.0])  # last known pile x, y
    # last known W: world x, y of its centre, the wall's height, the yaw of its axis (the pose
    # UAV perception reports on perception/wall, with the height added)
    wall: list[float] = msgspec.field(default_factory=lambda: [25.0, 15.0, 1.7, 0.0])
    blueprint: list[str] = msgspec.field(
        default_factory=lambda: [" ".join(["R", "R", "G", "B", "R", "G", "R"] * 3)] * 2
    )
    bricks: int = 0  # build only the first n slots (0 = the whole blueprint)
    cruise_alt: float = 6.0
    search_alt: float = 4.0
    max_attempts: int = 3  # grasps of one brick before it is skipped
    max_looks: int = 9  # search waypoints / wall looks in a row before giving up
    low_battery: float = 0.25  # fraction of a full battery
    pile_radius: float = 8.0  # m around the pile within which a track is a pile brick
    land_timeout: float = 60.0  # s from the land command to on the ground
    wall_reads: int = 6  # wall messages one look reads before it gives up (2 Hz: 3 s)
    verify_reads: int = 20  # tracker messages one look at a slot reads before it says no (~2 s)
    # m below the brick's top face the descent aims at: the passive-compliance gripper is
    # pressed onto the brick until its grasp switch closes, it does not stop at the face
    grasp_press: float = 0.05


def uav_slots(cfg: UavMissionConfig) -> list[dict[str, Any]]:
    """Blueprint -> wall slots in build order (bottom layer first), poses in the W's frame."""
    out = blueprint_slots(cfg.blueprint)
    return out[: cfg.bricks] if cfg.bricks else out


def at_wall(wall: list[float], rel: list[float], dz: float = 0.0) -> list[float]:
    """A pose relative to the wall segment's frame, `dz` above, in the world."""
    x, y, z, yaw = frames.in_frame(wall, rel)
    return [x, y, z + dz, yaw]


def track_confidence(t: api.BrickTrackMsg) -> float:
    """How sure the tracker is of a brick: 1 for a point estimate, falling with its spread."""
    cov = t.covariance
    spread = math.sqrt(max(cov[0], 0.0) + max(cov[5], 0.0)) if len(cov) >= 6 else 1.0
    return round(1.0 / (1.0 + 10.0 * spread), 4)


def grasp_height(z: float, cfg: UavMissionConfig) -> float:
    """Where the descent onto a brick whose centre is tracked at height `z` aims: `grasp_press`
    below its top face. A tracked height is good to a few centimetres, and no brick lies
    lower than on the ground (home's height): a brick seen sunk into it is taken as lying on
    it, so the aim does not go below the ground (and the fence's floor) with the noise."""
    return max(z, cfg.home[2] + TOP) + TOP - cfg.grasp_press


def track_at(tracks: list[dict[str, Any]], pose: Any, type_: str, tol: float = 0.15) -> bool:
    """A track of this type at `pose`: within `tol` in the plane and at its height (a brick
    that fell off the wall lies beside its slot, on the ground)."""
    return any(t["type"] == type_ and frames.dist2(t["pose"], pose) < tol
               and abs(t["pose"][2] - pose[2]) < HEIGHT_TOL for t in tracks)  # fmt: skip


class UavMachine(MissionMachine):
    robot: ClassVar[str] = "uav"
    GROUPS = GROUPS
    TRANSITIONS = TRANSITIONS

    def __init__(
        self, store: Any, link: Any, config: UavMissionConfig | None = None, **kw: Any
    ) -> None:
        self.cfg = config or UavMissionConfig()
        self.plan = uav_slots(self.cfg)
        super().__init__(store, link, **kw)

    def initial_ctx(self) -> dict[str, Any]:
        return {"mode": "search", "wp": 0, "looks": 0, "target": None, "verify": None, "tracks": [],
                "wall": list(self.cfg.wall), "in_air": False, "grasped": False, "counters": {}}  # fmt: skip

    def fault_event(self, state: str, exc: RemoteError) -> str | None:
        if exc.kind == api.GEOFENCE:
            self.count("geofence")
            return "geofence"
        return None

    async def rpc(self, key: str, req: msgspec.Struct) -> Any:
        return await self.link.call(key, req, api.UAV_RPCS[key][1])

    # ---- what the UAV senses: the flight state, the tracker, the wall ----------------------
    async def flight_state(self) -> api.FlightState:
        st = await self.link.next_message(api.FLIGHT_TOPIC, api.FlightState, timeout=2.0)
        if st is None:
            raise RpcTimeout(api.FLIGHT_TOPIC, 2.0)
        return st

    async def tracks(self) -> list[dict[str, Any]] | None:
        """Tracks of the tracker's next message, as {id, type, pose, confidence}; None if none came."""
        msg = await self.link.next_message(api.TRACKS, api.BrickTracks, timeout=2.0)
        if msg is None:
            return None
        return [{"id": t.id, "type": t.type, "pose": [*t.position[:3], t.yaw],
                 "confidence": track_confidence(t)} for t in msg.tracks]  # fmt: skip

    async def goto(self, pose: list[float], ok: str) -> str:
        """Fly to a world (ENU) pose; low battery preempts whatever was next."""
        n, e, alt, yaw = frames.enu_to_flight(self.cfg.home, pose)
        await self.rpc(api.GOTO, api.Goto(north=n, east=e, altitude=alt, yaw_deg=yaw))
        st = await self.flight_state()
        self.ctx["grasped"] = st.grasp_switch
        in_air = st.landed_state != "ON_GROUND"
        if (
            in_air
            and st.battery_percent / 100.0 < self.cfg.low_battery
            and self.ctx["mode"] != "home"
        ):
            return "low_battery"
        return ok

    async def climb(self, altitude: float) -> None:
        st = await self.flight_state()
        await self.rpc(api.GOTO, api.Goto(north=st.north, east=st.east, altitude=altitude - self.cfg.home[2],
                                          yaw_deg=st.yaw_deg))  # fmt: skip

    async def magnet(self, on: bool) -> None:
        await self.rpc(api.MAGNET, api.MagnetGrip(on=on))

    def next_slot(self) -> dict[str, Any] | None:
        placed = {b.slot for b in self.bricks.values() if b.status == Status.PLACED}
        return next((s for s in self.plan if s["slot"] not in placed), None)

    def target_brick(self) -> Any:
        return self.bricks[self.ctx["target"]["brick"]]

    def looked(self, event: str) -> str:
        self.ctx["looks"] += 1
        return "abort" if self.ctx["looks"] > self.cfg.max_looks else event

    # ---- flight --------------------------------------------------------------------------
    async def act_takeoff(self) -> str:
        await self.rpc(api.TAKEOFF, api.Takeoff(altitude=self.cfg.cruise_alt))
        self.ctx["in_air"] = True
        if self.ctx["verify"] is not None:
            return (
                "airborne_verify"
                if self.ctx["verify"]["where"] == "wall"
                else "airborne_check_pile"
            )
        held = self.ctx["target"] is not None and self.target_brick().status == Status.HELD
        return "airborne_held" if held else "airborne"

    async def act_return_home(self) -> str:
        self.ctx["mode"] = "home" if self.ctx["mode"] != "finish" else "finish"
        h = self.cfg.home
        return await self.goto([h[0], h[1], h[2] + self.cfg.cruise_alt, h[3]], "arrived")

    async def act_land(self) -> str:
        await self.rpc(api.LAND, api.FlightEmpty())
        t0 = self.link.now()
        while (await self.flight_state()).landed_state != "ON_GROUND":
            if self.link.now() - t0 > self.cfg.land_timeout:
                raise MachineFailed(
                    f"uav: not on the ground {self.cfg.land_timeout:g} s after land"
                )
            await asyncio.sleep(0.05)
        self.ctx["in_air"] = False
        return "finished" if self.ctx["mode"] == "finish" else "landed"

    async def act_swap_battery(self) -> str:
        st = await self.flight_state()
        if st.battery_percent < 90.0:  # the crew swaps it during the reset landing at home asks for
            await asyncio.sleep(0.05)
            return self.looked("wait")
        self.ctx.update(mode="search", looks=0)
        return "charged"

    # ---- search --------------------------------------------------------------------------
    async def act_fly_to_pile(self) -> str:
        self.ctx.update(mode="search", wp=0, looks=0)
        p = self.cfg.pile
        return await self.goto([p[0], p[1], self.cfg.search_alt, 0.0], "arrived")

    async def act_search_pattern(self) -> str:
        wp = SEARCH_PATTERN[self.ctx["wp"] % len(SEARCH_PATTERN)]
        p = self.cfg.pile
        ev = await self.goto([p[0] + wp[0], p[1] + wp[1], self.cfg.search_alt, 0.0], "ok")
        if ev != "ok":
            return ev
        tracks = await self.tracks() or []
        # only bricks of the pile: the wall's bricks are tracked too
        self.ctx["tracks"] = [
            t for t in tracks if frames.dist2(t["pose"], p) < self.cfg.pile_radius
        ]
        self.ctx["wp"] += 1
        return "seen" if self.ctx["tracks"] else self.looked("not_seen")

    async def act_select_target(self) -> str:
        slot = self.next_slot()
        if slot is None:
            self.ctx["mode"] = "finish"
            return "finished"
        by_key = {b.key: b for b in self.bricks.values()}
        options = []
        for t in self.ctx["tracks"]:
            b = by_key.get(pile_key(t["pose"]))
            if t["type"] == slot["type"] and (
                b is None or (b.status == Status.IN_PILE and b.attempts < self.cfg.max_attempts)
            ):
                options.append(t)
        if not options:
            self.ctx["tracks"] = []
            return self.looked("none")
        t = max(options, key=lambda t: (t["confidence"], -t["id"]))
        key = pile_key(t["pose"])
        b = by_key.get(key) or self.new_brick(key=key, type=t["type"], colour=COLOUR.get(t["type"], ""),
                                              status=Status.IN_PILE, pose=tuple(t["pose"]),
                                              pose_source="tracker", confidence=t["confidence"])  # fmt: skip
        self.ctx.update(target={"brick": b.id, "slot": slot["slot"], "track": t["id"]}, looks=0)
        return "target"

    # ---- grasp ---------------------------------------------------------------------------
    async def act_approach(self) -> str:
        b = self.target_brick()
        return await self.goto([b.pose[0], b.pose[1], 2.0, b.pose[3]], "above")

    async def act_descend(self) -> str:
        b = self.target_brick()
        tracks = await self.tracks()
        if tracks is None or not track_at(tracks, b.pose, b.type):
            self.count("lost_track")  # the brick left the view: search again
            return "lost_track"
        await self.magnet(True)
        # no low-battery preemption between touching a brick and checking the grasp: the
        # machine must know what it holds before it flies anywhere
        n, e, alt, yaw = frames.enu_to_flight(
            self.cfg.home,
            [b.pose[0], b.pose[1], grasp_height(b.pose[2], self.cfg), b.pose[3]],
        )
        await self.rpc(api.DESCEND_TO, api.DescendTo(north=n, east=e, altitude=alt, yaw_deg=yaw))  # fmt: skip
        return "touched"

    async def act_lift(self) -> str:
        await self.climb(3.0)
        return "lifted"

    async def act_check_grasp(self) -> str:
        if not (await self.flight_state()).grasp_switch:
            await self.magnet(False)
            return "missed"
        self.mark_target_held()
        return "held"

    async def act_retry_grasp(self) -> str:
        b = self.target_brick()
        b = self.update(b.id, attempts=b.attempts + 1)
        self.count("failed_grasps")
        if b.attempts >= self.cfg.max_attempts:
            self.update(b.id, status=Status.UNUSABLE)
            self.ctx["target"] = None
            return "give_up"
        return "retry"

    # ---- transport and place -------------------------------------------------------------
    def slot_plan(self) -> dict[str, Any]:
        return next(s for s in self.plan if s["slot"] == self.ctx["target"]["slot"])

    async def act_fly_to_wall(self) -> str:
        """To the look pose over the W's centre: from there the cameras see all four segments
        (over a segment's far end the wall's pose is pinned down worst, by centimetres that
        its 6 m lever makes a miss of the slot); then the slot is approached from the pose."""
        self.ctx["mode"] = "transport"
        look = at_wall(self.ctx["wall"], [0.0, 0.0, 0.0, self.slot_plan()["rel"][3]], 3.0)
        ev = await self.goto(look, "arrived")
        return ev if self.ctx["grasped"] else "dropped"

    async def act_find_segment(self) -> str:
        # just arrived: perception uses only frames taken at rest, so look for a while
        w = None
        for _ in range(max(1, self.cfg.wall_reads)):
            w = await self.link.next_message(api.WALL, api.WallMsg, timeout=2.0)
            if w is None or w.found:
                break
        if w is None or not w.found:
            return self.looked("lost")
        self.ctx.update(wall=[w.x, w.y, self.cfg.wall[2], w.yaw], looks=0)
        return "found"

    async def act_lost_wall(self) -> str:
        self.count("lost_wall")
        off = SEARCH_PATTERN[self.ctx["looks"] % len(SEARCH_PATTERN)]
        w = self.cfg.wall
        return await self.goto([w[0] + off[0], w[1] - 4 + off[1], 5.0, 0.0], "search")

    async def act_approach_place(self) -> str:
        return await self.goto(at_wall(self.ctx["wall"], self.slot_plan()["rel"], 1.5), "above")

    async def act_place(self) -> str:
        # down until the brick sits in its slot: the plate on the brick's top face there
        n, e, alt, yaw = frames.enu_to_flight(self.cfg.home, at_wall(self.ctx["wall"], self.slot_plan()["rel"], TOP))  # fmt: skip
        try:
            await self.rpc(api.DESCEND_TO, api.DescendTo(north=n, east=e, altitude=alt, yaw_deg=yaw))  # fmt: skip
        except RemoteError as exc:
            if exc.kind != api.NOT_REACHED:
                raise
            # the brick came down on something above its slot (a brick placed off its own
            # slot): let go there all the same; verify_place says whether it is in its slot
            self.count("place_blocked")
        await self.magnet(False)
        return "released"

    async def slot_seen(self, slot: dict[str, Any]) -> bool | None:
        """Whether the tracker sees a brick of the slot's type on it; None if no tracks came.
        (Nothing senses a wall slot directly; a brick on it is tracked like any other, and a
        brick just let go takes the tracker a few frames: it looks at a few messages.)"""
        pose = at_wall(self.ctx["wall"], slot["rel"])
        seen: bool | None = None
        for _ in range(max(1, self.cfg.verify_reads)):
            tracks = await self.tracks()
            if tracks is None:
                break
            seen = track_at(tracks, pose, slot["type"])
            if seen:
                break
        return seen

    async def act_verify_place(self) -> str:
        t = self.ctx["target"]
        await self.climb(self.ctx["wall"][2] + 2.0)
        seen = await self.slot_seen(self.slot_plan())
        if seen is None:
            return self.looked("look_again")
        if not seen:
            return "missed"
        self.update(t["brick"], status=Status.PLACED, slot=t["slot"], pose_source="wall_plan",
                    pose=tuple(at_wall(self.ctx["wall"], self.slot_plan()["rel"])))  # fmt: skip
        self.ctx.update(target=None, looks=0)
        self.count("placed")
        return "next"

    # ---- fallbacks -----------------------------------------------------------------------
    async def act_dropped_brick(self) -> str:
        self.update(self.ctx["target"]["brick"], status=Status.DROPPED)
        self.ctx["target"] = None
        self.count("dropped")
        await self.magnet(False)
        return "search"

    async def act_lost_track(self) -> str:
        t = self.ctx["target"]
        if t is not None and self.target_brick().status != Status.HELD:
            self.ctx["target"] = None
        await self.climb(self.cfg.search_alt)
        return "search"

    async def act_geofence_refused(self) -> str:
        t, v = self.ctx["target"], self.ctx["verify"]
        if t is not None and self.target_brick().status == Status.HELD:
            return "abort"  # the wall itself outside the fence: a setup error, never fly on
        if t is not None:
            self.update(t["brick"], status=Status.UNUSABLE)  # beyond the fence: leave it
        elif v is not None and v["where"] == "pile":  # cannot even look at it: leave it
            self.update(v["brick"], status=Status.UNUSABLE)
            self.ctx["verify"] = None
        self.ctx["target"] = None
        self.ctx["wp"] += 1  # a search waypoint beyond the fence: the next one
        return "search"

    async def act_low_battery(self) -> str:
        self.count("battery_swaps")
        self.ctx["mode"] = "home"
        return "return"

    # ---- recovery ------------------------------------------------------------------------
    async def act_check_status(self) -> str:
        st = await self.flight_state()
        self.ctx.update(in_air=st.landed_state != "ON_GROUND", grasped=st.grasp_switch)
        return "checked"

    async def act_locate(self) -> str:
        """Account for the one brick that may have moved since the last commit, then resume."""
        t = self.ctx["target"]
        if t is not None:
            b = self.target_brick()
            if self.ctx["grasped"]:
                self.update(b.id, status=Status.HELD, pose_source="gripper")
            elif b.status == Status.HELD:  # placed or dropped since: the wall will tell
                self.ctx["verify"] = {"brick": b.id, "slot": t["slot"], "where": "wall"}
                self.ctx["target"] = None
            else:  # still in the pile, or grasped and then taken off by a reset: look
                self.ctx["verify"] = {"brick": b.id, "where": "pile"}
                self.ctx["target"] = None
        if not self.ctx["in_air"]:
            return "resume_ground"
        if self.ctx["verify"] is not None:
            return "resume_verify" if self.ctx["verify"]["where"] == "wall" else "resume_check_pile"
        if self.ctx["target"] is not None:
            return "resume_held"
        return "resume_finish" if self.ctx["mode"] == "finish" else "resume_search"

    async def act_check_pile(self) -> str:
        v = self.ctx["verify"]
        b = self.bricks[v["brick"]]
        await self.goto([b.pose[0], b.pose[1], self.cfg.search_alt, 0.0], "ok")
        tracks = await self.tracks()
        if tracks is None:
            return self.looked("look_again")
        if not any(pile_key(t["pose"]) == b.key for t in tracks):
            self.update(b.id, status=Status.DROPPED)
        self.ctx.update(verify=None, looks=0)
        return "verified"

    async def act_check_wall(self) -> str:
        v = self.ctx["verify"]
        if v is None:
            return "verified"
        slot = next(s for s in self.plan if s["slot"] == v["slot"])
        await self.goto(at_wall(self.ctx["wall"], slot["rel"], 3.0), "ok")
        seen = await self.slot_seen(slot)
        if seen is None:
            return self.looked("look_again")
        placed_here = any(
            b.slot == v["slot"] and b.status == Status.PLACED for b in self.bricks.values()
        )
        if seen and not placed_here:
            self.update(v["brick"], status=Status.PLACED, slot=v["slot"], pose_source="wall_view")
        else:
            self.update(v["brick"], status=Status.DROPPED)
        self.ctx.update(verify=None, looks=0)
        return "verified"
