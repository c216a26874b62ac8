"""The UGV mission machine (Bob): collect, store, build; orange segment first, then colour.

Strategy as in Lenz et al. 2020, "High-level Control": pick up all 10 orange bricks, build the
orange segment from its two stands, then collect all 35 colour bricks and build the colour
segment in the build order the planner gives. Storage is a stack per bin, so bricks go into
a bin in the reverse of the order they are built in.
"""

from __future__ import annotations

from typing import Any, ClassVar

import msgspec

from fsm import interfaces as api
from fsm.bricks import COLOUR, Status, pile_key
from fsm.machine import MissionMachine, Row
from runtime import RemoteError

# ---- the table ---------------------------------------------------------------------------
GROUPS: dict[str, list[str]] = {
    "": ["idle", "done", "failed"],
    "planning": ["plan"],
    "locomotion": ["drive_to_pile", "drive_to_stand", "drive_to_start"],
    "perception": ["detect_pile", "align_pile", "detect_marker", "align_wall"],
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
    # collect: perceive the pile once, then pick bricks from where the base stands
    ("arrived", L + "drive_to_pile", S + "detect_pile"),
    ("detected", S + "detect_pile", S + "align_pile"),
    ("nothing", S + "detect_pile", S + "detect_pile"),
    ("aligned", S + "align_pile", M + "select_brick"),
    ("target", M + "select_brick", M + "approach"),
    ("holding", M + "select_brick", M + "lift"),
    ("reperceive", M + "select_brick", S + "detect_pile"),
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
    pile: list[float] = msgspec.field(default_factory=lambda: [10.0, 5.0, 0.0])  # x, y, yaw
    pile_stand: list[float] = msgspec.field(default_factory=lambda: [10.0, 3.5, 1.5708])
    start: list[float] = msgspec.field(default_factory=lambda: [0.0, 0.0, 0.0])
    marker: list[float] = msgspec.field(default_factory=lambda: [20.0, 10.0, 0.0])
    blueprint: list[str] = msgspec.field(default_factory=lambda: ["R R G B R G R"] * 5)
    segments: list[str] = msgspec.field(default_factory=lambda: ["orange", "colour"])
    max_attempts: int = 3  # picks of one brick before it is skipped as unusable
    max_looks: int = 4  # perceptions in a row that find nothing before giving up


def _up(pose: list[float] | tuple[float, ...], dz: float) -> list[float]:
    return [pose[0], pose[1], pose[2] + dz, pose[3]]


def bin_pose(bin_: int, level: int) -> list[float]:
    """A bin's stack top in the storage frame: 20.5 cm bins, 20 cm bricks."""
    return [bin_ * 0.205, 0.0, 0.2 * level + 0.2, 0.0]


class UgvMachine(MissionMachine):
    robot: ClassVar[str] = "ugv"
    GROUPS = GROUPS
    TRANSITIONS = TRANSITIONS

    def __init__(
        self, store: Any, link: Any, config: UgvMissionConfig | None = None, **kw: Any
    ) -> None:
        self.cfg = config or UgvMissionConfig()
        super().__init__(store, link, **kw)

    def initial_ctx(self) -> dict[str, Any]:
        return {"seg": 0, "mode": "plan", "plan": None, "stand": 0, "target": None,
                "verify": None, "seen": [], "looks": 0, "marker": None, "counters": {}}  # fmt: skip

    def fault_event(self, state: str, exc: RemoteError) -> str | None:
        if exc.kind == "ProtectiveStop":
            self.count("protective_stops")
            return "protective_stop"
        return None

    # ---- helpers -------------------------------------------------------------------------
    async def rpc(self, key: str, req: msgspec.Struct, resp: type) -> Any:
        return await self.link.call(key, req, resp)

    def slots(self) -> dict[str, dict[str, Any]]:
        return {s["slot"]: s for s in self.ctx["plan"]["slots"]}

    def build_order(self) -> list[str]:
        return [s for stand in self.ctx["plan"]["stands"] for s in stand["slots"]]

    def brick_at(self, slot: str, *statuses: str) -> Any:
        for b in self.bricks.values():
            if b.slot == slot and b.status in statuses:
                return b
        return None

    def in_bin(self, bin_: int) -> list[Any]:
        return [b for b in self.bricks.values() if b.status == Status.IN_STORAGE and b.bin == bin_]

    def needed(self) -> list[str]:
        """Slots of this segment with no brick stored, held or placed for them, in build order."""
        taken = {b.slot for b in self.bricks.values()
                 if b.status in (Status.IN_STORAGE, Status.HELD, Status.PLACED)}  # fmt: skip
        return [s for s in self.build_order() if s not in taken]

    def target_held(self) -> bool:
        t = self.ctx["target"]
        return t is not None and self.bricks[t["brick"]].status == Status.HELD

    def give_up_or(self, event: str) -> str:
        self.ctx["looks"] += 1
        return "abort" if self.ctx["looks"] > self.cfg.max_looks else event

    # ---- planning and locomotion ---------------------------------------------------------
    async def act_plan(self) -> str:
        segment = self.cfg.segments[self.ctx["seg"]]
        plan = await self.rpc(api.PLAN, api.PlanRequest(segment=segment, blueprint=self.cfg.blueprint,
                                                        wall=self.cfg.marker), api.BuildPlan)  # fmt: skip
        self.ctx.update(
            plan=msgspec.to_builtins(plan), stand=0, mode="collect", target=None, looks=0
        )
        return "planned"

    async def act_drive_to_pile(self) -> str:
        await self.rpc(api.DRIVE_TO, api.DriveTo(pose=self.cfg.pile_stand), api.BaseState)
        return "arrived"

    async def act_drive_to_stand(self) -> str:
        self.ctx["mode"] = "build"
        stand = self.ctx["plan"]["stands"][self.ctx["stand"]]
        await self.rpc(api.DRIVE_TO, api.DriveTo(pose=stand["pose"]), api.BaseState)
        return "arrived"

    async def act_drive_to_start(self) -> str:
        self.ctx["mode"] = "finish"
        await self.rpc(api.DRIVE_TO, api.DriveTo(pose=self.cfg.start), api.BaseState)
        return "arrived"

    # ---- perception ----------------------------------------------------------------------
    async def act_detect_pile(self) -> str:
        known = [
            list(b.pose) for b in self.bricks.values() if b.status == Status.IN_PILE and b.pose
        ]
        seen = await self.rpc(
            api.DETECT_PILE, api.DetectPile(pile=self.cfg.pile, known=known), api.PileBricks
        )
        self.ctx["rough"] = msgspec.to_builtins(seen.bricks)
        return "detected" if seen.bricks else self.give_up_or("nothing")

    async def act_align_pile(self) -> str:
        rough = [api.BrickPose(**b) for b in self.ctx.pop("rough", [])]
        fine = await self.rpc(api.ALIGN_PILE, api.AlignPile(bricks=rough), api.PileBricks)
        by_key = {b.key: b for b in self.bricks.values()}
        seen = []
        for d in fine.bricks:
            key = pile_key(d.pose)
            seen.append(key)
            b = by_key.get(key)
            if b is None:
                self.new_brick(key=key, type=d.type, colour=COLOUR.get(d.type, ""), status=Status.IN_PILE,
                               pose=tuple(d.pose), pose_source="pile_alignment", confidence=d.confidence)  # fmt: skip
            elif b.status == Status.IN_PILE:
                self.update(
                    b.id, pose=tuple(d.pose), confidence=d.confidence, pose_source="pile_alignment"
                )
        self.ctx["seen"] = seen
        v = self.ctx["verify"]
        if v is not None and v["where"] == "pile":  # a brick a restart left unaccounted for
            self.update(
                v["brick"],
                status=Status.IN_PILE if self.bricks[v["brick"]].key in seen else Status.DROPPED,
            )
            self.ctx["verify"] = None
        return "aligned"

    async def act_detect_marker(self) -> str:
        m = await self.rpc(
            api.DETECT_MARKER, api.DetectMarker(guess=self.cfg.marker), api.MarkerPose
        )
        if not m.found:
            return self.give_up_or("no_marker")
        self.ctx.update(marker=m.pose, looks=0)
        return "marker"

    async def _look_at_wall(self, slots: list[str]) -> api.WallView:
        return await self.rpc(
            api.ALIGN_WALL, api.AlignWall(marker=self.ctx["marker"], slots=slots), api.WallView
        )

    async def act_align_wall(self) -> str:
        stand = self.ctx["plan"]["stands"][self.ctx["stand"]]
        v = self.ctx["verify"]
        slots = list(stand["slots"]) + ([v["slot"]] if v and v["where"] == "wall" else [])
        view = await self._look_at_wall(slots)
        if not view.found:
            return self.give_up_or("lost")
        if v is not None and v["where"] == "wall":
            b = self.bricks[v["brick"]]
            if (
                view.occupied.get(v["slot"]) == b.type
                and self.brick_at(v["slot"], Status.PLACED) is None
            ):
                self.update(
                    b.id,
                    status=Status.PLACED,
                    slot=v["slot"],
                    pose_source="wall_alignment",
                    bin=None,
                    level=None,
                )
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
        # the slot built LAST goes in first: each bin is a stack
        slot = [s for s in needed if self.slots()[s]["type"] == b.type][-1]
        bin_ = self.slots()[slot]["bin"]
        self.ctx.update(target={"brick": b.id, "slot": slot, "bin": bin_}, looks=0)
        return "target"

    async def act_approach(self) -> str:
        b = self.bricks[self.ctx["target"]["brick"]]
        await self.rpc(api.MOVE_L, api.MoveL(pose=_up(b.pose, 0.4)), api.ArmResult)
        return "above"

    async def act_descend(self) -> str:
        b = self.bricks[self.ctx["target"]["brick"]]
        r = await self.rpc(
            api.MOVE_L,
            api.MoveL(pose=_up(b.pose, 0.1), speed=0.05, until_contact=True),
            api.ArmResult,
        )
        return "contact" if r.contact else "no_contact"

    async def act_grip(self) -> str:
        await self.rpc(api.GRIP, api.Grip(on=True), api.GripperState)
        return "gripped"

    async def act_check_contact(self) -> str:
        g = await self.rpc(api.GRIPPER_STATE, api.Empty(), api.GripperState)
        if not g.contact:
            return "not_held"
        self.mark_target_held()
        return "held"

    async def act_lift(self) -> str:
        b = self.bricks[self.ctx["target"]["brick"]]
        await self.rpc(
            api.MOVE_L, api.MoveL(pose=[b.pose[0], b.pose[1], 1.0, b.pose[3]]), api.ArmResult
        )
        return "lifted"

    async def act_move_compartment(self) -> str:
        bin_ = self.ctx["target"]["bin"]
        await self.rpc(
            api.MOVE_COMPARTMENT,
            api.MoveCompartment(compartment=bin_ // 5, bin=bin_ % 5),
            api.StorageState,
        )
        return "moved"

    async def act_store(self) -> str:
        bin_ = self.ctx["target"]["bin"]
        pose = bin_pose(bin_, len(self.in_bin(bin_)))
        await self.rpc(api.MOVE_L, api.MoveL(pose=pose, frame="storage"), api.ArmResult)
        return "over_bin"

    async def act_release_in_bin(self) -> str:
        t = self.ctx["target"]
        level = len(self.in_bin(t["bin"]))
        await self.rpc(api.GRIP, api.Grip(on=False), api.GripperState)
        self.update(t["brick"], status=Status.IN_STORAGE, bin=t["bin"], level=level, slot=t["slot"],
                    pose=tuple(bin_pose(t["bin"], level)), pose_source="storage")  # fmt: skip
        self.ctx["target"] = None
        return "stored"

    async def act_retry_pick(self) -> str:
        b = self.bricks[self.ctx["target"]["brick"]]
        await self.rpc(api.GRIP, api.Grip(on=False), api.GripperState)
        await self.rpc(api.MOVE_L, api.MoveL(pose=_up(b.pose, 0.4)), api.ArmResult)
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
        pose = bin_pose(b.bin, b.level)
        r = await self.rpc(
            api.MOVE_L, api.MoveL(pose=pose, frame="storage", until_contact=True), api.ArmResult
        )
        return "contact" if r.contact else "no_contact"

    async def act_grip_stored(self) -> str:
        return await self.act_grip()

    async def act_check_stored(self) -> str:
        g = await self.rpc(api.GRIPPER_STATE, api.Empty(), api.GripperState)
        if not g.contact:
            await self.rpc(api.GRIP, api.Grip(on=False), api.GripperState)
            return "not_held"
        self.update(
            self.ctx["target"]["brick"],
            status=Status.HELD,
            pose_source="gripper",
            bin=None,
            level=None,
        )
        return "held"

    async def act_place(self) -> str:
        slot = self.slots()[self.ctx["target"]["slot"]]
        r = await self.rpc(api.MOVE_L, api.MoveL(pose=slot["pose"], speed=0.1), api.ArmResult)
        return "at_slot" if r.reached else "blocked"

    async def act_reperceive_wall(self) -> str:
        self.count("failed_places")
        slot = self.slots()[self.ctx["target"]["slot"]]
        await self.rpc(api.MOVE_L, api.MoveL(pose=_up(slot["pose"], 0.4)), api.ArmResult)
        m = await self.rpc(
            api.DETECT_MARKER, api.DetectMarker(guess=self.cfg.marker), api.MarkerPose
        )
        if m.found:
            self.ctx["marker"] = m.pose
        return "realigned"

    async def act_release(self) -> str:
        await self.rpc(api.GRIP, api.Grip(on=False), api.GripperState)
        return "released"

    async def act_verify_place(self) -> str:
        t = self.ctx["target"]
        view = await self._look_at_wall([t["slot"]])
        if not view.found:
            return self.give_up_or("look_again")
        b = self.bricks[t["brick"]]
        if view.occupied.get(t["slot"]) != b.type:
            return "missing"
        self.update(b.id, status=Status.PLACED, slot=t["slot"], pose=tuple(self.slots()[t["slot"]]["pose"]),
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
        await self.rpc(api.BASE_STOP, api.Empty(), api.BaseState)
        await self.rpc(api.ARM_UNLOCK, api.Empty(), api.ArmResult)
        return "cleared"

    async def act_check_gripper(self) -> str:
        g = await self.rpc(api.GRIPPER_STATE, api.Empty(), api.GripperState)
        self.ctx["contact"] = g.contact
        return "checked"

    async def act_locate(self) -> str:
        """Account for the one brick that may have moved since the last commit, then resume."""
        t, mode = self.ctx["target"], self.ctx["mode"]
        if t is not None:
            b = self.bricks[t["brick"]]
            if self.ctx["contact"]:
                self.update(b.id, status=Status.HELD, pose_source="gripper", bin=None, level=None)
            elif mode == "collect":
                view = await self.rpc(api.INSPECT_BIN, api.InspectBin(bin=t["bin"]), api.BinView)
                level = len(self.in_bin(t["bin"]))
                if view.count > level:  # the release went through before the kill
                    self.update(b.id, status=Status.IN_STORAGE, bin=t["bin"], level=level, slot=t["slot"],
                                pose=tuple(bin_pose(t["bin"], level)), pose_source="storage")  # fmt: skip
                else:  # in the pile or gone: the next pile perception tells
                    self.ctx["verify"] = {"brick": b.id, "where": "pile"}
                self.ctx["target"] = None
            elif b.status == Status.IN_STORAGE:
                view = await self.rpc(api.INSPECT_BIN, api.InspectBin(bin=b.bin), api.BinView)
                if view.count < len(self.in_bin(b.bin)):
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
