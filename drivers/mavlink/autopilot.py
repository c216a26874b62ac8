"""The autopilot peer: MAVSDK as an autopilot component flying the point-mass multicopter.

TelemetryServer publishes state, ActionServer answers arm/disarm and takeoff, and what it
can't answer (land, hold and every DO_SET_MODE, the gripper) is answered here through
MavlinkDirectServer with our own COMMAND_ACK. Offboard setpoints arrive as
SET_POSITION_TARGET_LOCAL_NED; fence items (mission_type 1) are kept apart from missions.
Timers of the radio link (offboard loss, failsafe land) run on the wall clock; the vehicle
runs `time_scale` sim seconds per wall second.
"""

from __future__ import annotations

import asyncio
import json
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
from mavsdk.asyncio.plugins.action_server import ActionServerAsync, AllowableFlightModes
from mavsdk.asyncio.plugins.mavlink_direct_server import MavlinkDirectServerAsync, MavlinkMessage
from mavsdk.asyncio.plugins.mission_raw_server import MissionRawServerAsync
from mavsdk.asyncio.plugins.param_server import ParamServerAsync
from mavsdk.plugins.action_server import FlightMode

from .fence import FenceStore
from .gripper import Gripper, Patch
from .peer_control import apply_control, peer_stats
from .rawlink import RawUdpLink
from .telemetry_out import TelemetryOut
from .vehicle import Battery, Limits, Multicopter, WindModel

CMD_LAND, CMD_TAKEOFF, CMD_DO_SET_MODE, CMD_DO_GRIPPER = 21, 22, 176, 211
ACCEPTED, TEMPORARILY_REJECTED, DENIED, UNSUPPORTED = 0, 1, 2, 3
# PX4 custom modes as MAVSDK's client sends them: (main, sub) -> our mode name
PX4_MODES = {(6, 0): "OFFBOARD", (4, 3): "HOLD", (4, 6): "LAND", (4, 2): "TAKEOFF"}
HEARTBEAT_MODE = {
    "READY": FlightMode.READY,
    "TAKEOFF": FlightMode.TAKEOFF,
    "HOLD": FlightMode.HOLD,
    "OFFBOARD": FlightMode.OFFBOARD,
    "LAND": FlightMode.LAND,
}
PARAMS = {  # name -> default; all floats
    "MIS_TAKEOFF_ALT": 2.5,
    "MPC_XY_VEL_MAX": 2.0,
    "MPC_Z_VEL_MAX_UP": 1.5,
    "MPC_Z_VEL_MAX_DN": 1.0,
    "MPC_ACC_HOR": 3.0,
    "MPC_LAND_SPEED": 0.7,
    "COM_OF_LOSS_T": 0.5,
    "BW_FS_LAND_T": 5.0,
    "GF_MAX_VER_DIST": 1.0e4,
    "BW_GF_MIN_ALT": -1.0e4,
}


@dataclass
class PeerOptions:
    url: str
    home: tuple[float, float, float] = (24.4190, 54.4350, 5.0)  # near the Abu Dhabi arena
    time_scale: float = 1.0  # sim seconds per wall second (link timers stay on the wall clock)
    wind_sigma: float = 0.0
    wind_seed: int = 0
    telemetry_hz: float = 50.0
    patches: list[Patch] = field(default_factory=list)


class AutopilotPeer:
    """One simulated autopilot on one MAVLink link. `emit` gets one dict per event."""

    def __init__(self, opts: PeerOptions, emit: Callable[[dict[str, Any]], None]) -> None:
        self.opts = opts
        self.emit = emit
        self.params = dict(PARAMS)
        self.uav = Multicopter(
            Limits(), wind=WindModel(seed=opts.wind_seed, sigma=opts.wind_sigma), battery=Battery()
        )
        self.gripper = Gripper(patches=list(opts.patches))
        self.fence = FenceStore(opts.home)
        self.mode = "READY"
        self.refused_modes: set[str] = set()
        self.counts = {
            "setpoints": 0,
            "setpoints_outside_fence": 0,
            "setpoints_unsupported": 0,
            "commands": 0,
            "mission_items": 0,
        }
        self.failsafe_since: float | None = None
        self.last_setpoint = -math.inf
        self._offboard_target: tuple[float, float, float, float] | None = None  # last in-fence one
        self.link_up = False  # no GCS heard yet
        self.sim_time = 0.0
        self._tasks: list[asyncio.Task[Any]] = []
        self._pending: set[asyncio.Future[Any]] = set()
        self._ready = asyncio.Event()
        self._stop = asyncio.Event()

    # ---- set-up -------------------------------------------------------------------------
    async def start(self) -> None:
        """Open the link and all server plugins; return once heartbeats are going out."""
        loop = asyncio.get_running_loop()
        # The socket first: a bad or busy URL fails here, before MAVSDK starts its threads.
        self.link = RawUdpLink(self.opts.url, lambda data: raw.pass_received_raw_bytes(data))
        self.mavsdk = Mavsdk(Configuration.create_with_component_type(ComponentType.AUTOPILOT))
        raw = self.mavsdk._mavsdk  # the raw-bytes calls exist only on the wrapped instance
        await self.mavsdk.add_any_connection("raw://")
        self.link.answer_commands_ourselves(CMD_DO_SET_MODE, CMD_LAND, CMD_DO_GRIPPER)
        self.link.on_heartbeat = lambda: loop.call_soon_threadsafe(self._ready.set)
        raw.subscribe_raw_bytes_to_be_sent(self.link.send)
        self.link.start(time.monotonic)
        sc = await self.mavsdk.server_component()
        self.direct = MavlinkDirectServerAsync(sc)
        self.action = ActionServerAsync(sc)
        self.missions = MissionRawServerAsync(sc)
        self.param_server = ParamServerAsync(sc)
        self.telemetry = TelemetryOut(sc, self.opts.home)
        for name, value in self.params.items():
            await self.param_server.provide_param_float(name, value)
        await self.action.set_armable(True, True)
        await self.action.set_disarmable(True, False)
        await self.action.set_allow_takeoff(True)
        # Every mode change is ours (see the module doc); ActionServer denies all of them.
        await self.action.set_allowable_flight_modes(AllowableFlightModes())
        await self.action.set_flight_mode_internal(HEARTBEAT_MODE[self.mode])
        for coro in (
            self._arming(),
            self._commands(CMD_DO_SET_MODE),
            self._commands(CMD_LAND),
            self._commands(CMD_TAKEOFF),
            self._commands(CMD_DO_GRIPPER),
            self._setpoints(),
            self._incoming_missions(),
            self._changed_params(),
        ):
            self._tasks.append(asyncio.create_task(coro))
        self._tasks.append(asyncio.create_task(self._sim_loop()))
        await asyncio.wait_for(self._ready.wait(), timeout=5.0)

    async def close(self) -> None:
        self._stop.set()
        for t in self._tasks:
            t.cancel()
        await asyncio.gather(*self._tasks, return_exceptions=True)
        self.link.close()
        self.mavsdk.destroy()

    def _later(self, coro: Any) -> None:
        """Run a MAVSDK call from sync code; keep a reference so the task is not collected."""
        task = asyncio.ensure_future(coro)
        self._pending.add(task)
        task.add_done_callback(self._pending.discard)

    def stop(self) -> None:
        self._stop.set()

    async def wait_closed(self) -> None:
        await self._stop.wait()

    # ---- mode logic ---------------------------------------------------------------------
    def set_mode(self, mode: str, reason: str = "command") -> None:
        if mode == self.mode:
            return
        self.mode = mode
        if reason != "link_lost":
            self.failsafe_since = None  # a commanded mode ends the failsafe countdown
        if mode in ("HOLD", "OFFBOARD"):
            self.uav.hold_here()
        elif mode == "LAND":
            self.uav.descend()
        self._later(self.action.set_flight_mode_internal(HEARTBEAT_MODE[mode]))
        self.emit({"event": "mode", "mode": mode, "reason": reason, "t": time.monotonic()})

    def _try_mode(self, mode: str) -> int:
        if mode in self.refused_modes:
            return DENIED
        if mode in ("OFFBOARD", "HOLD", "TAKEOFF") and not self.uav.armed:
            return DENIED
        if (
            mode == "OFFBOARD"
            and time.monotonic() - self.last_setpoint > self.params["COM_OF_LOSS_T"]
        ):
            return DENIED  # as PX4: offboard needs a live setpoint stream first
        if mode == "TAKEOFF":
            return self._takeoff(self.params["MIS_TAKEOFF_ALT"])
        self.set_mode(mode)
        if mode == "OFFBOARD" and self._offboard_target is not None:
            self.uav.set_target(*self._offboard_target)
        return ACCEPTED

    def _takeoff(self, altitude: float) -> int:
        if not self.uav.armed or "TAKEOFF" in self.refused_modes:
            return DENIED
        p = self.uav.p
        self.uav.set_target(float(p[0]), float(p[1]), -altitude, self.uav.yaw)
        self.set_mode("TAKEOFF")
        self.emit({"event": "takeoff", "altitude": altitude, "t": time.monotonic()})
        return ACCEPTED

    # ---- MAVLink handlers ---------------------------------------------------------------
    async def _ack(self, msg: MavlinkMessage, command: int, result: int) -> None:
        self.link.allow_ack(command, result)
        fields = {
            "command": command,
            "result": result,
            "progress": 0,
            "result_param2": 0,
            "target_system": msg.system_id,
            "target_component": msg.component_id,
        }
        await self.direct.send_message(
            MavlinkMessage("COMMAND_ACK", 1, 1, msg.system_id, msg.component_id, json.dumps(fields))
        )

    async def _commands(self, command: int) -> None:
        async for msg in self.direct.subscribe_command(command):
            self.counts["commands"] += 1
            f = json.loads(msg.fields_json)
            if command == CMD_TAKEOFF:  # ActionServer acks takeoff; we only fly it
                alt = f.get("param7")
                alt = alt if isinstance(alt, float) and math.isfinite(alt) and alt > 0 else None
                self._takeoff(alt or self.params["MIS_TAKEOFF_ALT"])
                continue
            if command == CMD_LAND:
                result = DENIED if "LAND" in self.refused_modes or not self.uav.armed else ACCEPTED
                if result == ACCEPTED:
                    self.set_mode("LAND")
            elif command == CMD_DO_SET_MODE:
                key = (int(f.get("param2") or 0), int(f.get("param3") or 0))
                mode = PX4_MODES.get(key)
                result = UNSUPPORTED if mode is None else self._try_mode(mode)
            else:  # DO_GRIPPER: param2 0 = release, 1 = grab
                self.gripper.magnet = bool(f.get("param2"))
                self.emit({"event": "magnet", "on": self.gripper.magnet, "t": time.monotonic()})
                result = ACCEPTED
            await self._ack(msg, command, result)

    async def _arming(self) -> None:
        async for _result, arm in self.action.subscribe_arm_disarm():
            self.uav.armed = bool(arm.arm)
            if arm.arm:
                self.uav.hold_here()
            self.emit({"event": "armed", "armed": self.uav.armed, "t": time.monotonic()})

    async def _setpoints(self) -> None:
        async for msg in self.direct.subscribe_message("SET_POSITION_TARGET_LOCAL_NED"):
            self.last_setpoint = time.monotonic()
            self.counts["setpoints"] += 1
            f = json.loads(msg.fields_json)
            if int(f.get("type_mask", 0)) & 0b111 or int(f.get("coordinate_frame", 1)) != 1:
                self.counts["setpoints_unsupported"] += 1
                continue
            n, e, d, yaw = (float(f.get(k) or 0.0) for k in ("x", "y", "z", "yaw"))
            if not self.fence.allows(n, e, -d, self.params):
                self.counts["setpoints_outside_fence"] += 1
                self.emit({"event": "setpoint_outside_fence", "setpoint": [n, e, d]})
                continue  # second line of defence: keep flying to the last good one
            self._offboard_target = (n, e, d, yaw)
            if self.mode == "OFFBOARD":
                self.uav.set_target(n, e, d, yaw)

    async def _incoming_missions(self) -> None:
        async for _result, plan in self.missions.subscribe_incoming_mission():
            items = list(plan.mission_items)
            kind = self.fence.route(items)
            if kind == "mission":
                self.counts["mission_items"] = len(self.fence.mission)
            self.emit({"event": kind, "items": len(items), "t": time.monotonic()})

    async def _changed_params(self) -> None:
        async for p in self.param_server.subscribe_changed_param_float():
            self.params[p.name] = p.value
            self._apply_params()

    def _apply_params(self) -> None:
        lim, p = self.uav.limits, self.params
        lim.vel_xy, lim.vel_up, lim.vel_down = (
            p["MPC_XY_VEL_MAX"],
            p["MPC_Z_VEL_MAX_UP"],
            p["MPC_Z_VEL_MAX_DN"],
        )
        lim.acc, lim.land_speed = p["MPC_ACC_HOR"], p["MPC_LAND_SPEED"]

    # ---- the simulation loop ------------------------------------------------------------
    async def _sim_loop(self) -> None:
        period = 1.0 / self.opts.telemetry_hz
        last = time.monotonic()
        tick = 0
        while True:
            await asyncio.sleep(period - (time.monotonic() - last) % period)
            now = time.monotonic()
            dt, last = (now - last) * self.opts.time_scale, now
            steps = max(1, math.ceil(dt / 0.005))
            for _ in range(steps):
                self._physics(dt / steps)
            self.sim_time += dt
            self._watch_link(now)
            tick += 1
            self.telemetry.publish(self, slow=tick % 10 == 0)

    def _physics(self, dt: float) -> None:
        uav, g = self.uav, self.gripper
        n, e = float(uav.p[0]), float(uav.p[1])
        uav.floor = g.floor(n, e)
        uav.payload_kg = g.payload_kg
        uav.step(dt)
        event = g.update(float(uav.p[0]), float(uav.p[1]), uav.altitude)
        if event:
            held = g.held or g.patches[-1]
            self.emit({"event": event, "brick_id": held.brick_id, "t": time.monotonic()})
        if self.mode == "TAKEOFF" and abs(uav.target[2] - uav.p[2]) < 0.1:
            self.set_mode("HOLD", reason="takeoff_done")
        if self.mode == "LAND" and uav.armed and uav.on_ground:
            uav.armed = False
            self._later(self.action.set_armed_state(False))
            self.emit({"event": "landed", "t": time.monotonic()})

    def _watch_link(self, now: float) -> None:
        """GCS loss: offboard setpoints stop (COM_OF_LOSS_T) -> hold; if nothing at all is heard
        from the GCS for BW_FS_LAND_T more, land. Anything heard stops the countdown (hold)."""
        heard = max(self.link.last_rx, self.last_setpoint)
        if self.mode == "OFFBOARD" and now - self.last_setpoint > self.params["COM_OF_LOSS_T"]:
            self.failsafe_since = now
            self.set_mode("HOLD", reason="link_lost")
            self.emit({"event": "failsafe", "action": "hold", "t": now})
        if self.failsafe_since is not None:
            if heard > self.failsafe_since:
                self.failsafe_since = None  # the GCS is back: keep holding, it decides
                self.emit({"event": "failsafe", "action": "hold_until_told", "t": now})
            elif self.mode == "HOLD" and now - self.failsafe_since > self.params["BW_FS_LAND_T"]:
                self.failsafe_since = None
                self.set_mode("LAND", reason="link_lost")
                self.emit({"event": "failsafe", "action": "land", "t": now})
        up = now - heard <= 1.5  # GCS heartbeats come at 1 Hz
        if up != self.link_up:
            self.link_up = up
            self.emit({"event": "gcs_link", "up": up, "t": now})

    # ---- fault injection and inspection (peer_control.py) ---------------------------------
    def control(self, cmd: dict[str, Any]) -> dict[str, Any]:
        """Apply one control command (from stdin); return the reply event."""
        return apply_control(self, cmd)

    def stats(self) -> dict[str, Any]:
        return peer_stats(self)
