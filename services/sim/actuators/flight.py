"""The UAV's flight in the simulated world: the real `FlightService` (geofence, safety layer,
cone of descent, setpoint stream, keys and errors) over `SimAutopilot`, a stand-in for the
MAVLink driver that flies the autopilot peer's point-mass multicopter (`drivers.mavlink.
vehicle`: speed and acceleration limits, battery drain) on the node's clock.

Frames: the world is x east, y north, z up; the autopilot's local frame is north, east,
down around home, which is where the world has the UAV when the service starts (as a real
autopilot takes home at power-on). The vehicle's reference point is the gripper plate with
its rods extended; the body the world is told about is `gripper_offset` above it (the
world's `uav_gripper_offset`).

The gripper is the paper's passive-compliance one, as the autopilot peer's
(`drivers.mavlink.gripper`): the plate rides on telescopic rods, so on a brick's top face
(or, holding a brick, on what that brick comes down on) the vehicle may go on down by
`gripper_travel` while the plate is pushed up. The world is told how far (`plate_lift`), so
its magnet sits on the face it is pressed onto; an energised magnet takes the brick there.
The grasp switch closes once the plate is pushed up by `gripper_press`, and stays closed
while the world says the gripper holds a brick.
"""

from __future__ import annotations

import contextlib
import math
from collections.abc import Callable

import numpy as np

from drivers.mavlink.driver import FlightCommandError, FlightState
from drivers.mavlink.gripper import Gripper
from drivers.mavlink.vehicle import Battery, Limits, Multicopter
from runtime import ConfigError, Node, RemoteError, RpcTimeout
from services.sim.geometry import pose, yaw_of
from services.uav_flight.config import FlightConfig
from services.uav_flight.geofence import Geofence
from services.uav_flight.service import FlightService
from services.vocab import BRICK_HEIGHT, BRICK_MASS

from .contact import plate_lift, top_under
from .hosted import on_robot
from .world_link import WorldLink

SUBSTEP = 0.005  # s of physics per integration step
HOLDER = "uav_gripper"


class SimFlightConfig(FlightConfig, kw_only=True, forbid_unknown_fields=True):
    mavlink: str = "sim://world"  # only named in messages: the autopilot is simulated
    robot: str = "uav"  # key robot of the flight service ("" = the node's)
    physics_hz: float = 50.0  # vehicle steps, each pushing the body pose to the world (>= 20)
    refresh_period: float = 0.5  # s between ground-truth reads (bricks under the plate)
    gripper_offset: float = 0.4  # m body to plate: must be the world's `uav_gripper_offset`
    battery_endurance: float = 1200.0  # s of hover on a full pack (paper: about 20 min)
    vel_xy: float = 2.0  # m/s, the autopilot's MPC_XY_VEL_MAX
    vel_up: float = 1.5
    vel_down: float = 1.0
    gripper_travel: float = Gripper.travel  # m the plate can be pushed up its rods
    gripper_press: float = Gripper.press  # m of push that closes the grasp switch


class SimAutopilot:
    """The calls `FlightService` makes on a `FlightDriver`, answered by a simulated vehicle."""

    def __init__(self, node: Node, cfg: SimFlightConfig, on_link: Callable[[bool], None]) -> None:
        self.url = cfg.mavlink
        self.cfg = cfg
        self.node = node
        self.clock = node.clock
        self.on_link = on_link
        self.world = WorldLink(node)
        self.state = FlightState()
        lim = Limits(vel_xy=cfg.vel_xy, vel_up=cfg.vel_up, vel_down=cfg.vel_down)
        self.uav = Multicopter(lim, battery=Battery(endurance_s=cfg.battery_endurance))
        self.mode = "READY"
        self.home = np.zeros(2)  # world x, y of home
        self.fence: Geofence | None = None
        self.params: dict[str, float] = {}
        self.outside_fence = 0  # setpoints the "autopilot" ignored (second line of defence)
        self._setpoint: tuple[float, float, float, float] | None = None
        self._task = None
        self.lift = 0.0  # m the plate is pushed up its rods

    # -- frames -----------------------------------------------------------------------------
    def body_world(self) -> np.ndarray:
        n, e, d = self.uav.p
        x, y = self.home[0] + e, self.home[1] + n
        return pose(x, y, -d + self.cfg.gripper_offset, math.pi / 2 - self.uav.yaw)

    def _plate_xy(self) -> np.ndarray:
        return self.home + np.array([self.uav.p[1], self.uav.p[0]])

    # -- link -------------------------------------------------------------------------------
    async def connect(self) -> None:
        await self.world.wait()
        T = self.world.robot("uav")
        self.home = T[:2, 3].copy()
        self.uav.p = np.array([0.0, 0.0, -max(0.0, T[2, 3] - self.cfg.gripper_offset)])
        self.uav.yaw = math.remainder(math.pi / 2 - yaw_of(T), 2 * math.pi)
        self.uav.hold_here()
        self.state.home = (0.0, 0.0, 0.0)
        self._physics(0.0)
        await self.world.set_uav(self.body_world())
        self.state.link_up = True
        self._task = self.node.spawn(self._loop(), name="sim_flight physics")
        self.on_link(True)

    async def wait_position(self, timeout: float = 5.0) -> tuple[float, float, float]:
        return self.state.position

    async def close(self) -> None:
        if self._task is not None:
            self._task.cancel()
            with contextlib.suppress(BaseException):
                await self._task

    async def set_param(self, name: str, value: float, required: bool = True) -> bool:
        self.params[name] = float(value)
        return True

    async def upload_geofence(
        self, polygon_ne: list[tuple[float, float]], floor: float, ceiling: float
    ) -> None:
        self.fence = Geofence(polygon_ne, floor, ceiling)

    # -- commands ---------------------------------------------------------------------------
    def _set_mode(self, mode: str) -> None:
        self.mode = mode
        self.state.flight_mode = mode  # as the heartbeat after the command's ack will say

    def _deny(self, command: str, why: str = "COMMAND_DENIED") -> FlightCommandError:
        return FlightCommandError(command, why, self.url)

    async def arm(self) -> None:
        if not self.uav.armed:
            self.uav.armed = True
            self.uav.hold_here()

    async def disarm(self) -> None:
        if not self.uav.on_ground:
            raise self._deny("disarm", "COMMAND_DENIED_NOT_LANDED")
        self.uav.armed = False
        self._set_mode("READY")

    async def takeoff(self, altitude: float) -> None:
        if not self.uav.armed:
            raise self._deny("takeoff")
        p = self.uav.p
        self.uav.set_target(float(p[0]), float(p[1]), -altitude, self.uav.yaw)
        self._set_mode("TAKEOFF")

    async def land(self) -> None:
        if not self.uav.armed:
            raise self._deny("land")
        self._set_mode("LAND")
        self.uav.descend()

    async def hold(self) -> None:
        if not self.uav.armed:
            raise self._deny("hold")
        self._set_mode("HOLD")
        self.uav.hold_here()

    async def start_offboard(self, north: float, east: float, down: float, yaw_deg: float) -> None:
        await self.set_setpoint(north, east, down, yaw_deg)
        if not self.uav.armed or self._setpoint is None:
            raise self._deny("offboard start")
        self._set_mode("OFFBOARD")
        self.uav.set_target(*self._setpoint)

    async def stop_offboard(self) -> None:
        await self.hold()

    async def set_setpoint(self, north: float, east: float, down: float, yaw_deg: float) -> None:
        if self.fence is not None and self.fence.violation(north, east, -down) is not None:
            self.outside_fence += 1  # as the peer: keep flying to the last good setpoint
            return
        self._setpoint = (north, east, down, math.radians(yaw_deg))
        if self.mode == "OFFBOARD":
            self.uav.set_target(*self._setpoint)

    async def grip(self, on: bool) -> None:
        self.state.magnet = bool(on)
        await self.world.set_uav(self.body_world(), gripper=bool(on), plate_lift=self.lift)
        await self.world.refresh()

    # -- simulation -------------------------------------------------------------------------
    def _holding(self) -> str:
        return self.world.holders.get(HOLDER, "")

    def _physics(self, dt: float) -> None:
        uav, held = self.uav, self._holding()
        xy = self._plate_xy()
        under = top_under(self.world.bricks, xy, skip=held)
        ground = under.top if under is not None else 0.0
        # what the plate is pressed onto: the top face under it or, holding a brick, what
        # that brick comes down on (None: open ground, where the landing legs touch down)
        face = ground + BRICK_HEIGHT if held else (under.top if under is not None else None)
        uav.floor = ground if face is None else face - self.cfg.gripper_travel
        held_type = next((b.type for b in self.world.bricks if b.id == held), None)
        uav.payload_kg = BRICK_MASS[held_type] if held_type is not None else 0.0
        steps = math.ceil(dt / SUBSTEP) if dt > 0 else 0
        for _ in range(steps):
            uav.step(dt / steps)
        if self.mode == "TAKEOFF" and abs(uav.target[2] - uav.p[2]) < 0.1:
            self._set_mode("HOLD")
            uav.hold_here()
        if self.mode == "LAND" and uav.armed and uav.on_ground:
            uav.armed = False
        s = self.state
        s.position = tuple(map(float, uav.p))
        s.velocity = tuple(map(float, uav.v))
        roll, pitch = uav.attitude()
        s.attitude_deg = (math.degrees(roll), math.degrees(pitch), math.degrees(float(uav.yaw)))
        s.armed = bool(uav.armed)
        s.flight_mode = self.mode
        s.landed_state = "ON_GROUND" if uav.on_ground else "IN_AIR"
        s.battery_voltage = float(uav.battery.voltage)
        s.battery_percent = float(100.0 * uav.battery.fraction)
        s.health_ok = True
        self.lift = plate_lift(face, uav.altitude, self.cfg.gripper_travel)
        s.grasp_switch = bool(held) or self.lift >= self.cfg.gripper_press - 1e-9

    async def _loop(self) -> None:
        cfg = self.cfg
        last = self.clock.now()
        next_refresh = last
        pushed: tuple[np.ndarray, float] | None = None
        async for now in self.clock.every(1.0 / cfg.physics_hz):
            self._physics(now - last)
            last = now
            try:
                # Pushed in the same tick as the state changed, before an RPC that waits on
                # the state can answer: when the flight service says "there", so does the world.
                here = self.body_world()
                if (
                    pushed is None
                    or np.abs(here - pushed[0]).max() > 1e-4
                    or abs(self.lift - pushed[1]) > 1e-4
                ):
                    await self.world.set_uav(here, plate_lift=self.lift)
                    pushed = here, self.lift
                if now >= next_refresh:
                    next_refresh = now + cfg.refresh_period
                    await self.world.refresh()
            except (RpcTimeout, RemoteError) as e:
                self.node.log.warning(f"sim_flight: world did not answer: {e}")


class SimFlightService(FlightService):
    """`FlightService` on the simulated autopilot: `bw/<robot>/uav_flight/...`."""

    Config = SimFlightConfig

    def __init__(self, node: Node, config: SimFlightConfig) -> None:
        if config.physics_hz < 20.0:
            raise ConfigError(
                f"services.sim_flight.physics_hz: expected >= 20, got {config.physics_hz}"
            )
        super().__init__(on_robot(node, config.robot), config)

    def make_driver(self) -> SimAutopilot:  # type: ignore[override]
        return SimAutopilot(self.node, self.config, self._on_link)

    def body_pose(self) -> np.ndarray:
        """The body the world flies (the vehicle model's reference point is the plate)."""
        assert isinstance(self.driver, SimAutopilot)
        return self.driver.body_world()
