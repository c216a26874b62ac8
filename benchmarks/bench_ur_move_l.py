"""moveL against the fake UR10e peer: wall time against the motion profile's own time, with
plain ur-rtde and through the async driver (the overhead of the RTDE round trips and the
driver's worker process). Last line: one JSON object."""

from __future__ import annotations

import argparse
import asyncio
import json
import statistics
import sys
import time

import rtde_control
import rtde_receive

from drivers.ur.driver import UrDriver
from drivers.ur.fake_arm import Profile
from drivers.ur.peer import FakeUrProcess

HOST = "127.0.0.28"
HOME = [0.0, -1.4, 1.5, -1.7, -1.57, 0.0]
MOVES = ((0.1, "100mm"), (0.001, "1mm"))
SPEED, ACCEL, REPEAT = 0.25, 1.2, 6


def targets(base: list[float], dist: float) -> list[list[float]]:
    """Back and forth along x: REPEAT moves of `dist` each."""
    out = []
    for i in range(REPEAT):
        p = list(base)
        p[0] += dist if i % 2 == 0 else 0.0
        out.append(p)
    return out


def plain_ur_rtde(res: dict[str, float]) -> list[float]:
    r = rtde_receive.RTDEReceiveInterface(HOST, 125.0)
    c = rtde_control.RTDEControlInterface(HOST, 125.0)
    try:
        c.moveJ(HOME, 1.05, 1.4)
        base = r.getActualTCPPose()
        for dist, label in MOVES:
            times = []
            for p in targets(base, dist):
                t = time.monotonic()
                if not c.moveL(p, SPEED, ACCEL):
                    raise RuntimeError("moveL refused by the fake controller")
                times.append(time.monotonic() - t)
            res[f"ur_rtde_move_l_{label}_s"] = statistics.median(times)
            res[f"ur_rtde_move_l_{label}_profile_s"] = Profile(dist, SPEED, ACCEL, 0).duration()
        c.stopScript()
    finally:
        c.disconnect()
        r.disconnect()
    return base


async def through_driver(res: dict[str, float], base: list[float]) -> None:
    async with UrDriver(HOST) as arm:
        await arm.move_j(HOME)
        for dist, label in MOVES:
            times = []
            for p in targets(base, dist):
                t = time.monotonic()
                await arm.move_l(p, SPEED, ACCEL)
                times.append(time.monotonic() - t)
            res[f"driver_move_l_{label}_s"] = statistics.median(times)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--json", action="store_true", help="progress to stderr, JSON last")
    ap.parse_args()
    print(f"moveL against the fake UR peer on {HOST} (time scale 1) ...", file=sys.stderr)
    fake = FakeUrProcess(HOST, time_scale=1.0).start()
    res: dict[str, float] = {}
    try:
        base = plain_ur_rtde(res)
        asyncio.run(through_driver(res, base))
    finally:
        fake.stop()
    print(json.dumps({k: round(v, 4) for k, v in res.items()}))


if __name__ == "__main__":
    main()
