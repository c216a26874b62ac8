"""Raw zenoh-python (callback subscriber) against the runtime (typed publisher -> async
subscription), same session settings, for 100-byte and 1 MB payloads.

Throughput: a publisher in its own spawned process sends N messages as fast as it can (congestion
control BLOCK); the receiving process counts them (raw: in the Zenoh callback; runtime: through
the async subscription, decoded). Latency: one message at a time between two sessions of one
process, put to receipt.

Same settings: both sides run with the allocator setting `Node.open` makes
(`runtime.memory.tune_malloc`, a process setting, not a Zenoh one); `--no-tune-raw` leaves
the raw processes on glibc's defaults.

Last line: one JSON object with raw_/rt_ msgs/s and median latency for both sizes.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import multiprocessing as mp
import statistics
import sys
import threading
import time

import zenoh

from runtime import Message, Node, Policy
from runtime.foxglove import Payload
from runtime.memory import tune_malloc
from runtime.node import zenoh_config
from runtime.testing import free_tcp_endpoint, loopback_config


class Blob(Message):
    __schema__ = "bench.Blob"
    seq: int
    t: float
    data: Payload  # zero-copy on receive, as the Foxglove clouds and images


def _log(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def _publisher(ep: str, size: int, n: int, typed: bool, ready, go, tune: bool) -> None:  # noqa: ANN001
    """Runs in its own (spawned) process, so the receiving side is measured alone."""
    if typed:
        asyncio.run(_typed_publisher(ep, size, n, ready, go))
        return
    if tune:
        tune_malloc()
    s = zenoh.open(zenoh_config(loopback_config(connect=[ep])))
    try:
        pub = s.declare_publisher("bench/tp", congestion_control=zenoh.CongestionControl.BLOCK)
        payload = bytes(size)
        ready.set()
        go.wait()
        for _ in range(n):
            pub.put(payload)
        time.sleep(0.5)
    finally:
        s.close()


async def _typed_publisher(ep: str, size: int, n: int, ready, go) -> None:  # noqa: ANN001
    async with Node.open(loopback_config(connect=[ep]), name="pub") as node:
        pub = node.publisher("bench/tp", Blob, block=True)
        payload = bytes(size)
        ready.set()
        await asyncio.to_thread(go.wait)
        for i in range(n):
            pub.put(Blob(seq=i, t=0.0, data=payload))
        await asyncio.sleep(0.5)


TUNE_RAW = True  # main() sets it from --no-tune-raw


def _spawn_publisher(ep: str, size: int, n: int, typed: bool):  # noqa: ANN202
    ctx = mp.get_context("spawn")
    ready, go = ctx.Event(), ctx.Event()
    proc = ctx.Process(target=_publisher, args=(ep, size, n, typed, ready, go, TUNE_RAW))
    proc.start()
    if not ready.wait(60):
        raise RuntimeError("publisher process did not start")
    return proc, go


def raw_throughput(size: int, n: int) -> float:
    ep = free_tcp_endpoint()
    b = zenoh.open(zenoh_config(loopback_config(listen=[ep])))
    try:
        done = threading.Event()
        count = [0, 0.0]

        def cb(sample: zenoh.Sample) -> None:
            sample.payload.to_bytes()
            count[0] += 1
            if count[0] == 1:
                count[1] = time.perf_counter()
            if count[0] == n:
                done.set()

        sub = b.declare_subscriber("bench/tp", cb)
        proc, go = _spawn_publisher(ep, size, n, typed=False)
        time.sleep(0.5)
        go.set()
        done.wait(120)
        rate = (count[0] - 1) / (time.perf_counter() - count[1])
        proc.join(30)
        sub.undeclare()
        return rate
    finally:
        b.close()


async def rt_throughput(size: int, n: int) -> float:
    ep = free_tcp_endpoint()
    async with Node.open(loopback_config(listen=[ep]), name="sub") as b:
        sub = b.subscribe("bench/tp", Blob, maxsize=4096, policy=Policy.BLOCK)
        proc, go = _spawn_publisher(ep, size, n, typed=True)
        await asyncio.sleep(0.5)
        go.set()
        await sub.recv(timeout=60)
        t0 = time.perf_counter()
        got = 1
        while got < n:
            await sub.recv(timeout=60)
            got += 1
        rate = (n - 1) / (time.perf_counter() - t0)
        await asyncio.to_thread(proc.join, 30)
        return rate


def raw_latency(size: int, n: int) -> list[float]:
    ep = free_tcp_endpoint()
    a = zenoh.open(zenoh_config(loopback_config(listen=[ep])))
    b = zenoh.open(zenoh_config(loopback_config(connect=[ep])))
    try:
        got = threading.Event()
        stamp = [0.0]

        def cb(sample: zenoh.Sample) -> None:
            sample.payload.to_bytes()
            stamp[0] = time.perf_counter()
            got.set()

        sub = b.declare_subscriber("bench/rawlat", cb)
        time.sleep(0.3)
        pub = a.declare_publisher("bench/rawlat", express=True)
        payload = bytes(size)
        lat = []
        for _ in range(n):
            got.clear()
            t0 = time.perf_counter()
            pub.put(payload)
            got.wait(5)
            lat.append((stamp[0] - t0) * 1e6)
        sub.undeclare()
        return lat
    finally:
        b.close()
        a.close()


async def rt_latency(size: int, n: int) -> list[float]:
    ep = free_tcp_endpoint()
    async with (
        Node.open(loopback_config(listen=[ep]), name="pub") as a,
        Node.open(loopback_config(connect=[ep]), name="sub") as b,
    ):
        sub = b.subscribe("bench/rtlat", Blob, maxsize=16)
        await asyncio.sleep(0.3)
        pub = a.publisher("bench/rtlat", Blob, express=True)
        payload = bytes(size)
        lat = []
        for i in range(n):
            t0 = time.perf_counter()
            pub.put(Blob(seq=i, t=t0, data=payload))
            await sub.recv(timeout=5)
            lat.append((time.perf_counter() - t0) * 1e6)
        return lat


def p(values: list[float], q: float) -> float:
    s = sorted(values)
    return s[min(len(s) - 1, int(q * len(s)))]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--json", action="store_true", help="print only the JSON line on stdout")
    ap.add_argument("--n-small", type=int, default=200_000)
    ap.add_argument("--n-large", type=int, default=2_000)
    ap.add_argument("--n-lat", type=int, default=2_000)
    ap.add_argument("--repeat", type=int, default=3, help="best of N for throughput")
    ap.add_argument("--no-tune-raw", action="store_true", help="raw processes on glibc defaults")
    args = ap.parse_args()
    global TUNE_RAW
    TUNE_RAW = not args.no_tune_raw
    if TUNE_RAW:
        tune_malloc()  # this process hosts the raw subscribers as well as the runtime's
    out: dict[str, float] = {}
    for label, size, n in (("100B", 100, args.n_small), ("1MB", 1_000_000, args.n_large)):
        raw = rt = 0.0
        for _ in range(args.repeat):  # interleaved, so both see the same machine load
            raw = max(raw, raw_throughput(size, n))
            rt = max(rt, asyncio.run(rt_throughput(size, n)))
        _log(f"{label}: raw {raw:,.0f} msg/s, runtime {rt:,.0f} msg/s (ratio {rt / raw:.2f})")
        rl = raw_latency(size, args.n_lat)
        tl = asyncio.run(rt_latency(size, args.n_lat))
        _log(
            f"{label}: latency p50 raw {statistics.median(rl):.0f} us, runtime "
            f"{statistics.median(tl):.0f} us; p99 raw {p(rl, 0.99):.0f} us, runtime {p(tl, 0.99):.0f} us"
        )
        out[f"raw_{label}_msgs_s"] = round(raw)
        out[f"rt_{label}_msgs_s"] = round(rt)
        out[f"raw_{label}_p50_us"] = round(statistics.median(rl), 1)
        out[f"rt_{label}_p50_us"] = round(statistics.median(tl), 1)
        out[f"raw_{label}_p99_us"] = round(p(rl, 0.99), 1)
        out[f"rt_{label}_p99_us"] = round(p(tl, 0.99), 1)
    out["rt_raw_ratio_100B"] = round(out["rt_100B_msgs_s"] / out["raw_100B_msgs_s"], 3)
    out["rt_raw_ratio_1MB"] = round(out["rt_1MB_msgs_s"] / out["raw_1MB_msgs_s"], 3)
    print(json.dumps(out))


if __name__ == "__main__":
    main()
