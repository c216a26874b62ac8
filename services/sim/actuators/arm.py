"""The UR10e arm and magnet gripper in the simulated world: the real `ArmService` (its keys,
checks and errors) over `SimUr`, a stand-in for the ur-rtde driver.

`SimUr` keeps joint angles and the TCP pose the way the controller does (forward and inverse
kinematics of `drivers.ur.kinematics`), moves on the node's clock at the requested speed and
pushes the TCP (in the arm base frame) to the world at `push_hz`. The plate cannot pass
through a brick's top face: with `until_contact` the motion stops there and the contact
switch closes; without it the arm halts in a protective stop, as a UR does on a collision.
The magnets go to the world, which takes the brick under the plate; the contact input reads
closed while the world says the gripper holds a brick or the plate rests on a top face.
"""

from __future__ import annotations

import math

import msgspec
import numpy as np

from drivers.ur import kinematics as kin
from drivers.ur.driver import POSITION_TOLERANCE, ArmStatus
from drivers.ur.errors import MoveFailed, ProtectiveStop, Unreachable
from runtime import ConfigError, Node
from services.sim.geometry import pose as xyz_yaw
from services.ugv_arm.service import ArmConfig, ArmService
from services.vocab import BRICK_HEIGHT

from .contact import TOUCH, first_touch, top_under
from .hosted import on_robot
from .world_link import WorldLink

SEED = np.array([0.0, -np.pi / 2, np.pi / 2, -np.pi / 2, -np.pi / 2, 0.0])  # elbow up, tool down
HOLDER = "ugv_gripper"


class SimArmConfig(ArmConfig, kw_only=True, forbid_unknown_fields=True):
    host: str = "sim"
    robot: str = ""  # key robot ("" = the node's)
    home: list[float] = msgspec.field(
        default_factory=lambda: [0.6, 0.0, 0.3, math.pi, 0.0, 0.0]
    )  # TCP at start, arm base frame, tool pointing down
    mount: list[float] = msgspec.field(
        default_factory=lambda: [0.35, 0.0, 0.55, 0.0]
    )  # arm base on the UGV (x, y, z, yaw): must be the world's `ugv_arm_mount`
    push_hz: float = 25.0  # TCP updates to the world while moving (>= 20)
    rot_speed: float = 1.0  # rad/s of tool rotation during move_l


class SimUr:
    """The calls `ArmService` makes on a `UrDriver`, answered from a simulated controller."""

    def __init__(self, node: Node, cfg: SimArmConfig) -> None:
        self.host = cfg.host
        self.cfg = cfg
        self.clock = node.clock
        self.world = WorldLink(node)
        self.contact_input = cfg.contact_input
        self.mask = sum(1 << i for i in cfg.magnet_outputs)
        self.offset = [0.0] * 6
        self.q = SEED.copy()
        self.qd = np.zeros(6)
        self.tcp = np.asarray(cfg.home, float)
        self.mount = xyz_yaw(*cfg.mount)
        self.magnets = False
        self.protective = False
        self.moving = False
        self._stop_requested = False
        self.connected = False

    # -- connection and state ---------------------------------------------------------------
    async def connect(self) -> None:
        await self.world.wait()
        try:
            self.q = kin.inverse(self.tcp, SEED, self.offset)
        except kin.IKError as e:
            raise ConfigError(f"services.arm.home: {e}") from None
        self.connected = True
        await self._push()

    async def close(self) -> None:
        self.connected = False

    async def set_tcp(self, offset: list[float]) -> None:
        self.offset = list(map(float, offset))
        self.q = kin.inverse(self.tcp, self.q, self.offset)  # same TCP pose, new flange

    def _plate_world(self, tcp: np.ndarray) -> np.ndarray:
        T = self.world.robot("ugv") @ self.mount @ kin.pose_to_matrix(tcp)
        return T[:3, 3]

    def holding(self) -> str:
        return self.world.holders.get(HOLDER, "")

    def contact(self) -> bool:
        if self.holding():
            return True  # the held brick is against the plate
        p = self._plate_world(self.tcp)
        b = top_under(self.world.bricks, p[:2])
        return b is not None and abs(p[2] - b.top) <= TOUCH

    async def status(self) -> ArmStatus:
        return ArmStatus(
            connected=self.connected,
            q=self.q.tolist(),
            qd=self.qd.tolist(),
            tcp_pose=self.tcp.tolist(),
            robot_mode=7,  # RUNNING
            safety_status_bits=1 << 2 if self.protective else 1,
            protective_stop=self.protective,
            emergency_stop=False,
            runtime_state=2 if self.moving else 1,
            digital_in=(1 << self.contact_input) if self.contact() else 0,
            digital_out=self.mask if self.magnets else 0,
            async_running=self.moving,
            program_running=not self.protective,
        )

    async def _push(self) -> None:
        await self.world.set_tcp(HOLDER, kin.pose_to_matrix(self.tcp))

    # -- motion -----------------------------------------------------------------------------
    def _check_safety(self) -> None:
        if self.protective:
            raise ProtectiveStop(
                f"UR {self.host}: protective stop (arm halted at {np.round(self.q, 4).tolist()})"
            )

    def _blocked(self, tcp0: np.ndarray, tcp1: np.ndarray) -> tuple[float, str] | None:
        """Where the plate (or the brick it holds) first comes down on a brick, if it does."""
        below = np.array([0.0, 0.0, BRICK_HEIGHT if self.holding() else 0.0])
        return first_touch(
            self.world.bricks, self._plate_world(tcp0) - below, self._plate_world(tcp1) - below
        )

    async def _motion(self, path, duration: float, timeout: float, until_contact: bool) -> None:
        """Follow `path(f)` -> (tcp pose, q) for f in [0, 1] over `duration` s of node time."""
        self._check_safety()
        await self.world.refresh()
        if until_contact and self.contact():
            return
        self._stop_requested = False
        self.moving = True
        t0 = self.clock.now()
        f_prev, q_prev = 0.0, self.q
        try:
            while True:
                await self.clock.sleep(1.0 / self.cfg.push_hz)
                if self._stop_requested:
                    raise MoveFailed(
                        f"UR {self.host}: motion stopped on request at {np.round(self.tcp, 4).tolist()}"
                    )
                dt = self.clock.now() - t0
                f = 1.0 if duration <= 0 else min(1.0, dt / duration)
                tcp, q = path(f, q_prev)
                hit = self._blocked(self.tcp, tcp)
                if hit is not None:
                    frac, brick = hit
                    f = f_prev + frac * (f - f_prev)
                    tcp, q = path(f, q_prev)
                    self._set(tcp, q, q_prev, dt)
                    await self._push()
                    if until_contact:
                        return
                    self.protective = True
                    raise ProtectiveStop(
                        f"UR {self.host}: protective stop: the gripper hit brick {brick} "
                        f"(arm halted at {np.round(self.q, 4).tolist()})"
                    )
                self._set(tcp, q, q_prev, dt)
                await self._push()
                f_prev, q_prev = f, q
                if f >= 1.0:
                    return
                if dt > timeout:
                    raise MoveFailed(f"UR {self.host}: motion did not finish within {timeout:g} s")
        finally:
            self.moving = False
            self.qd = np.zeros(6)

    def _set(self, tcp: np.ndarray, q: np.ndarray, q_prev: np.ndarray, dt: float) -> None:
        step = 1.0 / self.cfg.push_hz
        self.qd = (q - q_prev) / step if dt > 0 else np.zeros(6)
        self.tcp, self.q = np.asarray(tcp, float), np.asarray(q, float)

    async def move_l(
        self,
        pose: list[float],
        speed: float = 0.25,
        accel: float = 1.2,
        timeout: float = 120.0,
        until_contact: bool = False,
    ) -> ArmStatus:
        if len(pose) != 6:
            raise Unreachable(f"UR {self.host}: a pose has 6 numbers, got {len(pose)}")
        start = kin.pose_to_matrix(self.tcp)
        goal = kin.pose_to_matrix(pose)
        dp = goal[:3, 3] - start[:3, 3]
        drot = kin.matrix_to_rotvec(goal[:3, :3] @ start[:3, :3].T)
        duration = max(
            float(np.linalg.norm(dp)) / speed, float(np.linalg.norm(drot)) / self.cfg.rot_speed
        )

        def path(f: float, q_seed: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            M = np.eye(4)
            M[:3, 3] = start[:3, 3] + f * dp
            M[:3, :3] = kin.rotvec_to_matrix(drot * f) @ start[:3, :3]
            tcp = kin.matrix_to_pose(M)
            try:
                return tcp, kin.inverse(tcp, q_seed, self.offset)
            except kin.IKError as e:
                raise MoveFailed(f"UR {self.host}: moveL left the workspace: {e}") from None

        await self._motion(path, duration, timeout, until_contact)
        st = await self.status()
        if until_contact and self.contact():
            return st
        if np.linalg.norm(self.tcp[:3] - np.asarray(pose[:3])) > POSITION_TOLERANCE:
            raise MoveFailed(
                f"UR {self.host}: moveL stopped short at {np.round(self.tcp, 4).tolist()}"
            )
        return st

    async def move_j(
        self, q: list[float], speed: float = 1.05, accel: float = 1.4, timeout: float = 120.0
    ) -> ArmStatus:
        if len(q) != 6 or not kin.within_limits(q):
            raise Unreachable(f"UR {self.host}: joint target {q} is outside +-2 pi")
        q0, q1 = self.q.copy(), np.asarray(q, float)
        duration = float(np.max(np.abs(q1 - q0))) / speed

        def path(f: float, _: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            qf = q0 + f * (q1 - q0)
            return kin.forward(qf, self.offset), qf

        await self._motion(path, duration, timeout, False)
        return await self.status()

    async def stop(self, decel: float = 3.0) -> None:
        self._stop_requested = True

    async def recover(self, timeout: float = 10.0) -> ArmStatus:
        self.protective = False
        return await self.status()

    # -- gripper ----------------------------------------------------------------------------
    async def set_magnets(self, on: bool) -> int:
        self.magnets = bool(on)
        await self.world.set_tcp(HOLDER, kin.pose_to_matrix(self.tcp), magnet=self.magnets)
        await self.world.refresh()  # a grasp or release moved a brick
        return self.mask if self.magnets else 0


class SimArmService(ArmService):
    """`ArmService` on the simulated arm: `bw/<robot>/arm/...` and `bw/<robot>/gripper/...`."""

    Config = SimArmConfig

    def __init__(self, node: Node, config: SimArmConfig) -> None:
        if len(config.home) != 6 or len(config.mount) != 4:
            raise ConfigError("services.sim_arm: home needs 6 numbers, mount 4 (x, y, z, yaw)")
        if config.push_hz < 20.0:
            raise ConfigError(f"services.sim_arm.push_hz: expected >= 20, got {config.push_hz}")
        super().__init__(on_robot(node, config.robot), config)

    def make_driver(self) -> SimUr:  # type: ignore[override]
        return SimUr(self.node, self.config)
