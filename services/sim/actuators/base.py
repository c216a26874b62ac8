"""The UGV base in the simulated world: the real `BaseService` (drive-to control, swerve
kinematics, odometry, keys and checks) over stand-in steering servos and the simulated hub
motors, both on the node's clock. The odometry pose is pushed to the world as the robot's
pose, so the odometry frame is the world frame and the base starts where the world put it.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

import numpy as np

from drivers.dynamixel.errors import OutOfRange
from drivers.odrive.simulated import SimulatedHubMotors
from runtime import ConfigError, Node, RemoteError, RpcTimeout
from services.sim.geometry import pose, yaw_of
from services.ugv_base.service import BaseConfig, BaseService

from .elapsed import Elapsed
from .hosted import on_robot
from .world_link import WorldLink


class SimSteering:
    """The calls `BaseService` makes on `SteeringServos`: each wheel turns toward its goal at
    the velocity limit, advanced lazily from the clock whenever it is asked."""

    def __init__(self, now: Callable[[], float], n: int = 4, velocity_limit: float = 3.0) -> None:
        self._elapsed = Elapsed(now)
        self.angles = np.zeros(n)
        self.goals = np.zeros(n)
        self.velocity_limit = velocity_limit

    def _advance(self) -> None:
        dt = self._elapsed()
        step = self.velocity_limit * dt
        self.angles += np.clip(self.goals - self.angles, -step, step)

    async def setup(self) -> None:
        self._advance()

    async def read_angles(self) -> list[float]:
        self._advance()
        return self.angles.tolist()

    async def set_angles(self, angles: Sequence[float]) -> None:
        if len(angles) != len(self.goals):
            raise ValueError(f"expected {len(self.goals)} steering angles, got {len(angles)}")
        for i, a in enumerate(angles):
            if not math.isfinite(a):
                raise OutOfRange("sim", i + 1, f"steering angle {a}")
        self._advance()
        self.goals = np.asarray(angles, float)

    async def check_health(self) -> None:
        pass

    async def recover(self) -> None:
        pass


class SimBaseConfig(BaseConfig, kw_only=True, forbid_unknown_fields=True):
    port: str = "sim"
    robot: str = ""  # key robot ("" = the node's)
    world_robot: str = "ugv"  # the robot this base moves in the world
    # The pose goes to the world on every control tick it changes (rate_hz, >= 20).


class SimBaseService(BaseService):
    """`BaseService` on simulated hardware: `bw/<robot>/base/...`, moving the world's UGV."""

    Config = SimBaseConfig

    def __init__(self, node: Node, config: SimBaseConfig) -> None:
        if config.rate_hz < 20.0:
            raise ConfigError(f"services.sim_base.rate_hz: expected >= 20, got {config.rate_hz}")
        super().__init__(on_robot(node, config.robot), config)
        self.world = WorldLink(self.node)
        self._pushed: tuple[float, ...] = ()

    async def open_hardware(self) -> None:
        c = self.config
        await self.world.wait()
        T = self.world.robot(c.world_robot)
        self.pose = np.array([T[0, 3], T[1, 3], yaw_of(T)])
        self.steering = SimSteering(
            self.node.clock.now, len(c.steering_ids), c.steering_velocity_limit
        )
        await self.steering.setup()
        self.angles = np.array(await self.steering.read_angles())
        self.motors = SimulatedHubMotors(self.node.clock.now)
        await self.motors.start()

    async def _tick(self, dt: float) -> None:
        await super()._tick(dt)
        # Pushed within the tick, before a drive_to answered in it reaches its caller: when
        # the base says "arrived", the world already has it there.
        here = tuple(self.pose.tolist())
        if here != self._pushed:
            try:
                T = pose(here[0], here[1], 0.0, here[2])
                await self.world.set_robot_pose(self.config.world_robot, T)
                self._pushed = here
            except (RpcTimeout, RemoteError) as e:
                self.log.warning(f"sim_base: the world did not take the pose: {e}")
