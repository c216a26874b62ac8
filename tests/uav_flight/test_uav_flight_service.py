"""The flight service over real Zenoh sessions, flying the autopilot peer in its own process."""

from __future__ import annotations

import asyncio
import time

import pytest

from drivers.mavlink.peer_process import PeerProcess
from runtime import Policy, RemoteError
from runtime.foxglove import FrameTransform
from runtime.testing import node_pair, running
from services.uav_flight.config import FlightConfig
from services.uav_flight.messages import (
    DescendTo,
    Empty,
    FlightResult,
    FlightState,
    Goto,
    Grip,
    SafetyStats,
    Takeoff,
)
from services.uav_flight.service import FlightService

pytestmark = pytest.mark.timeout(90)
HOST, PORT = "127.0.0.45", 14650
FENCE = [[-5.0, -5.0], [10.0, -5.0], [10.0, 10.0], [-5.0, 10.0]]


def config() -> FlightConfig:
    return FlightConfig(
        mavlink=f"udpin://{HOST}:{PORT}",
        geofence=FENCE,
        altitude_floor=0.1,
        altitude_ceiling=6.0,
        descent_rate=0.5,
        failsafe_land_after=30.0,
    )


def test_service_flies_guards_descends_in_the_cone_and_fails_safe_on_link_loss():
    async def main() -> None:
        peer = PeerProcess(f"udpout://{HOST}:{PORT}", time_scale=3.0)
        # Start the peer while the service listens: its first heartbeat connects at once.
        starting = asyncio.create_task(asyncio.to_thread(peer.__enter__))
        try:
            async with node_pair(robot="uav") as (a, b):
                async with running(FlightService, config(), a):
                    await starting
                    state = b.subscribe(
                        b.key("uav_flight", "state"),
                        FlightState,
                        maxsize=1,
                        policy=Policy.KEEP_LATEST,
                    )
                    safety = b.subscribe(
                        b.key("uav_flight", "safety"),
                        SafetyStats,
                        maxsize=1,
                        policy=Policy.KEEP_LATEST,
                    )

                    tf_sub = b.subscribe(
                        b.key("uav_flight", "tf"),
                        FrameTransform,
                        maxsize=1,
                        policy=Policy.KEEP_LATEST,
                    )

                    async def until(pred, timeout: float = 3.0) -> FlightState:
                        deadline = time.monotonic() + timeout
                        while time.monotonic() < deadline:
                            s = await state.recv(timeout=timeout)
                            if pred(s):
                                return s
                        raise AssertionError(f"state never matched: {s}")

                    async def call(method: str, req, timeout: float = 30.0) -> FlightResult:
                        return await b.call(
                            b.key("uav_flight", "rpc", method), req, FlightResult, timeout=timeout
                        )

                    r = await call("takeoff", Takeoff())
                    assert r.altitude == pytest.approx(2.5, abs=0.15) and r.flight_mode == "HOLD"
                    await until(lambda s: s.offboard and s.armed and s.link_up)

                    # a goto into the net is refused before it leaves, and counted
                    with pytest.raises(RemoteError, match="outside polygon"):
                        await call("goto", Goto(north=25.0, east=0.0, altitude=2.5))
                    with pytest.raises(RemoteError, match="above ceiling"):
                        await call("goto", Goto(north=0.0, east=0.0, altitude=7.0))
                    deadline = time.monotonic() + 2.0
                    while (stats := await safety.recv(timeout=2.0)).refused < 2:
                        assert time.monotonic() < deadline
                    assert stats.refused_by_reason["outside polygon"] >= 1
                    assert peer.stats()["setpoints_outside_fence"] == 0

                    # the setpoint stream reaches the autopilot at >= 20 Hz
                    n0, t0 = peer.stats()["setpoints"], time.monotonic()
                    r = await call("goto", Goto(north=2.0, east=1.0, altitude=1.0))
                    rate = (peer.stats()["setpoints"] - n0) / (time.monotonic() - t0)
                    print(f"setpoints at the peer during goto: {rate:.1f} Hz")
                    assert rate >= 20.0, rate
                    assert abs(r.north - 2.0) < 0.2 and abs(r.altitude - 1.0) < 0.2
                    # the body pose for perception: arena frame (x east, y north, z up)
                    tf = await tf_sub.recv(timeout=2.0)
                    s_now = await state.recv(timeout=2.0)
                    assert (tf.parent_frame_id, tf.child_frame_id) == ("arena", "uav_body")
                    assert tf.translation.x == pytest.approx(s_now.east, abs=0.1)
                    assert tf.translation.y == pytest.approx(s_now.north, abs=0.1)
                    assert tf.translation.z == pytest.approx(s_now.altitude, abs=0.1)

                    # grasp: magnet on, descend through the cone onto the patch, switch closes
                    peer.control({"cmd": "bricks", "patches": [[4, 2.0, 1.0, 0.2]]})
                    await call("grip", Grip(on=True))
                    r = await call("descend_to", DescendTo(north=2.0, east=1.0, altitude=0.16))
                    assert r.altitude == pytest.approx(0.16, abs=0.03)
                    peer.wait_event(lambda e: e.get("event") == "grasped", timeout=3.0)
                    await call("goto", Goto(north=2.0, east=1.0, altitude=1.5))
                    await until(lambda s: s.grasp_switch and s.magnet and s.altitude > 1.3)

                    # link loss -> failsafe within 1 s; latched until cleared after reconnect
                    cut = peer.control({"cmd": "link", "up": False})["t"]
                    await until(lambda s: s.failsafe, timeout=2.0)
                    print(f"link cut -> service failsafe state {time.monotonic() - cut:.3f} s")
                    assert time.monotonic() - cut < 1.0
                    peer.wait_event(lambda e: e.get("event") == "failsafe", timeout=2.0)
                    with pytest.raises(RemoteError, match="failsafe active"):
                        await call("goto", Goto(north=0.0, east=0.0, altitude=2.0))
                    peer.control({"cmd": "link", "up": True})
                    s = await until(lambda s: s.link_up and s.flight_mode == "HOLD", timeout=3.0)
                    assert s.failsafe  # still latched: the mission decides
                    r = await call("clear_failsafe", Empty())
                    assert "HOLD" in r.message
                    await call("land", Empty())
        finally:
            await asyncio.gather(starting, return_exceptions=True)
            peer.close()

    asyncio.run(main())
