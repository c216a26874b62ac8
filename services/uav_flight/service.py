"""The flight service: telemetry topics, flight RPCs, a >= 20 Hz guarded setpoint stream.

Thin: the fence and the cone are pure (geofence.py, cone.py), MAVLink is the driver's.
Link loss -> failsafe: the stream stops, running motions end with an error, motion RPCs are
refused; the autopilot holds and then lands on its own. The failsafe stays latched after the
link comes back until the mission calls `clear_failsafe`.
"""

from __future__ import annotations

import math
from collections.abc import Awaitable, Callable
from typing import Any

import numpy as np

from drivers.mavlink.driver import FlightDriver
from runtime import BrickworkError, DeviceError, Node, Service
from runtime.foxglove import FrameTransform
from runtime.messages import Time
from services.sim.geometry import frame_transform

from .cone import ConeOfDescent
from .config import FlightConfig, check
from .frames import body_in_arena
from .geofence import SetpointGuard
from .messages import DescendTo, Empty, FlightResult, FlightState, Goto, Grip, SafetyStats, Takeoff
from .safety import SafeFlight


class FailsafeActive(BrickworkError):
    """The link to the autopilot was lost; motion is refused until `clear_failsafe`."""


class NotReached(BrickworkError):
    """A motion did not reach its target in time (something in the way, wind, a slow link)."""


class FlightService(Service):
    name = "uav_flight"
    Config = FlightConfig

    def __init__(self, node: Node, config: FlightConfig) -> None:
        super().__init__(node, config)
        self.driver: FlightDriver | None = None
        self.failsafe = False
        self.offboard = False
        self._target: tuple[float, float, float, float] | None = None  # n, e, alt, yaw
        self._descent: tuple[ConeOfDescent, tuple[float, float, float], float] | None = None
        self._cmd_alt = 0.0
        self._serving = False  # publishers exist (setup finished)

    # ---- lifecycle ----------------------------------------------------------------------
    async def setup(self) -> None:
        cfg = self.config
        source = getattr(getattr(self.node, "config", None), "source", "<config>")
        fence = check(cfg, source)  # refuses to start without a fence, before any I/O
        self.guard = SetpointGuard(fence, cfg.check_path)
        self.driver = self.make_driver()
        await self.driver.connect()
        await self.driver.wait_position()
        self.safe = SafeFlight(self.driver, self.guard, self.log)
        await self.safe.upload_fence()
        await self.driver.set_param("COM_OF_LOSS_T", cfg.link_timeout)
        await self.driver.set_param("BW_FS_LAND_T", cfg.failsafe_land_after, required=False)
        self.state_pub = self.node.publisher(self.node.key(self.name, "state"), FlightState)
        self.safety_pub = self.node.publisher(self.node.key(self.name, "safety"), SafetyStats)
        self.tf_pub = self.node.publisher(self.node.key(self.name, "tf"), FrameTransform)
        rpcs: dict[str, tuple[type, Callable[[Any], Awaitable[FlightResult]]]] = {
            "arm": (Empty, self._arm),
            "disarm": (Empty, self._disarm),
            "takeoff": (Takeoff, self._takeoff),
            "goto": (Goto, self._goto),
            "descend_to": (DescendTo, self._descend_to),
            "hold": (Empty, self._hold),
            "land": (Empty, self._land),
            "grip": (Grip, self._grip),
            "clear_failsafe": (Empty, self._clear_failsafe),
        }
        for method, (req, handler) in rpcs.items():
            self.node.serve(self.node.key(self.name, "rpc", method), req, handler)
        self._serving = True
        self.log.info(
            "flight: autopilot on %s, fence %d vertices, altitude %g..%g m",
            cfg.mavlink,
            len(fence.polygon),
            fence.floor,
            fence.ceiling,
        )

    def make_driver(self) -> FlightDriver:
        """The autopilot link (no I/O here); the simulator's flight overrides this with its own."""
        cfg = self.config
        return FlightDriver(
            cfg.mavlink,
            connect_timeout=cfg.connect_timeout,
            link_timeout=cfg.link_timeout,
            on_link=self._on_link,
        )

    async def run(self) -> None:
        period = 1.0 / self.config.setpoint_hz
        every = max(1, round(self.config.setpoint_hz / self.config.telemetry_hz))
        tick = 0
        async for _ in self.node.clock.every(period):
            if self.offboard and not self.failsafe:
                await self._stream(period)
            if tick % every == 0:
                self._publish()
            tick += 1

    async def shutdown(self) -> None:
        if self.driver is not None:
            await self.driver.close()

    # ---- the stream ---------------------------------------------------------------------
    async def _stream(self, period: float) -> None:
        if self._descent is not None:
            cone, target, yaw = self._descent
            sp = cone.setpoint(
                self._position(), target, self._cmd_alt, self.config.descent_rate * period
            )
            self._cmd_alt = sp[2]
            n, e, alt = sp
        elif self._target is not None:
            n, e, alt, yaw = self._target
        else:
            return
        try:
            refused = await self.safe.offer(n, e, alt, yaw)
        except DeviceError as exc:  # one lost setpoint is not worth ending the service over
            self.log.warning("flight: setpoint not sent: %s", exc)
            return
        if refused is not None:
            self._descent = None  # the cone would leave the fence: stop where we are
            self._target = (*self._position(), yaw)

    def _position(self) -> tuple[float, float, float]:
        assert self.driver is not None
        n, e, d = self.driver.state.position
        return n, e, -d

    def body_pose(self) -> np.ndarray:
        """T_arena_body (FLU) from the autopilot's telemetry (the simulator's flight overrides
        this with the world's own body pose)."""
        assert self.driver is not None
        n, e, alt = self._position()
        roll, pitch, yaw = self.driver.state.attitude_deg
        home = self.config.home
        return body_in_arena(n, e, alt, roll, pitch, yaw, (home[0], home[1]))

    def _on_link(self, up: bool) -> None:
        if not up:
            self.failsafe = True
            self.offboard = False
            self._descent = None
            self.log.error(
                "flight: link to the autopilot lost (%s); failsafe: autopilot holds, "
                "then lands after %g s",
                self.config.mavlink,
                self.config.failsafe_land_after,
            )
        elif self.failsafe:
            self.log.warning(
                "flight: link to the autopilot is back; failsafe stays until clear_failsafe"
            )
        self._publish()

    def _publish(self) -> None:
        if not self._serving or self.driver is None:
            return
        s = self.driver.state
        n, e, alt = self._position()
        stamp = Time.from_seconds(self.node.clock.now())
        self.state_pub.put(
            FlightState(
                stamp=stamp,
                north=n,
                east=e,
                altitude=alt,
                velocity_ned=list(s.velocity),
                roll_deg=s.attitude_deg[0],
                pitch_deg=s.attitude_deg[1],
                yaw_deg=s.attitude_deg[2],
                armed=s.armed,
                flight_mode=s.flight_mode,
                landed_state=s.landed_state,
                battery_voltage=s.battery_voltage,
                battery_percent=s.battery_percent,
                health_ok=s.health_ok,
                link_up=s.link_up,
                failsafe=self.failsafe,
                offboard=self.offboard,
                descending=self._descent is not None and self._descent[0].descending,
                grasp_switch=s.grasp_switch,
                magnet=s.magnet,
            )
        )
        self.tf_pub.put(frame_transform(self.body_pose(), stamp, "arena", "uav_body"))
        self.safety_pub.put(
            SafetyStats(
                stamp=stamp,
                accepted=self.guard.accepted,
                refused=self.guard.refused_total,
                refused_by_reason=dict(self.guard.refused),
                last_refused=self.safe.last_refused,
            )
        )

    # ---- RPCs ---------------------------------------------------------------------------
    def _result(self, message: str = "") -> FlightResult:
        assert self.driver is not None
        n, e, alt = self._position()
        return FlightResult(
            ok=True,
            message=message,
            north=n,
            east=e,
            altitude=alt,
            flight_mode=self.driver.state.flight_mode,
        )

    def _motion_allowed(self) -> None:
        if self.failsafe:
            raise FailsafeActive(
                f"flight: failsafe active (link to {self.config.mavlink} was lost); "
                "call clear_failsafe once the link is back"
            )

    async def _until(self, cond: Callable[[], bool], timeout: float, what: str) -> None:
        clock = self.node.clock
        deadline = clock.now() + timeout
        while not cond():
            self._motion_allowed()
            if clock.now() > deadline:
                raise NotReached(f"flight: {what} not reached within {timeout:g} s")
            await clock.sleep(0.02)

    async def _arm(self, _: Empty) -> FlightResult:
        self._motion_allowed()
        assert self.driver is not None
        await self.driver.arm()
        return self._result("armed")

    async def _disarm(self, _: Empty) -> FlightResult:
        assert self.driver is not None
        await self.driver.disarm()
        return self._result("disarmed")

    async def _takeoff(self, req: Takeoff) -> FlightResult:
        self._motion_allowed()
        assert self.driver is not None
        alt = req.altitude or self.config.takeoff_altitude
        n, e, _ = self._position()
        self.safe.require(n, e, alt)
        if not self.driver.state.armed:
            await self.driver.arm()
        await self.driver.takeoff(alt)
        await self._until(
            lambda: (
                self.driver.state.flight_mode == "HOLD"  # type: ignore[union-attr]
                and abs(self._position()[2] - alt) < 0.15
            ),
            30.0,
            f"takeoff to {alt:g} m",
        )
        n, e, cur = self._position()
        self._target = (n, e, alt, self.driver.state.attitude_deg[2])
        await self.safe.start_offboard(*self._target)
        self.offboard = True
        return self._result(f"airborne at {cur:.2f} m, offboard")

    async def _ensure_offboard(self) -> None:
        assert self.driver is not None
        if self.offboard:
            return
        if self.driver.state.landed_state == "ON_GROUND":
            raise BrickworkError("flight: on the ground; call takeoff first")
        n, e, alt = self._position()
        self._target = (n, e, alt, self.driver.state.attitude_deg[2])
        await self.safe.start_offboard(*self._target)
        self.offboard = True

    async def _goto(self, req: Goto) -> FlightResult:
        self._motion_allowed()
        self.safe.require(req.north, req.east, req.altitude)
        await self._ensure_offboard()
        self._descent = None
        self._target = (req.north, req.east, req.altitude, req.yaw_deg)
        if req.wait:
            goal = (req.north, req.east, req.altitude)
            await self._until(
                lambda: (
                    math.dist(self._position(), goal) < self.config.goto_tolerance
                    and math.hypot(*self.driver.state.velocity) < 0.2
                ),  # type: ignore[union-attr]
                req.timeout,
                f"goto {goal}",
            )
        return self._result("there" if req.wait else "going")

    async def _descend_to(self, req: DescendTo) -> FlightResult:
        self._motion_allowed()
        self.safe.require(req.north, req.east, req.altitude)
        await self._ensure_offboard()
        cfg = self.config
        cone = ConeOfDescent(
            cfg.cone_half_angle_deg, cfg.cone_hysteresis_deg, cfg.cone_radius_at_target
        )
        target = (req.north, req.east, req.altitude)
        self._cmd_alt = self._position()[2]
        self._descent = (cone, target, req.yaw_deg)
        try:
            await self._until(
                lambda: cone.reached(self._position(), target), req.timeout, f"descent to {target}"
            )
        finally:
            if self._descent is not None and self._descent[0] is cone:
                self._descent = None
                self._target = (*target[:2], self._cmd_alt, req.yaw_deg)
        return self._result("at target")

    async def _hold(self, _: Empty) -> FlightResult:
        assert self.driver is not None
        await self.driver.hold()
        self.offboard = False
        self._descent = None
        return self._result("holding")

    async def _land(self, _: Empty) -> FlightResult:
        assert self.driver is not None
        await self.driver.land()
        self.offboard = False
        self._descent = None
        return self._result("landing")

    async def _grip(self, req: Grip) -> FlightResult:
        assert self.driver is not None
        await self.driver.grip(req.on)
        return self._result("magnet on" if req.on else "magnet off")

    async def _clear_failsafe(self, _: Empty) -> FlightResult:
        assert self.driver is not None
        if not self.driver.state.link_up:
            raise FailsafeActive(f"flight: link to {self.config.mavlink} is still down")
        self.failsafe = False
        return self._result("failsafe cleared; autopilot in " + self.driver.state.flight_mode)
