"""The UR10e arm and the magnet gripper: thin RPCs over the ur-rtde driver.

`bw/ugv/arm/rpc/move_l|move_j|stop|recover`, `bw/ugv/gripper/rpc/grip|release`, state on
`bw/ugv/arm/state` and `bw/ugv/gripper/state`. Every request is checked (numbers, speed and
acceleration limits, workspace, IK along the line) and refused with a clear error before
anything moves. A move_j to a TCP pose is solved here, with the IK the checks use, so the
controller gets the joint target that was checked (ur-rtde's moveJ_IK would leave the choice
of solution to the controller). One motion at a time: a second move while one runs is
refused, not queued.
"""

from __future__ import annotations

import msgspec

from drivers.ur.driver import ArmStatus, UrDriver
from drivers.ur.errors import ConnectionLost, UrError
from runtime import ConfigError, Node, Service
from services.ugv_arm import validate
from services.ugv_arm.messages import (
    ArmState,
    Grip,
    GripperState,
    MoveJ,
    MoveL,
    MoveResult,
    Recover,
    Release,
    Stop,
)


class ArmConfig(msgspec.Struct, kw_only=True, forbid_unknown_fields=True):
    host: str = "127.0.0.10"  # the UR controller (the sim's fake by default)
    frequency: float = 125.0  # Hz of the RTDE streams
    magnet_outputs: list[int] = msgspec.field(default_factory=lambda: list(range(8)))
    contact_input: int = 0  # standard digital input of the contact switch
    tcp_offset: list[float] = msgspec.field(default_factory=lambda: [0.0] * 6)
    max_tool_speed: float = 1.0  # m/s
    max_tool_accel: float = 4.0  # m/s^2
    max_joint_speed: float = 3.14  # rad/s
    max_joint_accel: float = 10.0  # rad/s^2
    reach: float = 1.30  # m from the shoulder axis
    min_z: float = -0.40  # m in the arm base frame: below this is the ground / the base
    move_timeout: float = 60.0  # s
    state_hz: float = 10.0
    reconnect_period: float = 1.0  # s between reconnect attempts while the controller is away


class ArmService(Service):
    name = "arm"
    Config = ArmConfig

    def __init__(self, node: Node, config: ArmConfig) -> None:
        super().__init__(node, config)
        c = config
        if len(c.tcp_offset) != 6 or not 0 <= c.contact_input <= 7:
            raise ConfigError("services.arm: tcp_offset needs 6 numbers, contact_input 0..7")
        if not c.magnet_outputs or not all(0 <= i <= 7 for i in c.magnet_outputs):
            raise ConfigError("services.arm: magnet_outputs must be standard outputs 0..7")
        if c.state_hz <= 0 or c.frequency <= 0:
            raise ConfigError("services.arm: state_hz and frequency must be > 0")
        self.driver = self.make_driver()
        self._moving = False
        self._status: ArmStatus | None = None
        self._error = ""

    def make_driver(self) -> UrDriver:
        """The arm's driver (no I/O here); the simulator's arm overrides this with its own."""
        c = self.config
        return UrDriver(
            c.host,
            frequency=c.frequency,
            magnet_outputs=tuple(c.magnet_outputs),
            contact_input=c.contact_input,
        )

    async def setup(self) -> None:
        try:
            await self.driver.connect()
            await self.driver.set_tcp(self.config.tcp_offset)
            self._status = await self.driver.status()
        except UrError as e:
            raise UrError(f"services.arm: {e}") from None
        n = self.node
        self.arm_pub = n.publisher(n.key("arm", "state"), ArmState)
        self.grip_pub = n.publisher(n.key("gripper", "state"), GripperState)
        n.serve(n.key("arm", "rpc", "move_l"), MoveL, self.move_l)
        n.serve(n.key("arm", "rpc", "move_j"), MoveJ, self.move_j)
        n.serve(n.key("arm", "rpc", "stop"), Stop, self.stop)
        n.serve(n.key("arm", "rpc", "recover"), Recover, self.recover)
        n.serve(n.key("gripper", "rpc", "grip"), Grip, self.grip)
        n.serve(n.key("gripper", "rpc", "release"), Release, self.release)

    async def run(self) -> None:
        period = 1.0 / self.config.state_hz
        async for _ in self.node.clock.every(period):
            try:
                self._status = await self.driver.status()
                self._error = ""
            except ConnectionLost as e:
                self._status, self._error = None, str(e)
                self.publish()
                await self.node.clock.sleep(self.config.reconnect_period)
                try:
                    await self.driver.connect()
                    await self.driver.set_tcp(self.config.tcp_offset)
                    self.log.info(f"reconnected to the UR controller at {self.config.host}")
                except UrError as again:
                    self._error = str(again)
                continue
            self.publish()

    async def shutdown(self) -> None:
        await self.driver.close()

    # -- state ----------------------------------------------------------------------------
    def _contact(self, st: ArmStatus) -> bool:
        return bool(st.digital_in >> self.config.contact_input & 1)

    def _magnets(self, st: ArmStatus) -> bool:
        mask = sum(1 << i for i in self.config.magnet_outputs)
        return st.digital_out & mask == mask

    def _arm_state(self, st: ArmStatus | None) -> ArmState:
        if st is None:
            return ArmState(
                connected=False,
                q=[],
                tcp_pose=[],
                moving=False,
                protective_stop=False,
                program_running=False,
                error=self._error,
            )
        return ArmState(
            connected=True,
            q=st.q,
            tcp_pose=st.tcp_pose,
            moving=self._moving,
            protective_stop=st.protective_stopped,
            program_running=st.program_running,
            error=self._error,
        )

    def publish(self) -> None:
        st = self._status
        if st is None:
            self.arm_pub.put(self._arm_state(None))
            self.grip_pub.put(GripperState(magnets=False, contact=False, connected=False))
            return
        self.arm_pub.put(self._arm_state(st))
        self.grip_pub.put(GripperState(magnets=self._magnets(st), contact=self._contact(st)))

    # -- arm RPCs -------------------------------------------------------------------------
    async def move_l(self, req: MoveL) -> MoveResult:
        c = self.config
        validate.in_range(req.speed, 0, c.max_tool_speed, "move_l: speed", "m/s")
        validate.in_range(req.accel, 0, c.max_tool_accel, "move_l: accel", "m/s^2")
        validate.finite_vector(req.pose, 6, "move_l: pose")
        st = await self.driver.status()
        validate.check_line(st.q, req.pose, c.tcp_offset, c.reach, c.min_z)
        return await self._motion(
            self.driver.move_l(
                req.pose, req.speed, req.accel, c.move_timeout, until_contact=req.until_contact
            )
        )

    async def move_j(self, req: MoveJ) -> MoveResult:
        c = self.config
        validate.in_range(req.speed, 0, c.max_joint_speed, "move_j: speed", "rad/s")
        validate.in_range(req.accel, 0, c.max_joint_accel, "move_j: accel", "rad/s^2")
        if bool(req.q) == bool(req.pose):
            raise ValueError("move_j: give joint targets q or a TCP pose, exactly one of them")
        if req.q:
            q = validate.check_joints(req.q)
        else:
            st = await self.driver.status()
            q = validate.joints_for_pose(st.q, req.pose, c.tcp_offset, c.reach, c.min_z)
        return await self._motion(
            self.driver.move_j(q.tolist(), req.speed, req.accel, c.move_timeout)
        )

    async def _motion(self, move) -> MoveResult:  # noqa: ANN001 - a driver coroutine
        if self._moving:
            move.close()
            raise RuntimeError("arm is busy with another motion; stop it first")
        self._moving = True
        t0 = self.node.clock.now()
        try:
            st = await move
        finally:
            self._moving = False
        return MoveResult(
            q=st.q,
            tcp_pose=st.tcp_pose,
            contact=self._contact(st),
            duration=self.node.clock.now() - t0,
        )

    async def stop(self, req: Stop) -> ArmState:
        validate.in_range(req.decel, 0, 20.0, "stop: decel", "m/s^2")
        await self.driver.stop(req.decel)
        self._status = await self.driver.status()
        self.publish()
        return self._arm_state(self._status)

    async def recover(self, req: Recover) -> ArmState:
        if self._moving:
            raise RuntimeError("arm is moving; recover applies to a stopped arm")
        self._status = await self.driver.recover()
        return self._arm_state(self._status)

    # -- gripper RPCs ---------------------------------------------------------------------
    async def grip(self, req: Grip) -> GripperState:
        await self.driver.set_magnets(True)
        await self.node.clock.sleep(0.05)  # the magnets pull the patch against the plate
        st = await self.driver.status()
        if req.require_contact and not self._contact(st):
            await self.driver.set_magnets(False)
            raise UrError(
                f"grip: contact switch (DI {self.config.contact_input}) open: no brick at the "
                "gripper; magnets switched off again"
            )
        return GripperState(magnets=True, contact=self._contact(st))

    async def release(self, req: Release) -> GripperState:
        await self.driver.set_magnets(False)
        st = await self.driver.status()
        return GripperState(magnets=False, contact=self._contact(st))
