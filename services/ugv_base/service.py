"""The UGV base: `bw/ugv/base/rpc/drive_to|stop|state` and the state topic `bw/ugv/base/state`.

Thin: each control tick reads the steering servos (one SYNC_READ) and the hub motors, updates
odometry, asks the drive-to core for a twist and the swerve core for wheel commands, and sends
them (one SYNC_WRITE + the motors). Hardware errors stop the motors, fail the goal with the
error, and the servo is rebooted back into service.
"""

from __future__ import annotations

import asyncio
import contextlib
import dataclasses
import math

import msgspec
import numpy as np

from drivers.dynamixel import control_table as ct
from drivers.dynamixel import shared
from drivers.dynamixel.actuators import SteeringServos
from drivers.dynamixel.driver import AsyncBus, ServoSpec
from drivers.dynamixel.errors import DynamixelError, HardwareError
from drivers.odrive.interface import HubMotorError, HubMotors
from drivers.odrive.simulated import SimulatedHubMotors
from runtime import ConfigError, DeviceError, Node, Service
from services.ugv_base import drive_to, swerve
from services.ugv_base.messages import BaseState, DriveTo, Empty

MAX_DT = 0.5  # s: the longest control step taken for one tick, however late it comes


class BaseConfig(msgspec.Struct, kw_only=True, forbid_unknown_fields=True):
    port: str = "/dev/ttyUSB0"  # the Dynamixel bus of the steering servos
    baudrate: int = 1_000_000
    steering_ids: list[int] = msgspec.field(default_factory=lambda: [1, 2, 3, 4])  # FL FR RL RR
    steering_offsets: list[int] = msgspec.field(default_factory=lambda: [0, 0, 0, 0])  # pulses
    steering_velocity_limit: float = 3.0  # rad/s
    motors: str = "simulated"  # the only implementation so far (see drivers/odrive)
    rate_hz: float = 50.0
    max_speed: float = 1.0  # m/s for drive_to (the base can do 4)
    max_accel: float = 0.5
    max_yaw_rate: float = 0.6
    max_yaw_accel: float = 0.6
    tol_xy: float = 0.01
    tol_yaw: float = 0.01
    max_distance: float = 60.0  # m: a goal farther than this is refused (the arena is 60 x 50)
    start_pose: list[float] = msgspec.field(default_factory=lambda: [0.0, 0.0, 0.0])
    state_hz: float = 10.0
    max_comm_failures: int = 3  # consecutive failed control ticks before the base faults


class BaseService(Service):
    name = "base"
    Config = BaseConfig

    def __init__(self, node: Node, config: BaseConfig) -> None:
        super().__init__(node, config)
        c = config
        if len(c.steering_ids) != 4 or len(c.steering_offsets) != 4:
            raise ConfigError("services.base: steering_ids and steering_offsets need 4 entries")
        if c.motors != "simulated":
            raise ConfigError(f"services.base.motors: expected 'simulated', got {c.motors!r}")
        if not 0 < c.max_speed <= swerve.MAX_WHEEL_SPEED:
            raise ConfigError(
                f"services.base.max_speed: expected 0 < v <= 4 m/s, got {c.max_speed}"
            )
        self.geom = swerve.SwerveGeometry()
        self.limits = drive_to.DriveLimits(
            max_speed=c.max_speed,
            max_accel=c.max_accel,
            max_yaw_rate=c.max_yaw_rate,
            max_yaw_accel=c.max_yaw_accel,
            tol_xy=c.tol_xy,
            tol_yaw=c.tol_yaw,
        )
        self.pose = np.array(c.start_pose, dtype=float)
        self.twist = np.zeros(3)
        self.angles = np.zeros(4)
        self.speeds = [0.0] * 4
        self._dist: list[float] | None = None
        self._goal: tuple[np.ndarray, drive_to.DriveLimits, asyncio.Future[BaseState]] | None = None
        self.status = "idle"
        self.error = ""
        self._comm_failures = 0
        self.bus: AsyncBus | None = None
        self.steering: SteeringServos | None = None
        self.motors: HubMotors | None = None

    async def setup(self) -> None:
        await self.open_hardware()
        self.state_pub = self.node.publisher(self.node.key(self.name, "state"), BaseState)
        self.node.serve(self.node.key(self.name, "rpc", "drive_to"), DriveTo, self.drive_to)
        self.node.serve(self.node.key(self.name, "rpc", "stop"), Empty, self.stop)
        self.node.serve(self.node.key(self.name, "rpc", "state"), Empty, self.state_rpc)

    async def open_hardware(self) -> None:
        """Steering servos and hub motors, ready to drive (the simulator's base overrides this)."""
        c = self.config
        specs = [ServoSpec(i, ct.H54_200_S500_R) for i in c.steering_ids]
        self.bus = await shared.acquire(c.port, specs, c.baudrate)
        self.steering = SteeringServos(
            self.bus, c.steering_ids, c.steering_offsets, c.steering_velocity_limit
        )
        await self.steering.setup()
        self.angles = np.array(await self.steering.read_angles())
        self.motors = SimulatedHubMotors(self.node.clock.now)
        await self.motors.start()

    # -- RPCs ------------------------------------------------------------------------------
    def state(self) -> BaseState:
        goal = self._goal[0].tolist() if self._goal else []
        return BaseState(
            pose=self.pose.tolist(),
            twist=self.twist.tolist(),
            steering=self.angles.tolist(),
            wheel_speeds=list(self.speeds),
            goal=goal,
            status=self.status,
            error=self.error,
        )

    async def state_rpc(self, _: Empty) -> BaseState:
        return self.state()

    async def stop(self, _: Empty) -> BaseState:
        self._finish(error="stopped by a stop request")
        self.status = "idle"
        return self.state()

    async def drive_to(self, req: DriveTo) -> BaseState:
        if len(req.pose) != 3 or not all(math.isfinite(v) for v in req.pose):
            raise ValueError(f"drive_to: pose must be 3 finite numbers [x, y, yaw], got {req.pose}")
        goal = np.array(req.pose, dtype=float)
        dist = float(np.hypot(*(goal[:2] - self.pose[:2])))
        if dist > self.config.max_distance:
            raise ValueError(
                f"drive_to: goal {dist:.1f} m away, beyond max_distance {self.config.max_distance:g} m"
            )
        if req.max_speed < 0 or req.max_speed > swerve.MAX_WHEEL_SPEED:
            raise ValueError(f"drive_to: max_speed {req.max_speed} outside 0..4 m/s")
        if self.status == "fault":
            raise DeviceError(f"base: cannot drive, {self.error}")
        limits = self.limits
        if req.max_speed:
            limits = dataclasses.replace(limits, max_speed=req.max_speed)
        timeout = req.timeout or 10.0 + 3.0 * (
            dist / limits.max_speed
            + abs(float(swerve.wrap(goal[2] - self.pose[2]))) / limits.max_yaw_rate
        )
        self._finish(error="preempted by a new drive_to goal")
        fut: asyncio.Future[BaseState] = asyncio.get_running_loop().create_future()
        self._goal = (goal, limits, fut)
        self.status = "driving"
        self.error = ""
        try:
            return await asyncio.wait_for(asyncio.shield(fut), timeout)
        except TimeoutError:
            self._finish(error=f"did not arrive within {timeout:.1f} s")
            raise DeviceError(
                f"base: drive_to {req.pose} did not arrive within {timeout:.1f} s"
            ) from None

    def _finish(self, error: str | None = None) -> None:
        if self._goal is None:
            return
        _, _, fut = self._goal
        self._goal = None
        if not fut.done():
            if error:
                fut.set_exception(DeviceError(f"base: drive_to {error}"))
                fut.exception()  # consumed here if nobody awaits it any more
            else:
                fut.set_result(self.state())

    # -- control loop ----------------------------------------------------------------------
    async def run(self) -> None:
        assert self.steering is not None and self.motors is not None
        dt = 1.0 / self.config.rate_hz
        last_state = -math.inf
        last_health = -math.inf
        last_tick: float | None = None
        async for now in self.node.clock.every(dt):
            # Control and odometry over the time that really passed: a loaded process (or a
            # sim clock in coarse steps) ticks late, and a step computed for the nominal period
            # would drive several periods' worth and overshoot. Capped, so a stall is no leap.
            elapsed = dt if last_tick is None or now <= last_tick else min(now - last_tick, MAX_DT)
            last_tick = now
            try:
                if self.status == "fault":
                    await self._try_recover()
                await self._tick(elapsed)
                if now - last_health >= 0.2:
                    last_health = now
                    await self.steering.check_health()
                self._comm_failures = 0
            except HardwareError as e:
                await self._fault(str(e))
            except DynamixelError as e:
                # One lost packet (after the driver's own retry) is not a fault; a few in a
                # row (60 ms at 50 Hz) are: the bus or a servo is gone.
                self._comm_failures += 1
                if self._comm_failures >= self.config.max_comm_failures:
                    await self._fault(str(e))
                else:
                    self.log.debug(f"base: tick skipped: {e}")
            except HubMotorError as e:
                await self._fault(str(e))
            if now - last_state >= 1.0 / self.config.state_hz:
                last_state = now
                self.state_pub.put(self.state())

    async def _tick(self, dt: float) -> None:
        assert self.steering is not None and self.motors is not None
        self.angles = np.array(await self.steering.read_angles())
        speeds, dist = await self.motors.measured()
        self.speeds = speeds
        if self._dist is not None:
            moved = np.array(dist) - np.array(self._dist)
            # Odometry: wheel travel along the measured steering angles -> body motion.
            self.pose = swerve.integrate(
                self.pose, swerve.forward(self.geom, self.angles, moved / dt), dt
            )
        self._dist = dist
        if self._goal is None or self.status == "fault":
            self.twist = np.zeros(3)
            await self.motors.set_speeds([0.0] * 4)
            return
        goal, limits, _ = self._goal
        step = drive_to.step(self.pose, goal, self.twist, dt, limits)
        if step.arrived:
            self.twist = np.zeros(3)
            await self.motors.set_speeds([0.0] * 4)
            self.status = "arrived"
            self._finish()
            return
        self.twist = step.twist
        cmd = swerve.inverse(self.geom, self.twist, self.angles)
        await self.steering.set_angles(cmd.angles.tolist())
        await self.motors.set_speeds(swerve.cosine_scaled(cmd, self.angles).tolist())

    async def _fault(self, error: str) -> None:
        if self.status != "fault" or error != self.error:
            self.log.warning(f"base fault: {error}")
        self.status, self.error = "fault", error
        self.twist = np.zeros(3)
        self._finish(error=f"aborted: {error}")
        assert self.motors is not None
        with contextlib.suppress(HubMotorError):
            await self.motors.stop()
            await self.motors.start()  # re-armed at zero speed; the goal is gone

    async def _try_recover(self) -> None:
        assert self.steering is not None
        await self.steering.recover()
        await self.steering.check_health()
        self.status, self.error = "idle", ""
        self.log.info("base: steering servos recovered")

    async def shutdown(self) -> None:
        self._finish(error="base service shutting down")
        if self.motors is not None:
            with contextlib.suppress(Exception):
                await self.motors.stop()
        if self.bus is not None:
            with contextlib.suppress(Exception):
                for i in self.config.steering_ids:
                    await self.bus.set_torque(i, False)
            await shared.release(self.bus)
            self.bus = None
