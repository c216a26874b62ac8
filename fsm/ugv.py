"""The UGV mission machine (Bob): collect, store, build; orange segment first, then colour.

Strategy as in Lenz et al. 2020, "High-level Control": pick up all 10 orange bricks, build the
orange segment from its two stands, then collect all 35 colour bricks and build the colour
segment in the build order the planner gives. Storage is a stack per bin, so bricks go into
a bin in the reverse of the order they are built in.
"""

from __future__ import annotations

import math
from typing import Any, ClassVar

import msgspec

from fsm import frames
from fsm import interfaces as api
from fsm.bricks import COLOUR, Status
from fsm.layout import BINS_PER_COMPARTMENT, PileRow, default_rows, pile_layout, segment_plan
from fsm.machine import MissionMachine, Row
from runtime import RemoteError, RpcTimeout
from services.vocab import BRICK_HEIGHT

# ---- the table ---------------------------------------------------------------------------
GROUPS: dict[str, list[str]] = {
    "": ["idle", "done", "failed"],
    "planning": ["plan"],
    "locomotion": ["drive_to_pile", "drive_to_stand", "drive_to_start"],
    "perception": ["scan_pile", "detect_pile", "align_pile", "detect_marker", "align_wall"],
    "manipulation": [
        "select_brick",
        "approach",
        "descend",
        "grip",
        "check_contact",
        "lift",
        "store",
        "release_in_bin",
        "select_slot",
        "take_from_bin",
        "grip_stored",
        "check_stored",
        "place",
        "release",
        "verify_place",
    ],  # fmt: skip
    "storage": ["move_compartment", "move_compartment_take"],
    "fallback": ["retry_pick", "skip_brick", "reperceive_wall", "dropped", "protective_stop"],
    "recover": ["check_gripper", "locate"],
}

P, L, S, M, F, R = (
    "planning.",
    "locomotion.",
    "perception.",
    "manipulation.",
    "fallback.",
    "recover.",
)
ST = "storage."
TRANSITIONS: list[Row] = [
    ("start", "idle", P + "plan"),
    ("planned", P + "plan", L + "drive_to_pile"),
    # collect: sweep the wrist scanner over the pile, find and align it, pick what is seen
    ("arrived", L + "drive_to_pile", S + "scan_pile"),
    ("scanned", S + "scan_pile", S + "detect_pile"),
    ("detected", S + "detect_pile", S + "align_pile"),
    ("nothing", S + "detect_pile", S + "scan_pile"),
    ("aligned", S + "align_pile", M + "select_brick"),
    ("nothing", S + "align_pile", S + "scan_pile"),
    ("target", M + "select_brick", M + "approach"),
    ("holding", M + "select_brick", M + "lift"),
    ("reperceive", M + "select_brick", S + "scan_pile"),
    ("collected", M + "select_brick", L + "drive_to_stand"),
    ("above", M + "approach", M + "descend"),
    ("contact", M + "descend", M + "grip"),
    ("no_contact", M + "descend", F + "retry_pick"),
    ("gripped", M + "grip", M + "check_contact"),
    ("held", M + "check_contact", M + "lift"),
    ("not_held", M + "check_contact", F + "retry_pick"),
    ("lifted", M + "lift", ST + "move_compartment"),
    ("moved", ST + "move_compartment", M + "store"),
    ("over_bin", M + "store", M + "release_in_bin"),
    ("stored", M + "release_in_bin", M + "select_brick"),
    ("retry", F + "retry_pick", M + "select_brick"),
    ("give_up", F + "retry_pick", F + "skip_brick"),
    ("skipped", F + "skip_brick", M + "select_brick"),
    # build: from each stand of the plan, take bricks from storage and place them
    ("arrived", L + "drive_to_stand", S + "detect_marker"),
    ("marker", S + "detect_marker", S + "align_wall"),
    ("no_marker", S + "detect_marker", S + "detect_marker"),
    ("aligned", S + "align_wall", M + "select_slot"),
    ("lost", S + "align_wall", S + "detect_marker"),
    ("slot", M + "select_slot", ST + "move_compartment_take"),
    ("holding", M + "select_slot", M + "place"),
    ("next_stand", M + "select_slot", L + "drive_to_stand"),
    ("missing", M + "select_slot", L + "drive_to_pile"),
    ("segment_done", M + "select_slot", P + "plan"),
    ("finished", M + "select_slot", L + "drive_to_start"),
    ("moved", ST + "move_compartment_take", M + "take_from_bin"),
    ("contact", M + "take_from_bin", M + "grip_stored"),
    ("no_contact", M + "take_from_bin", F + "dropped"),
    ("gripped", M + "grip_stored", M + "check_stored"),
    ("held", M + "check_stored", M + "place"),
    ("not_held", M + "check_stored", M + "take_from_bin"),
    ("at_slot", M + "place", M + "release"),
    ("blocked", M + "place", F + "reperceive_wall"),
    ("realigned", F + "reperceive_wall", M + "place"),
    ("released", M + "release", M + "verify_place"),
    ("verified", M + "verify_place", M + "select_slot"),
    ("missing", M + "verify_place", F + "dropped"),
    ("look_again", M + "verify_place", M + "verify_place"),
    ("build", F + "dropped", M + "select_slot"),
    ("collect", F + "dropped", M + "select_brick"),
    ("arrived", L + "drive_to_start", "done"),
    # faults and recovery: a protective stop or a restart re-perceives, then resumes
    ("protective_stop", "*", F + "protective_stop"),
    ("cleared", F + "protective_stop", R + "check_gripper"),
    ("restart", "*", R + "check_gripper"),
    ("checked", R + "check_gripper", R + "locate"),
    ("resume_plan", R + "locate", P + "plan"),
    ("resume_collect", R + "locate", L + "drive_to_pile"),
    ("resume_held", R + "locate", M + "lift"),
    ("resume_build", R + "locate", L + "drive_to_stand"),
    ("resume_finish", R + "locate", L + "drive_to_start"),
    ("abort", "*", "failed"),
]


class UgvMissionConfig(msgspec.Struct, kw_only=True, forbid_unknown_fields=True):
    # what the machine expects before it looks (arena frame, x, y, yaw)
    pile: list[float] = msgspec.field(default_factory=lambda: [10.0, 5.0, 0.0])
    pile_stand: list[float] = msgspec.field(default_factory=lambda: [10.0, 1.5, 1.5708])
    pile_rows: list[PileRow] = msgspec.field(default_factory=default_rows)
    pile_row_gap: float = 0.4  # m between the pile's rows along its X
    start: list[float] = msgspec.field(default_factory=lambda: [0.0, 0.0, 0.0])
    marker: list[float] = msgspec.field(default_factory=lambda: [20.0, 10.0, 0.0])
    blueprint: list[str] = msgspec.field(default_factory=lambda: ["R R G B R G R"] * 5)
    segments: list[str] = msgspec.field(default_factory=lambda: ["orange", "colour"])
    # the robot
    odom_origin: list[float] = msgspec.field(default_factory=lambda: [0.0, 0.0, 0.0])  # arena
    arm_mount: list[float] = msgspec.field(default_factory=lambda: [0.35, 0.0, 0.45, 0.0])
    # the stops of the pile scan (TCP poses, arm base frame): the wrist 0.9 m out and 1 m up,
    # turned across the pile in front, the scanner's spin axis leaning towards it by 25 deg
    # (far rows), 45 and 65 deg (near rows), a few revolutions at each stop
    scan_poses: list[list[float]] = msgspec.field(
        default_factory=lambda: frames.scan_poses(0.9, 1.0, [-50, -25, 0, 25, 50], [25, 45, 65])
    )
    scan_revolutions: int = 2
    # floor of the bin each compartment's belt brings into reach, arm base frame x, y, z
    storage_bins: list[list[float]] = msgspec.field(
        default_factory=lambda: [[-0.45, -0.35, -0.2], [-0.45, 0.0, -0.2], [-0.45, 0.35, -0.2]]
    )
    stand_distance: float = 1.0  # m from the wall's centre line to the base when building
    pick_distance: float = 0.9  # m from a pile brick to the base when picking it
    present: float = 0.3  # align confidence from which a brick counts as there
    max_attempts: int = 3  # picks of one brick before it is skipped as unusable
    max_looks: int = 4  # perceptions in a row that find nothing before giving up


H = BRICK_HEIGHT
ABOVE = 0.3  # m above a brick's top for approaches and lifts
CLEAR = 1.2  # m above a bin's floor: over the storage, clear of every stack
DROP = 0.005  # m a stored brick is released above the stack it goes on
LIFT_XY = 0.05  # m: a plate this close to over the held brick's pile pose lifts from there


def reached(r: api.MoveResult, target: list[float], tol: float = 0.01) -> bool:
    return all(abs(a - b) <= tol for a, b in zip(r.tcp_pose[:3], target[:3], strict=False))


class UgvMachine(MissionMachine):
    robot: ClassVar[str] = "ugv"
    GROUPS = GROUPS
    TRANSITIONS = TRANSITIONS

    def __init__(
        self, store: Any, link: Any, config: UgvMissionConfig | None = None, **kw: Any
    ) -> None:
        self.cfg = config or UgvMissionConfig()
        self.layout = pile_layout(self.cfg.pile_rows, self.cfg.pile_row_gap)
        super().__init__(store, link, **kw)

    def initial_ctx(self) -> dict[str, Any]:
        return {"seg": 0, "mode": "plan", "plan": None, "stand": 0, "target": None,
                "verify": None, "seen": [], "looks": 0, "marker": None, "pile": None, "since": 0.0,
                "base": list(self.cfg.start), "counters": {}}  # fmt: skip

    def fault_event(self, state: str, exc: RemoteError) -> str | None:
        if exc.kind == api.PROTECTIVE_STOP:
            self.count("protective_stops")
            self.log.warning(f"ugv: {state}: {exc.remote_message}")
            return "protective_stop"
        return None

    # ---- helpers -------------------------------------------------------------------------
    async def rpc(self, key: str, req: msgspec.Struct) -> Any:
        return await self.link.call(key, req, api.UGV_RPCS[key][1])

    async def arm_tcp(self) -> list[float]:
        """Where the TCP is now (arm base frame), from a sample of the arm's state topic."""
        st = await self.link.next_message(api.ARM_TOPIC, api.ArmState, timeout=2.0)
        if st is None or len(st.tcp_pose) != 6:
            raise RpcTimeout(api.ARM_TOPIC, 2.0)
        return list(st.tcp_pose)

    async def contact_closed(self) -> bool:
        """The gripper's contact switch, from a sample of its state topic newer than this call."""
        g = await self.link.next_message(api.GRIPPER_TOPIC, api.GripperState, timeout=2.0)
        if g is None:
            raise RpcTimeout(api.GRIPPER_TOPIC, 2.0)
        return g.contact

    def arm(self) -> list[float]:
        return frames.arm_frame(self.ctx["base"], self.cfg.arm_mount, self.cfg.odom_origin)

    async def drive(self, arena_pose: list[float]) -> None:
        odom = frames.compose2(frames.inverse2(self.cfg.odom_origin), arena_pose)
        st = await self.rpc(api.DRIVE_TO, api.DriveTo(pose=odom))
        self.ctx["base"] = list(st.pose[:3])

    async def move(
        self, tcp: list[float], *, speed: float = 0.25, until_contact: bool = False
    ) -> api.MoveResult:
        return await self.rpc(api.MOVE_L, api.MoveL(pose=tcp, speed=speed, until_contact=until_contact))  # fmt: skip

    async def transfer(self, tcp: list[float], *, speed: float = 1.0) -> api.MoveResult:
        """A joint-space move to a TCP pose far from here (pile, bins, wall, scan stops): a
        straight TCP line between them may have no joint solution near the base axis."""
        return await self.rpc(api.MOVE_J, api.MoveJ(pose=tcp, speed=speed))

    async def move_over(self, arena_pose: list[float] | tuple[float, ...], dz: float, *, transfer: bool = False,
                        **kw: Any) -> tuple[api.MoveResult, list[float]]:  # fmt: skip
        """Move the gripper plate onto the top of the brick at `arena_pose`, `dz` above it (in
        joint space with `transfer`, from somewhere far)."""
        tcp = frames.tcp_pose(self.arm(), list(arena_pose), H / 2 + dz)
        return (await self.transfer(tcp) if transfer else await self.move(tcp, **kw)), tcp

    def bin_tcp(self, bin_: int, z: float) -> list[float]:
        """Over the bin (in reach), `z` above its floor, in the arm base frame."""
        x, y, z0 = self.cfg.storage_bins[bin_ // BINS_PER_COMPARTMENT]
        return [x, y, z0 + z, *frames.rotvec_down(0.0)]

    def slots(self) -> dict[str, dict[str, Any]]:
        return self.ctx["plan"]["slots"]

    def slot_pose(self, slot: str) -> list[float]:
        return frames.in_frame(self.marker_pose(), self.slots()[slot]["rel"])

    def marker_pose(self) -> list[float]:
        m = self.ctx["marker"]
        return list(m) if m else [self.cfg.marker[0], self.cfg.marker[1], 0.0, self.cfg.marker[2]]

    def brick_at(self, slot: str, *statuses: str) -> Any:
        for b in self.bricks.values():
            if b.slot == slot and b.status in statuses:
                return b
        return None

    def in_bin(self, bin_: int) -> list[Any]:
        return [b for b in self.bricks.values() if b.status == Status.IN_STORAGE and b.bin == bin_]

    def needed(self) -> list[str]:
        """Slots of this segment with no brick stored, held or placed for them, in loading order."""
        taken = {b.slot for b in self.bricks.values()
                 if b.status in (Status.IN_STORAGE, Status.HELD, Status.PLACED)}  # fmt: skip
        return [s for s in self.ctx["plan"]["loading"] if s not in taken]

    def target_held(self) -> bool:
        t = self.ctx["target"]
        return t is not None and self.bricks[t["brick"]].status == Status.HELD

    def give_up_or(self, event: str) -> str:
        self.ctx["looks"] += 1
        return "abort" if self.ctx["looks"] > self.cfg.max_looks else event

    def mark_stored(self, brick_id: int, t: dict[str, Any], level: int) -> None:
        self.update(brick_id, status=Status.IN_STORAGE, bin=t["bin"], level=level, slot=t["slot"],
                    pose=tuple(self.bin_tcp(t["bin"], H * level + H / 2)[:3]) + (0.0,),
                    pose_source="storage")  # fmt: skip

    async def probe_bin(self, bin_: int) -> int:
        """How many bricks the bin holds: lower the plate until the contact switch closes (no
        sensor looks into the bins; the stack's height is where the plate meets it)."""
        await self.rpc(api.MOVE_COMPARTMENT, api.MoveCompartment(compartment=bin_ // BINS_PER_COMPARTMENT,
                                                                 bin=bin_ % BINS_PER_COMPARTMENT))  # fmt: skip
        await self.transfer(self.bin_tcp(bin_, CLEAR))
        r = await self.move(self.bin_tcp(bin_, 0.05), speed=0.05, until_contact=True)
        floor = self.cfg.storage_bins[bin_ // BINS_PER_COMPARTMENT][2]
        n = round((r.tcp_pose[2] - floor) / H) if r.contact else 0
        await self.move(self.bin_tcp(bin_, CLEAR))
        return n

    # ---- planning and locomotion ---------------------------------------------------------
    async def act_plan(self) -> str:
        segment = self.cfg.segments[self.ctx["seg"]]
        reply = await self.rpc(api.PLAN, api.PlanRequest(blueprint="\n".join(self.cfg.blueprint),
                                                         source="mission.blueprint"))  # fmt: skip
        self.ctx.update(plan=segment_plan(reply, segment, self.cfg.stand_distance), stand=0,
                        mode="collect", target=None, looks=0)  # fmt: skip
        return "planned"

    async def act_drive_to_pile(self) -> str:
        await self.drive(self.cfg.pile_stand)
        return "arrived"

    async def act_drive_to_stand(self) -> str:
        self.ctx["mode"] = "build"
        stand = self.ctx["plan"]["stands"][self.ctx["stand"]]
        m = self.marker_pose()
        await self.drive(frames.compose2([m[0], m[1], m[3]], stand["rel"]))
        return "arrived"

    async def act_drive_to_start(self) -> str:
        self.ctx["mode"] = "finish"
        await self.drive(self.cfg.start)
        return "arrived"

    # ---- perception ----------------------------------------------------------------------
    async def act_scan_pile(self) -> str:
        """Sweep the wrist scanner over the pile (paper: the arm moves the LiDAR for a dense
        scan): stop at each scan pose and let the perception take a few revolutions there;
        the detection and alignment then use every cloud since the sweep began."""
        since = self.link.now()
        for tcp in self.cfg.scan_poses:
            await self.transfer(tcp)
            c = await self.rpc(api.CAPTURE, api.Capture(revolutions=self.cfg.scan_revolutions))
            if not c.found:
                self.log.warning(f"ugv: scan stop {tcp[:3]}: {c.reason}")
        self.ctx["since"] = since
        return "scanned"

    async def act_detect_pile(self) -> str:
        p = self.ctx["pile"]
        guess = [p[0], p[1], p[3]] if p else list(self.cfg.pile)
        res = await self.rpc(api.DETECT_PILE, api.DetectPile(guess=guess, since=self.ctx.get("since", 0.0)))  # fmt: skip
        if not res.found:
            return self.give_up_or("nothing")
        self.ctx["pile"] = list(res.pose)
        return "detected"

    async def act_align_pile(self) -> str:
        by_key = {b.key: b for b in self.bricks.values()}
        v = self.ctx["verify"]
        ask = [n for n in self.layout if n["id"] not in by_key or by_key[n["id"]].status == Status.IN_PILE
               or (v is not None and v["where"] == "pile" and by_key[n["id"]].id == v["brick"])]  # fmt: skip
        res = await self.rpc(api.ALIGN, api.Align(target="pile", pose=self.ctx["pile"], since=self.ctx.get("since", 0.0),
            bricks=[api.BrickGuessMsg(id=n["id"], type=n["type"], pose=n["rel"]) for n in ask]))  # fmt: skip
        if not res.found:
            return self.give_up_or("nothing")
        self.ctx["pile"] = list(res.pose)
        seen = []
        for d in res.bricks:
            if d.confidence < self.cfg.present:
                continue
            seen.append(d.id)
            b = by_key.get(d.id)
            if b is None:
                self.new_brick(key=d.id, type=d.type, colour=COLOUR.get(d.type, ""), status=Status.IN_PILE,
                               pose=tuple(d.world), pose_source="pile_alignment", confidence=d.confidence)  # fmt: skip
            elif b.status == Status.IN_PILE:
                self.update(b.id, pose=tuple(d.world), confidence=d.confidence, pose_source="pile_alignment")  # fmt: skip
        self.ctx["seen"] = seen
        if v is not None and v["where"] == "pile":  # a brick a restart left unaccounted for
            b = self.bricks[v["brick"]]
            self.update(b.id, status=Status.IN_PILE if b.key in seen else Status.DROPPED)
            self.ctx["verify"] = None
        return "aligned"

    async def act_detect_marker(self) -> str:
        m = await self.rpc(api.DETECT_MARKER, api.DetectMarker())
        if not m.found:
            return self.give_up_or("no_marker")
        self.ctx.update(marker=list(m.pose), line_dir=list(m.line_dir), looks=0)
        return "marker"

    async def look_at_wall(self, slots: list[str]) -> set[str] | None:
        """Align the wall model (the marker and the bricks of `slots`); the slots seen holding
        their brick, or None if the wall was not found. Corrects the marker pose."""
        guesses = [api.BrickGuessMsg(id=s, type=self.slots()[s]["type"], pose=self.slots()[s]["rel"])
                   for s in slots]  # fmt: skip
        res = await self.rpc(api.ALIGN, api.Align(target="wall", pose=self.marker_pose(), bricks=guesses,
                                                  line_dir=self.ctx.get("line_dir") or []))  # fmt: skip
        if not res.found:
            return None
        self.ctx["marker"] = list(res.pose)
        return {b.id for b in res.bricks if b.confidence >= self.cfg.present}

    async def act_align_wall(self) -> str:
        stand = self.ctx["plan"]["stands"][self.ctx["stand"]]
        v = self.ctx["verify"]
        on_wall = [s for s in stand["slots"] if self.brick_at(s, Status.PLACED) is not None]
        slots = on_wall + (
            [v["slot"]] if v and v["where"] == "wall" and v["slot"] not in on_wall else []
        )
        seen = await self.look_at_wall(slots)
        if seen is None:
            return self.give_up_or("lost")
        if v is not None and v["where"] == "wall":
            b = self.bricks[v["brick"]]
            if v["slot"] in seen and self.brick_at(v["slot"], Status.PLACED) is None:
                self.update(b.id, status=Status.PLACED, slot=v["slot"], pose_source="wall_alignment",
                            pose=tuple(self.slot_pose(v["slot"])), bin=None, level=None)  # fmt: skip
            else:
                self.update(b.id, status=Status.DROPPED, bin=None, level=None)
            self.ctx["verify"] = None
        self.ctx["looks"] = 0
        return "aligned"

    # ---- collecting ----------------------------------------------------------------------
    async def act_select_brick(self) -> str:
        self.ctx["mode"] = "collect"
        if self.target_held():
            return "holding"
        self.ctx["target"] = None
        needed = self.needed()
        if not needed:
            self.ctx.update(mode="build", looks=0)
            return "collected"
        types = {self.slots()[s]["type"] for s in needed}
        seen = set(self.ctx["seen"])
        candidates = [b for b in self.bricks.values()
                      if b.status == Status.IN_PILE and b.key in seen and b.type in types
                      and b.attempts < self.cfg.max_attempts]  # fmt: skip
        if not candidates:
            return self.give_up_or("reperceive")
        # the next most confident brick; a brick that failed goes behind those that did not
        b = min(candidates, key=lambda b: (b.attempts, -b.confidence, b.id))
        # the storage plan's loading order: each bin is a stack, the brick built last goes first
        slot = next(s for s in needed if self.slots()[s]["type"] == b.type)
        self.ctx.update(target={"brick": b.id, "slot": slot, "bin": self.slots()[slot]["bin"]}, looks=0)  # fmt: skip
        return "target"

    async def act_approach(self) -> str:
        b = self.bricks[self.ctx["target"]["brick"]]
        p = self.ctx["pile"] or [*self.cfg.pile[:2], 0.0, self.cfg.pile[2]]
        # stand beside the brick on the pile's nearer long side, facing it
        rel = frames.relative_to(p, list(b.pose))
        side = 1.0 if rel[1] >= 0 else -1.0
        stand = frames.compose2([p[0], p[1], p[3]], [rel[0], rel[1] + side * self.cfg.pick_distance,
                                                      -side * math.pi / 2])  # fmt: skip
        here = frames.compose2(self.cfg.odom_origin, self.ctx["base"])
        if frames.dist2(here, stand) > 0.03 or abs(frames.wrap(here[2] - stand[2])) > 0.03:
            await self.drive(stand)
        await self.move_over(b.pose, ABOVE, transfer=True)
        return "above"

    async def act_descend(self) -> str:
        b = self.bricks[self.ctx["target"]["brick"]]
        r, _ = await self.move_over(b.pose, -0.03, speed=0.05, until_contact=True)
        return "contact" if r.contact else "no_contact"

    async def act_grip(self) -> str:
        await self.rpc(api.GRIP, api.Grip(require_contact=False))
        return "gripped"

    async def act_check_contact(self) -> str:
        if not await self.contact_closed():
            return "not_held"
        self.mark_target_held()
        return "held"

    async def act_lift(self) -> str:
        """Lift the held brick clear, straight up: over the pile after a grip, or from wherever
        a protective stop or a restart left the plate (a far move with a brick would be a
        guess at what is in the way; the storage transfer starts from up there)."""
        b = self.bricks[self.ctx["target"]["brick"]]
        above = frames.tcp_pose(self.arm(), list(b.pose), H / 2 + ABOVE)
        tcp = await self.arm_tcp()
        if frames.dist2(tcp, above) <= LIFT_XY:
            await self.move(above)
        else:
            await self.move([*tcp[:2], max(tcp[2] + LIFT_XY, above[2]), *tcp[3:]])
        return "lifted"

    async def act_move_compartment(self) -> str:
        bin_ = self.ctx["target"]["bin"]
        await self.rpc(api.MOVE_COMPARTMENT, api.MoveCompartment(compartment=bin_ // BINS_PER_COMPARTMENT,
                                                                 bin=bin_ % BINS_PER_COMPARTMENT))  # fmt: skip
        await self.transfer(self.bin_tcp(bin_, CLEAR))
        return "moved"

    async def act_store(self) -> str:
        bin_ = self.ctx["target"]["bin"]
        # the held brick's top just over the stack (it drops the gap when released): the
        # switch stays closed while a brick is held, so it cannot say where the stack begins,
        # and the arm protective-stops when what it holds meets the stack on the way down
        await self.move(self.bin_tcp(bin_, H * (len(self.in_bin(bin_)) + 1) + DROP), speed=0.1)
        return "over_bin"

    async def act_release_in_bin(self) -> str:
        t = self.ctx["target"]
        await self.rpc(api.RELEASE, api.Release())
        self.mark_stored(t["brick"], t, len(self.in_bin(t["bin"])))
        self.ctx["target"] = None
        await self.move(self.bin_tcp(t["bin"], CLEAR))
        return "stored"

    async def act_retry_pick(self) -> str:
        b = self.bricks[self.ctx["target"]["brick"]]
        await self.rpc(api.RELEASE, api.Release())
        await self.move_over(b.pose, ABOVE)
        b = self.update(b.id, attempts=b.attempts + 1, status=Status.IN_PILE)
        self.count("failed_picks")
        self.ctx["target"] = None
        if b.attempts >= self.cfg.max_attempts:
            self.ctx["skip"] = b.id
            return "give_up"
        return "retry"

    async def act_skip_brick(self) -> str:
        self.update(self.ctx.pop("skip"), status=Status.UNUSABLE)
        return "skipped"

    # ---- building ------------------------------------------------------------------------
    async def act_select_slot(self) -> str:
        self.ctx["mode"] = "build"
        if self.target_held():
            return "holding"
        self.ctx["target"] = None
        stands = self.ctx["plan"]["stands"]
        for slot in stands[self.ctx["stand"]]["slots"]:
            if self.brick_at(slot, Status.PLACED) is not None:
                continue
            b = self.brick_at(slot, Status.IN_STORAGE)
            if b is None:  # its brick was dropped: collect another, then go on from here
                self.ctx["mode"] = "collect"
                return "missing"
            self.ctx["target"] = {"brick": b.id, "slot": slot, "bin": b.bin}
            return "slot"
        if self.ctx["stand"] + 1 < len(stands):
            self.ctx["stand"] += 1
            return "next_stand"
        if self.ctx["seg"] + 1 < len(self.cfg.segments):
            self.ctx.update(seg=self.ctx["seg"] + 1, mode="plan", plan=None, stand=0)
            return "segment_done"
        self.ctx["mode"] = "finish"
        return "finished"

    async def act_move_compartment_take(self) -> str:
        return await self.act_move_compartment()

    async def act_take_from_bin(self) -> str:
        b = self.bricks[self.ctx["target"]["brick"]]
        r = await self.move(self.bin_tcp(b.bin, H * (b.level + 1) - 0.03), speed=0.05, until_contact=True)  # fmt: skip
        return "contact" if r.contact else "no_contact"

    async def act_grip_stored(self) -> str:
        return await self.act_grip()

    async def act_check_stored(self) -> str:
        if not await self.contact_closed():
            await self.rpc(api.RELEASE, api.Release())
            return "not_held"
        self.update(self.ctx["target"]["brick"], status=Status.HELD, pose_source="gripper", bin=None, level=None)  # fmt: skip
        await self.move(self.bin_tcp(self.ctx["target"]["bin"], CLEAR))
        return "held"

    async def act_place(self) -> str:
        slot = self.ctx["target"]["slot"]
        await self.move_over(self.slot_pose(slot), ABOVE, transfer=True)
        r, tcp = await self.move_over(self.slot_pose(slot), 0.0, speed=0.1)
        return "at_slot" if reached(r, tcp) else "blocked"

    async def act_reperceive_wall(self) -> str:
        self.count("failed_places")
        slot = self.ctx["target"]["slot"]
        await self.move_over(self.slot_pose(slot), ABOVE)
        stand = self.ctx["plan"]["stands"][self.ctx["stand"]]
        await self.look_at_wall([s for s in stand["slots"] if self.brick_at(s, Status.PLACED)])
        return "realigned"

    async def act_release(self) -> str:
        await self.rpc(api.RELEASE, api.Release())
        return "released"

    async def act_verify_place(self) -> str:
        t = self.ctx["target"]
        await self.move_over(self.slot_pose(t["slot"]), ABOVE)
        seen = await self.look_at_wall([t["slot"]])
        if seen is None:
            return self.give_up_or("look_again")
        if t["slot"] not in seen:
            return "missing"
        self.update(t["brick"], status=Status.PLACED, slot=t["slot"], pose=tuple(self.slot_pose(t["slot"])),
                    pose_source="wall_plan")  # fmt: skip
        self.ctx["target"] = None
        self.count("placed")
        return "verified"

    async def act_dropped(self) -> str:
        self.update(self.ctx["target"]["brick"], status=Status.DROPPED, bin=None, level=None)
        self.count("dropped")
        self.ctx["target"] = None
        return "build" if self.ctx["mode"] == "build" else "collect"

    # ---- faults and recovery -------------------------------------------------------------
    async def act_protective_stop(self) -> str:
        await self.rpc(api.BASE_STOP, api.BaseEmpty())
        await self.rpc(api.ARM_RECOVER, api.Recover())
        return "cleared"

    async def act_check_gripper(self) -> str:
        st = await self.rpc(api.BASE_STATE, api.BaseEmpty())  # a reset may have moved the robot
        self.ctx["base"] = list(st.pose[:3])
        self.ctx["contact"] = await self.contact_closed()
        return "checked"

    async def act_locate(self) -> str:
        """Account for the one brick that may have moved since the last commit, then resume."""
        t, mode = self.ctx["target"], self.ctx["mode"]
        if t is not None:
            b = self.bricks[t["brick"]]
            if self.ctx["contact"]:
                self.update(b.id, status=Status.HELD, pose_source="gripper", bin=None, level=None)
            elif mode == "collect":
                level = len(self.in_bin(t["bin"]))
                if await self.probe_bin(t["bin"]) > level:  # the release went through
                    self.mark_stored(b.id, t, level)
                else:  # in the pile or gone: the next pile perception tells
                    self.ctx["verify"] = {"brick": b.id, "where": "pile"}
                self.ctx["target"] = None
            elif b.status == Status.IN_STORAGE:
                if await self.probe_bin(b.bin) < len(self.in_bin(b.bin)):
                    self.update(b.id, status=Status.DROPPED, bin=None, level=None)
                self.ctx["target"] = None
            else:  # held when last committed: on the wall or gone; the next wall view tells
                self.ctx["verify"] = {"brick": b.id, "where": "wall", "slot": t["slot"]}
                self.ctx["target"] = None
        if mode == "plan":
            return "resume_plan"
        if mode == "finish":
            return "resume_finish"
        if mode == "collect":
            return "resume_held" if self.target_held() else "resume_collect"
        return "resume_build"
