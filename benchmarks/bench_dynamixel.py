"""Four-servo GroupSyncRead of Present Position with the real dynamixel-sdk against the servo
emulator on a pty: the emulator on a thread of this process, and as its own process
(`brickwork peer dynamixel`). Plain call and through the driver's async API.
Last line: one JSON object (milliseconds)."""

from __future__ import annotations

import argparse
import asyncio
import json
import subprocess
import sys
import time

from drivers.dynamixel.driver import AsyncBus, Bus, ServoSpec
from drivers.dynamixel.emulator import UGV_SERVOS, EmulatedBus

STEERING = [1, 2, 3, 4]


def _q(xs: list[float], p: float) -> float:
    return round(sorted(xs)[int(p * (len(xs) - 1))], 3)


def measure(path: str, n: int) -> dict[str, float]:
    bus = Bus(path, [ServoSpec(i, m) for i, m in UGV_SERVOS])
    bus.open()
    try:
        for _ in range(20):  # warm-up
            bus.sync_read_present(STEERING)
        plain = []
        for _ in range(n):
            t = time.perf_counter()
            bus.sync_read_present(STEERING)
            plain.append((time.perf_counter() - t) * 1e3)

        async def through_async() -> list[float]:
            ab = AsyncBus(bus)
            out = []
            for _ in range(n):
                t = time.perf_counter()
                await ab.call(bus.sync_read_present, STEERING)
                out.append((time.perf_counter() - t) * 1e3)
            ab._pool.shutdown()
            return out

        asy = asyncio.run(through_async())
    finally:
        bus.close()
    return {
        "p50": _q(plain, 0.5),
        "p95": _q(plain, 0.95),
        "max": round(max(plain), 3),
        "async_p50": _q(asy, 0.5),
        "async_p95": _q(asy, 0.95),
        "retried": bus.retried,
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--json", action="store_true", help="progress to stderr, JSON last")
    ap.add_argument("-n", type=int, default=500, help="reads per case")
    args = ap.parse_args()
    print("sync read of 4 servos, emulator on a thread ...", file=sys.stderr)
    with EmulatedBus(UGV_SERVOS) as emu:
        thread = measure(emu.path, args.n)
    print("sync read of 4 servos, emulator in its own process ...", file=sys.stderr)
    proc = subprocess.Popen(
        [sys.executable, "-m", "drivers.dynamixel.cli"], stdout=subprocess.PIPE, text=True
    )
    try:
        path = proc.stdout.readline().split()[1]
        own = measure(path, args.n)
    finally:
        proc.terminate()
        proc.wait(10)
    print(
        json.dumps(
            {
                "sync_read_4_ms_thread_peer": thread,
                "sync_read_4_ms_process_peer": own,
                "sync_read_4_p50_ms": own["p50"],
            }
        )
    )


if __name__ == "__main__":
    main()
