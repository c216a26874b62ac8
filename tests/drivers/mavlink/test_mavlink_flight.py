"""The real mavsdk client against the autopilot peer in its own process, over UDP loopback."""

from __future__ import annotations

import asyncio
import math
import time
from collections.abc import Awaitable, Callable

import pytest
from mavsdk.asyncio.plugins.mission_raw import MissionItem, MissionRawAsync

from drivers.mavlink.driver import AutopilotNotFound, FlightCommandError, FlightDriver
from drivers.mavlink.peer_process import PeerProcess

pytestmark = pytest.mark.timeout(60)
HOST = "127.0.0.42"
FENCE = [(-10.0, -10.0), (10.0, -10.0), (10.0, 10.0), (-10.0, 10.0)]


async def until(cond: Callable[[], bool], timeout: float, what: str) -> float:
    t0 = time.monotonic()
    while not cond():
        if time.monotonic() - t0 > timeout:
            raise AssertionError(f"timed out after {timeout} s waiting for {what}")
        await asyncio.sleep(0.01)
    return time.monotonic() - t0


def flight(
    port: int,
    body: Callable[[PeerProcess, FlightDriver], Awaitable[None]],
    *,
    time_scale: float = 1.0,
    airborne: bool = True,
) -> None:
    """Start a peer, connect the driver, optionally take off and enter offboard, run `body`."""

    async def main() -> None:
        d = FlightDriver(f"udpin://{HOST}:{port}", connect_timeout=15.0)
        # Listen first, then start the peer: its first heartbeat connects us at once.
        connecting = asyncio.create_task(d.connect())
        await asyncio.sleep(0.05)
        peer = PeerProcess(f"udpout://{HOST}:{port}", time_scale=time_scale)
        await asyncio.to_thread(peer.__enter__)
        try:
            await connecting
            await d.wait_position()
            if airborne:
                await d.upload_geofence(FENCE, floor=0.1, ceiling=8.0)
                await d.arm()
                await d.takeoff(2.5)
                await until(lambda: abs(d.state.position[2] + 2.5) < 0.1, 15, "takeoff altitude")
                await d.start_offboard(0.0, 0.0, -2.5, 0.0)  # acked: the peer is in offboard
            await body(peer, d)
        finally:
            connecting.cancel()
            await d.close()
            peer.close()

    asyncio.run(main())


def dist(a: tuple[float, ...], b: tuple[float, ...]) -> float:
    return math.dist(a, b)


def test_connect_arm_takeoff_square_and_land_with_corner_error_below_20cm():
    errors: list[float] = []

    async def body(peer: PeerProcess, d: FlightDriver) -> None:
        assert d.state.position[2] == pytest.approx(-2.5, abs=0.15)  # the 2.5 m default
        for corner in [(3.0, 0.0), (3.0, 3.0), (0.0, 3.0), (0.0, 0.0)]:
            target = (*corner, -2.5)
            await d.set_setpoint(*target, 0.0)
            await until(lambda t=target: dist(d.state.position, t) < 0.5, 10, f"near {corner}")
            await until(lambda: math.hypot(*d.state.velocity) < 0.05, 10, f"settled at {corner}")
            errors.append(dist(d.state.position, target))
        await d.land()
        await until(lambda: not d.state.armed, 15, "landed and disarmed")
        await until(lambda: d.state.landed_state == "ON_GROUND", 2, "landed state")
        assert d.state.position[2] == pytest.approx(0.0, abs=0.05)
        assert d.state.battery_percent < 100.0

    flight(14620, body, time_scale=3.0)
    assert len(errors) == 4 and max(errors) < 0.2, errors


def test_peer_ignores_fence_breaches_and_refused_modes_give_typed_errors():
    async def body(peer: PeerProcess, d: FlightDriver) -> None:
        assert peer.stats()["fence_polygons"] == 1
        await d.set_setpoint(25.0, 0.0, -2.5, 0.0)  # 15 m past the fence (driver has no guard)
        await d.set_setpoint(0.0, 0.0, -9.0, 0.0)  # above the 8 m ceiling parameter
        await asyncio.sleep(0.3)
        s = peer.stats()
        assert s["setpoints_outside_fence"] >= 2  # the peer's own second line counted them
        assert abs(s["position"][0]) < 0.3 and s["position"][2] > -3.0  # and did not fly there
        # a mission upload lands beside the fence, not over it (MissionRawServer routing)
        wps = [
            MissionItem(
                i,
                6,
                16,
                int(i == 0),
                1,
                0,
                0,
                0,
                math.nan,
                int(24.419e7) + 100 * i,
                int(54.435e7),
                2.5,
                0,
            )
            for i in range(3)
        ]
        mark = peer.mark()
        await MissionRawAsync(d.system).upload_mission(wps)
        peer.wait_event(lambda e: e.get("event") == "mission", 3.0, since=mark)
        s = peer.stats()
        assert s["fence_polygons"] == 1 and s["mission_items"] == 3
        mark = peer.mark()
        await d.upload_geofence(FENCE, floor=0.1, ceiling=8.0)  # and the fence beside the mission
        peer.wait_event(lambda e: e.get("event") == "fence", 3.0, since=mark)
        s = peer.stats()
        assert s["fence_polygons"] == 1 and s["mission_items"] == 3
        peer.control({"cmd": "refuse_mode", "modes": ["HOLD"]})
        with pytest.raises(FlightCommandError, match="hold failed: COMMAND_DENIED"):
            await d.hold()
        peer.control({"cmd": "refuse_mode", "modes": []})
        await d.hold()
        await until(lambda: d.state.flight_mode == "HOLD", 2, "hold mode")
        await d.land()
        await until(lambda: d.state.flight_mode == "LAND", 2, "land mode")

    flight(14621, body, time_scale=3.0)


def test_link_loss_peer_holds_within_1s_driver_reports_it_then_peer_lands_after_the_set_time():
    links: list[tuple[bool, float]] = []

    async def body(peer: PeerProcess, d: FlightDriver) -> None:
        await d.set_param("BW_FS_LAND_T", 1.0)  # hold 1 s without a link, then land
        d.on_link = lambda up: links.append((up, time.monotonic()))
        mark = peer.mark()
        cut = peer.control({"cmd": "link", "up": False})["t"]
        hold = peer.wait_event(lambda e: e.get("event") == "failsafe", 3.0, since=mark)
        await until(lambda: bool(links), 3.0, "driver link-lost report")
        print(
            f"link cut -> peer hold {hold['t'] - cut:.3f} s, driver report {links[0][1] - cut:.3f} s"
        )
        assert hold["action"] == "hold" and hold["t"] - cut < 1.0
        assert links[0][0] is False and links[0][1] - cut < 1.0
        assert d.state.flight_mode == "UNKNOWN"  # no heartbeat, no claim about the mode
        land = peer.wait_event(lambda e: e.get("action") == "land", 3.0, since=mark)
        assert 0.9 < land["t"] - hold["t"] < 1.3
        peer.control({"cmd": "link", "up": True})
        await until(lambda: len(links) >= 2, 3.0, "driver link-back report")
        assert links[1][0] is True
        await until(lambda: d.state.flight_mode == "LAND", 2.0, "LAND in the 1 Hz heartbeat")

    flight(14623, body, time_scale=1.0)


def test_wind_burst_is_rejected_in_offboard_hover():
    track: list[tuple[float, float, float]] = []

    async def body(peer: PeerProcess, d: FlightDriver) -> None:
        await until(lambda: math.hypot(*d.state.velocity) < 0.05, 5, "settled hover")
        peer.control({"cmd": "wind", "accel": [0.0, 4.0, 0.0], "duration": 0.6})
        t0 = time.monotonic()
        while time.monotonic() - t0 < 2.0:  # 6 s of sim time
            track.append(d.state.position)
            await asyncio.sleep(0.02)

    flight(14624, body, time_scale=3.0)
    peak = max(abs(p[1]) for p in track)
    assert peak > 0.1, "the burst did not move the vehicle; the test would prove nothing"
    assert dist(track[-1], (0.0, 0.0, -2.5)) < 0.2


def test_gripper_switch_closes_on_a_patch_and_the_magnet_grasps_the_brick():
    async def body(peer: PeerProcess, d: FlightDriver) -> None:
        peer.control({"cmd": "bricks", "patches": [[7, 1.0, 0.0, 0.2]]})
        await d.set_setpoint(1.0, 0.0, -1.0, 0.0)
        await until(lambda: dist(d.state.position, (1.0, 0.0, -1.0)) < 0.05, 10, "above brick")
        assert not d.state.grasp_switch
        await d.grip(True)
        await d.set_setpoint(1.0, 0.0, -0.1, 0.0)  # push the plate onto the patch
        await until(lambda: d.state.grasp_switch, 10, "grasp switch")
        peer.wait_event(lambda e: e.get("event") == "grasped" and e["brick_id"] == 7, 3.0)
        await d.set_setpoint(1.0, 0.0, -2.0, 0.0)
        await until(lambda: d.state.position[2] < -1.5, 10, "lifted")
        assert d.state.grasp_switch and d.state.magnet

    flight(14625, body, time_scale=3.0)


def test_no_autopilot_on_the_link_is_a_clear_error_within_the_timeout():
    async def main() -> None:
        d = FlightDriver(f"udpin://{HOST}:14629", connect_timeout=1.0)
        t0 = time.monotonic()
        with pytest.raises(AutopilotNotFound, match=f"udpin://{HOST}:14629 within 1 s"):
            await d.connect()
        assert time.monotonic() - t0 < 3.0
        await d.close()

    asyncio.run(main())
