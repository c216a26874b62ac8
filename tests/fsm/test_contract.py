"""The machines' contract is the real services' own: every key and type in fsm.interfaces is
what the running service registers, the testbed worlds serve exactly that table, and the UGV
machine drives the real planning, base, storage and arm/gripper services through NodeLink
over Zenoh (the base and storage on the Dynamixel emulator, the arm on the fake UR
controller in its own process, the flight service on the MAVLink autopilot peer)."""

from __future__ import annotations

import asyncio
import contextlib
import math
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import msgspec
import pytest

from drivers.mavlink.peer_process import PeerProcess
from drivers.ur.errors import ProtectiveStop
from drivers.ur.peer import FakeUrProcess
from fsm import interfaces as api
from fsm.link import NodeLink
from fsm.store import MissionStore
from fsm.testbed.serve import NewWorld, Testbed
from fsm.ugv import UgvMachine, UgvMissionConfig
from runtime import Node, RemoteError, RpcTimeout
from runtime.testing import node_pair, running
from services.planning.service import PlanningConfig, PlanningService
from services.tracking.service import TrackerConfig, TrackerService
from services.uav_flight.config import FlightConfig
from services.uav_flight.safety import SetpointRefused
from services.uav_flight.service import FlightService, NotReached
from services.uav_perception.service import UavPerceptionConfig
from services.ugv_arm.service import ArmConfig, ArmService
from services.ugv_base.service import BaseConfig, BaseService
from services.ugv_perception.service import PerceptionConfig, PerceptionService
from services.ugv_storage.service import StorageConfig, StorageService

pytestmark = pytest.mark.timeout(90)
HOST = "127.0.0.62"  # fsm's loopback allotment: the fake UR controller and the sessions
MAV_HOST, MAV_PORT = "127.0.0.63", 14760
READY_Q = [0.0, -1.4, 1.5, -1.7, -1.57, 0.0]
FAST_BASE = dict(max_speed=1.5, max_accel=2.0, max_yaw_rate=1.5, max_yaw_accel=3.0,
                 steering_velocity_limit=6.0)  # fmt: skip


class Registrations:
    """What a node really serves and publishes: its serve() and publisher() calls, recorded
    on their way through to Zenoh."""

    def __init__(self, node: Node) -> None:
        self.rpcs: dict[str, type] = {}
        self.topics: dict[str, type] = {}
        serve, publisher = node.serve, node.publisher
        prefix = node.key() + "/"

        def rec_serve(key: str, req_type: type, handler: Any) -> None:
            self.rpcs[key.removeprefix(prefix)] = req_type
            serve(key, req_type, handler)

        def rec_publisher(key: str, msg_type: type, **kw: Any) -> Any:
            self.topics[key.removeprefix(prefix)] = msg_type
            return publisher(key, msg_type, **kw)

        node.serve, node.publisher = rec_serve, rec_publisher  # type: ignore[method-assign]


@contextlib.contextmanager
def emulated_bus() -> Iterator[str]:
    """A Dynamixel bus emulator in its own process (a thread here would compete with five
    services for this process's GIL and miss the servos' reply deadlines); its pty. The base
    and the storage each get one, as on a robot with a bus per subsystem."""
    code = (
        "import sys\n"
        "from drivers.dynamixel.emulator import UGV_SERVOS, EmulatedBus\n"
        "with EmulatedBus(UGV_SERVOS) as bus:\n"
        "    print(bus.path, flush=True)\n"
        "    sys.stdin.read()\n"
    )
    proc = subprocess.Popen([sys.executable, "-c", code], stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)  # fmt: skip
    try:
        assert proc.stdout is not None and proc.stdin is not None
        yield proc.stdout.readline().strip()
    finally:
        if proc.stdin is not None:
            proc.stdin.close()
        try:
            proc.wait(timeout=5)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


async def until_served(call: Any, timeout: float = 10.0) -> Any:
    loop = asyncio.get_running_loop()
    end = loop.time() + timeout
    while True:
        try:
            return await call()
        except RpcTimeout:
            if loop.time() > end:
                raise
            await asyncio.sleep(0.05)


async def bus_retry(call: Any, tries: int = 3) -> Any:
    """Repeat an action the emulated bus timed out on (a loaded machine can delay the peer's
    status packet past the SDK's deadline); any other error, a contract one, fails at once."""
    for left in range(tries - 1, -1, -1):
        try:
            return await call()
        except RemoteError as exc:
            if left == 0 or "no status packet" not in exc.remote_message:
                raise
            await asyncio.sleep(0.2)


def check_table(rpcs: dict, topics: dict, reg: Registrations, keys: list[str]) -> None:
    for key in keys:
        assert key in reg.rpcs, f"{key}: not served by the real service ({sorted(reg.rpcs)})"
        assert reg.rpcs[key] is rpcs[key][0], f"{key}: request type differs"
    for key, msg_type in topics.items():
        if key in reg.topics:
            assert reg.topics[key] is msg_type, f"{key}: topic type differs"


def test_the_ugv_machine_drives_the_real_services_through_node_link(tmp_path: Path) -> None:
    fake = FakeUrProcess(HOST, time_scale=10.0).start()

    async def main() -> None:
        with emulated_bus() as base_port, emulated_bus() as storage_port:
            async with node_pair(host=HOST) as (a, b):
                reg = Registrations(a)
                async with contextlib.AsyncExitStack() as stack:
                    for cls, cfg in [
                        (PlanningService, PlanningConfig()),
                        (BaseService, BaseConfig(port=base_port, rate_hz=20.0, **FAST_BASE)),
                        (StorageService, StorageConfig(port=storage_port, speed=1.0)),
                        (ArmService, ArmConfig(host=HOST, state_hz=20.0)),
                        (PerceptionService, PerceptionConfig()),
                    ]:
                        await stack.enter_async_context(running(cls, cfg, a))
                    check_table(api.UGV_RPCS, api.UGV_TOPICS, reg, list(api.UGV_RPCS))
                    assert set(api.UGV_TOPICS) <= set(reg.topics)
                    assert api.PROTECTIVE_STOP == ProtectiveStop.__name__

                    cfg = UgvMissionConfig(segments=["colour"])
                    store = MissionStore.open(tmp_path / "m.db", "ugv", durable=False)
                    m = UgvMachine(store, NodeLink(b, 20.0), cfg)
                    assert await until_served(m.act_plan) == "planned"
                    plan = m.ctx["plan"]
                    assert len(plan["slots"]) == 35 and len(plan["loading"]) == 35
                    assert {s["bin"] for s in plan["slots"].values()} == set(range(15))

                    await until_served(lambda: m.rpc(api.BASE_STATE, api.BaseEmpty()))
                    await bus_retry(lambda: m.drive([0.4, -0.2, 0.3]))
                    assert math.hypot(m.ctx["base"][0] - 0.4, m.ctx["base"][1] + 0.2) < 0.03

                    st = await bus_retry(
                        lambda: m.rpc(
                            api.MOVE_COMPARTMENT, api.MoveCompartment(compartment=2, bin=3)
                        )
                    )
                    assert st.positions[2] == 3

                    await until_served(lambda: m.rpc(api.GRIP, api.Grip(require_contact=False)))
                    arm = await b.call(
                        a.key("arm/rpc/move_j"), _move_j(READY_Q), api.MoveResult, timeout=20
                    )
                    down = [*arm.tcp_pose[:2], arm.tcp_pose[2] - 0.05, *arm.tcp_pose[3:]]
                    r = await m.move(down, speed=0.1)
                    assert abs(r.tcp_pose[2] - down[2]) < 0.005 and not r.contact
                    assert await m.contact_closed() is False  # the gripper/state topic
                    # a transfer to the other side of the base goes in joint space, to a pose
                    behind = [-down[0], -down[1], *down[2:]]
                    r = await m.transfer(behind, speed=2.0)
                    assert math.dist(r.tcp_pose[:3], behind[:3]) < 0.005
                    assert math.dist((await m.arm_tcp())[:3], behind[:3]) < 0.005
                    # a scan stop with no LiDAR running: the capture says so, in its own type
                    c = await m.rpc(api.CAPTURE, api.Capture(revolutions=1, timeout=0.3))
                    assert not c.found and c.clouds == 0 and "0 of 1" in c.reason
                    g = await m.rpc(api.RELEASE, api.Release())
                    assert not g.magnets
                    store.close()

    try:
        asyncio.run(main())
    finally:
        fake.stop()


def _move_j(q: list[float]) -> Any:
    from services.ugv_arm.messages import MoveJ

    return MoveJ(q=q)


def test_the_uav_table_is_what_the_flight_service_and_the_tracker_register() -> None:
    async def main() -> None:
        peer = PeerProcess(f"udpout://{MAV_HOST}:{MAV_PORT}", time_scale=3.0)
        starting = asyncio.create_task(asyncio.to_thread(peer.__enter__))
        try:
            async with node_pair(host=HOST, robot="uav") as (a, b):
                reg = Registrations(a)
                fence = [[-5.0, -5.0], [10.0, -5.0], [10.0, 10.0], [-5.0, 10.0]]
                flight = FlightConfig(mavlink=f"udpin://{MAV_HOST}:{MAV_PORT}", geofence=fence,
                                      altitude_floor=0.1, altitude_ceiling=6.0)  # fmt: skip
                async with (
                    running(FlightService, flight, a),
                    running(TrackerService, TrackerConfig(), a),
                ):
                    await starting
                    check_table(api.UAV_RPCS, api.UAV_TOPICS, reg, list(api.UAV_RPCS))
                    assert reg.topics[api.FLIGHT_TOPIC] is api.FlightState
                    assert reg.topics[api.TRACKS] is api.BrickTracks
                    assert api.GEOFENCE == SetpointRefused.__name__
                    assert api.NOT_REACHED == NotReached.__name__
                    # the wall topic is the UAV perception's (its service needs the cameras)
                    assert UavPerceptionConfig().wall_key == api.WALL
                    assert TrackerConfig().tracks_key == api.TRACKS
                    link = NodeLink(b, 10.0)
                    for _ in range(100):  # the autopilot's first telemetry takes a moment
                        st = await link.next_message(api.FLIGHT_TOPIC, api.FlightState, timeout=5.0)
                        assert st is not None
                        if st.landed_state != "UNKNOWN":
                            break
                    assert st.landed_state == "ON_GROUND"
                    r = await until_served(
                        lambda: link.call(api.MAGNET, api.MagnetGrip(on=False), api.FlightResult)
                    )
                    assert r.ok
        finally:
            await starting
            peer.__exit__(None, None, None)

    asyncio.run(main())


@pytest.mark.parametrize("robot", ["ugv", "uav"])
def test_the_testbed_serves_exactly_the_machines_table(robot: str) -> None:
    from fsm.uav import UavMissionConfig

    rpcs, topics = (
        (api.UGV_RPCS, api.UGV_TOPICS) if robot == "ugv" else (api.UAV_RPCS, api.UAV_TOPICS)
    )
    cfg = UgvMissionConfig() if robot == "ugv" else UavMissionConfig()

    async def main() -> None:
        async with node_pair(host=HOST, robot=robot) as (a, _):
            reg = Registrations(a)
            bed = Testbed(
                a, robot, NewWorld(seed=1, truth="", mission=msgspec.json.encode(cfg).decode())
            )
            bed.serve()
            task = a.spawn(bed.publish_topics())
            await asyncio.sleep(0.05)
            task.cancel()
            served = {k: v for k, v in reg.rpcs.items() if not k.startswith("testbed/")}
            assert served == {k: req for k, (req, _) in rpcs.items()}
            assert reg.topics == topics
            # and each world handler answers with the reply type of the table
            import typing

            for key, fn in bed.world.handlers().items():
                assert typing.get_type_hints(fn)["return"] is rpcs[key][1], key

    asyncio.run(main())
