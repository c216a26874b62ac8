"""10,000 randomised setpoints through the safety layer: none outside the fence reaches the peer.

The peer (its own process, real MAVSDK server plugins) counts every SET_POSITION_TARGET it
receives and checks each against the fence the driver uploaded, so the count is taken on
the far side of the link, not by the layer under test.
"""

from __future__ import annotations

import asyncio
import logging
import time

import numpy as np
import pytest

from drivers.mavlink.driver import FlightDriver
from drivers.mavlink.peer_process import PeerProcess
from services.uav_flight.geofence import Geofence, SetpointGuard
from services.uav_flight.safety import SafeFlight

pytestmark = pytest.mark.timeout(90)
HOST, PORT = "127.0.0.44", 14640
# Concave on purpose: the union of two rectangles, so insideness is known by construction.
L_SHAPE = [(-4, -4), (12, -4), (12, 4), (4, 4), (4, 12), (-4, 12)]
FLOOR, CEILING = 0.5, 6.0
EDGES_N, EDGES_E = (-4, 4, 12), (-4, 4, 12)


def inside(n: float, e: float, alt: float) -> bool:
    in_l = (-4 < n < 12 and -4 < e < 4) or (-4 < n < 4 and -4 < e < 12)
    return in_l and FLOOR <= alt <= CEILING


def random_setpoints(count: int, seed: int) -> np.ndarray:
    """Points around the fence, none within 5 cm of an edge: MAVLink fence vertices are
    quantised to 1e-7 deg (about 1 cm), so the peer's own check is blurred that close."""
    rng = np.random.default_rng(seed)
    out = []
    while len(out) < count:
        n, e, alt = rng.uniform([-6, -6, 0.0], [14, 14, 7.0])
        if min(abs(n - v) for v in EDGES_N) < 0.05 or min(abs(e - v) for v in EDGES_E) < 0.05:
            continue
        if min(abs(alt - FLOOR), abs(alt - CEILING)) < 0.01:
            continue
        out.append((n, e, alt))
    return np.array(out)


def test_ten_thousand_random_setpoints_none_outside_the_fence_reach_the_peer():
    points = random_setpoints(10_000, seed=2026)
    expected_outside = sum(not inside(*p) for p in points)
    assert 4000 < expected_outside < 8000  # both kinds are well represented

    async def main() -> tuple[dict, SetpointGuard, float]:
        driver = FlightDriver(f"udpin://{HOST}:{PORT}", connect_timeout=15.0)
        connecting = asyncio.create_task(driver.connect())  # listen first, then start the peer
        await asyncio.sleep(0.05)
        with PeerProcess(f"udpout://{HOST}:{PORT}", time_scale=4.0) as peer:
            try:
                await connecting
                await driver.wait_position()
                guard = SetpointGuard(Geofence(L_SHAPE, FLOOR, CEILING), check_path=True)
                safe = SafeFlight(driver, guard, logging.getLogger("test.safety"))
                await safe.upload_fence()
                await driver.arm()
                await driver.takeoff(2.5)
                t0 = time.monotonic()
                while abs(driver.state.position[2] + 2.5) > 0.1:
                    assert time.monotonic() - t0 < 15, "takeoff did not finish"
                    await asyncio.sleep(0.02)
                await safe.start_offboard(0.0, 0.0, 2.5, 0.0)
                before = peer.stats()
                t0 = time.monotonic()
                for n, e, alt in points:
                    await safe.offer(float(n), float(e), float(alt), 0.0)
                elapsed = time.monotonic() - t0
                await asyncio.sleep(0.5)  # let the last datagrams land
                after = peer.stats()
            finally:
                connecting.cancel()
                await driver.close()
        delta = {k: after[k] - before[k] for k in ("setpoints", "setpoints_outside_fence")}
        return delta, guard, elapsed

    delta, guard, elapsed = asyncio.run(main())
    print(
        "setpoints:",
        delta,
        "accepted",
        guard.accepted,
        "refused",
        dict(guard.refused),
        f"{elapsed:.2f} s",
    )
    assert guard.accepted + guard.refused_total == 10_000 + 1  # + the offboard start point
    # every point outside by construction was refused; path checks refuse some inside ones too
    assert guard.refused_total >= expected_outside
    assert (
        guard.refused["outside polygon"]
        + guard.refused["above ceiling"]
        + guard.refused["below floor"]
        == expected_outside
    )
    assert delta["setpoints_outside_fence"] == 0
    # the peer really received the stream (MAVSDK also repeats the last one at 20 Hz)
    assert delta["setpoints"] >= 0.9 * (guard.accepted - 1), (delta, guard.accepted, elapsed)
