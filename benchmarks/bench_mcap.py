"""Recorder and player throughput on a synthetic 60 s UGV+UAV session.

Session: one 0.5 MB point cloud at 10 Hz, three 150 KB JPEG images at 30 Hz, 20 small messages
at 50 Hz, published over Zenoh by a separate process.
(a) record_MBps: the recorder's throughput (MB of MCAP message data written per second) when the
    session is published as fast as possible, against raw_writer_MBps: the plain mcap Writer
    writing the same message bytes from memory with the same compression, in the same run;
(b) dropped: messages lost when the session is published at its real rate;
(c) replay_x_realtime: `play --max` speed as a multiple of real time, into a live subscriber
    in another process.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import zenoh
from mcap.writer import CompressionType, Writer

from runtime import Message
from runtime.foxglove import CompressedImage, PointCloud
from runtime.messages import Time, encode, msgpack_to_json
from runtime.node import zenoh_config
from runtime.recording.player import Player, PlayOptions
from runtime.recording.recorder import Recorder
from runtime.testing import free_tcp_endpoint, loopback_config


class Telemetry(Message):
    __schema__ = "bench.Telemetry"
    seq: int
    name: str
    values: list[float]


def _log(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def session_messages(seconds: float):
    """Yield (t, key, encoding, payload) of the synthetic session in time order."""
    rng = np.random.default_rng(2020)
    clouds = [rng.random(125_000, dtype=np.float32) for _ in range(3)]
    jpegs = [rng.integers(0, 256, 150_000, dtype=np.uint8).tobytes() for _ in range(3)]
    cloud_msgs = [
        encode(
            PointCloud(timestamp=Time(sec=i), frame_id="lidar", point_stride=16, data=c.tobytes())
        )
        for i, c in enumerate(clouds)
    ]
    img_msgs = [
        encode(CompressedImage(timestamp=Time(sec=i), frame_id="cam", data=j, format="jpeg"))
        for i, j in enumerate(jpegs)
    ]
    small = [encode(Telemetry(seq=i, name=f"sensor{i}", values=[0.1 * i] * 8)) for i in range(20)]
    enc_pc = f"application/msgpack;{PointCloud.__schema__}"
    enc_img = f"application/msgpack;{CompressedImage.__schema__}"
    enc_t = f"application/msgpack;{Telemetry.__schema__}"
    events = []
    for k in range(int(seconds * 10)):
        events.append((k / 10, "bw/ugv/lidar/points", enc_pc, cloud_msgs[k % 3]))
    for cam in range(3):
        for k in range(int(seconds * 30)):
            events.append(
                (
                    k / 30 + cam * 1e-4,
                    f"bw/uav/camera_{cam}/image",
                    enc_img,
                    img_msgs[(k + cam) % 3],
                )
            )
    for s in range(20):
        for k in range(int(seconds * 50)):
            events.append((k / 50 + s * 1e-5, f"bw/ugv/telemetry/s{s}", enc_t, small[s]))
    events.sort(key=lambda e: e[0])
    return events


def publisher(
    ep: str, seconds: float, real_time: bool, ready: mp.Event, go: mp.Event, count: mp.Value
) -> None:
    s = zenoh.open(zenoh_config(loopback_config(connect=[ep])))
    try:
        events = session_messages(seconds)
        cc = zenoh.CongestionControl.DROP if real_time else zenoh.CongestionControl.BLOCK
        pubs = {}
        encs = {}
        for _, key, enc, _ in events:
            if key not in pubs:
                pubs[key] = s.declare_publisher(key, congestion_control=cc)
                encs[key] = zenoh.Encoding(enc)
        ready.set()
        go.wait()
        t0 = time.monotonic()
        n = 0
        for t, key, _, payload in events:
            if real_time:
                d = t0 + t - time.monotonic()
                if d > 0:
                    time.sleep(d)
            pubs[key].put(payload, encoding=encs[key])
            n += 1
        count.value = n
        time.sleep(0.5)
    finally:
        s.close()


def run_recording(path: Path, seconds: float, real_time: bool) -> tuple[float, int, int, int]:
    ep = free_tcp_endpoint()
    s = zenoh.open(zenoh_config(loopback_config(listen=[ep])))
    ctx = mp.get_context("spawn")
    ready, go, count = ctx.Event(), ctx.Event(), ctx.Value("l", 0)
    proc = ctx.Process(target=publisher, args=(ep, seconds, real_time, ready, go, count))
    proc.start()
    try:
        rec = Recorder(s, path, ["bw/**"])
        rec.start()
        if not ready.wait(60):
            raise RuntimeError("publisher did not start")
        time.sleep(0.5)
        go.set()
        while rec.stats.received == 0:
            time.sleep(0.001)
        t0 = time.monotonic()
        proc.join(seconds * 3 + 120)
        stats = rec.stop()
        elapsed = time.monotonic() - t0 - 0.5  # the publisher lingers 0.5 s after its last put
        sent = count.value
    finally:
        s.close()
    return stats.bytes_out / 1e6 / elapsed, sent, stats.written, stats.dropped


def raw_writer_mbps(path: Path, seconds: float) -> float:
    events = [(key, int(t * 1e9), msgpack_to_json(p)) for t, key, _, p in session_messages(seconds)]
    cache: dict[int, bytes] = {}
    data = []
    for key, t, j in events:  # same JSON bytes, shared like the recorder's input
        data.append((key, t, cache.setdefault(hash(j), j)))
    total = sum(len(d) for _, _, d in data)
    t0 = time.monotonic()
    with path.open("wb") as f:
        w = Writer(f, chunk_size=4 << 20, compression=CompressionType.ZSTD)
        w.start()
        sid = w.register_schema("x", "jsonschema", b"{}")
        chans: dict[str, int] = {}
        for i, (key, t, d) in enumerate(data):
            cid = chans.get(key)
            if cid is None:
                cid = chans[key] = w.register_channel(key, "json", sid)
            w.add_message(cid, t, d, t, i)
        w.finish()
    return total / 1e6 / (time.monotonic() - t0)


def _subscriber(ep: str, ready, total) -> None:  # noqa: ANN001
    """A live subscriber in its own process (as perception would be at the desk)."""
    s = zenoh.open(zenoh_config(loopback_config(listen=[ep])))
    count = [0]
    sub = s.declare_subscriber("bw/**", lambda _s: count.__setitem__(0, count[0] + 1))
    ready.set()
    try:
        while total.value >= 0:  # the parent sets -1 to stop
            time.sleep(0.05)
        total.value = count[0]
    finally:
        sub.undeclare()
        s.close()


def replay_speed(path: Path) -> tuple[float, int]:
    ep = free_tcp_endpoint()
    ctx = mp.get_context("spawn")
    ready, total = ctx.Event(), ctx.Value("l", 0)
    proc = ctx.Process(target=_subscriber, args=(ep, ready, total))
    proc.start()
    if not ready.wait(60):
        raise RuntimeError("subscriber did not start")
    b = zenoh.open(zenoh_config(loopback_config(connect=[ep])))
    time.sleep(0.5)
    try:
        st = Player(b, path, PlayOptions(max_speed=True)).run()
    finally:
        b.close()
    time.sleep(0.5)
    total.value = -1
    proc.join(30)
    return st.recording_seconds / st.wall_seconds, total.value


def main() -> None:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--seconds", type=float, default=60.0, help="session length")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        tmpd = Path(tmp)
        _log(f"(a) recording a {args.seconds:g} s session published as fast as possible ...")
        rec_mbps, sent, written, _ = run_recording(tmpd / "max.mcap", args.seconds, real_time=False)
        _log(f"    recorder {rec_mbps:.0f} MB/s ({written}/{sent} messages)")
        raw = raw_writer_mbps(tmpd / "raw.mcap", args.seconds)
        _log(f"    plain mcap Writer {raw:.0f} MB/s (ratio {rec_mbps / raw:.2f})")
        os.remove(tmpd / "raw.mcap")
        _log(f"(b) recording the session at its real rate ({args.seconds:g} s) ...")
        _, sent_rt, written_rt, dropped_q = run_recording(
            tmpd / "rt.mcap", args.seconds, real_time=True
        )
        dropped = sent_rt - written_rt
        _log(f"    {written_rt}/{sent_rt} recorded, dropped {dropped} (queue overflow {dropped_q})")
        _log("(c) play --max ...")
        x, heard = replay_speed(tmpd / "rt.mcap")
        _log(
            f"    replay at {x:.1f}x real time ({heard}/{written_rt} messages reached the subscriber)"
        )
    print(
        json.dumps(
            {
                "record_MBps": round(rec_mbps, 1),
                "raw_writer_MBps": round(raw, 1),
                "record_ratio": round(rec_mbps / raw, 3),
                "dropped": dropped,
                "replay_x_realtime": round(x, 1),
                "session_s": args.seconds,
                "messages": sent_rt,
            }
        )
    )


if __name__ == "__main__":
    main()
