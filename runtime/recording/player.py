"""MCAP -> Zenoh with the original keys and timing, so live subscribers receive what they
would have received live. JSON channels go out as `application/json;<schema>` (every decoder
accepts it); raw channels with the Zenoh encoding they were recorded with."""

from __future__ import annotations

import queue
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import zenoh

from .. import keys
from ..messages import Clock, Time, encode
from .mcapio import RecordingError, ScanResult, scan


@dataclass
class PlayOptions:
    rate: float = 1.0
    max_speed: bool = False
    loop: bool = False
    start_offset: float = 0.0
    topics: list[str] = field(default_factory=list)
    clock: bool = False
    namespace: str = "bw"
    clock_period: float = 0.01  # s of recording time between clock messages


@dataclass
class PlayStats:
    published: int = 0
    skipped: int = 0
    loops: int = 0
    recording_seconds: float = 0.0
    wall_seconds: float = 0.0
    scan: ScanResult | None = None
    missing_keys: list[str] = field(default_factory=list)
    unheard_keys: list[str] = field(default_factory=list)


def _encoding_of(channel) -> str:  # noqa: ANN001
    enc = channel.metadata.get("zenoh_encoding") if channel.metadata else None
    if channel.message_encoding == "json":
        if enc and enc.startswith("application/msgpack"):
            return "application/json" + enc[len("application/msgpack") :]
        return enc or "application/json"
    return enc or channel.message_encoding or "application/octet-stream"


def _read_ahead(it, depth: int = 16, batch: int = 256):  # noqa: ANN001, ANN202
    """Run the file scan (zstd decompression releases the GIL) in a thread, ahead of publishing.
    Items cross the queue in batches: a queue.Queue hand-off per message cost more CPU than
    reading the message."""
    q: queue.Queue = queue.Queue(maxsize=depth)
    done = object()
    stop = threading.Event()

    def hand(item: object) -> bool:
        while not stop.is_set():
            try:
                q.put(item, timeout=0.1)
                return True
            except queue.Full:
                continue
        return False

    def pump() -> None:
        items: list = []
        try:
            for item in it:
                items.append(item)
                if len(items) >= batch:
                    if not hand(items):
                        return
                    items = []
        except BaseException as exc:  # handed to the consumer, after what was read
            if items:
                hand(items)
            hand(exc)
            return
        if items:
            hand(items)
        hand(done)

    th = threading.Thread(target=pump, name="mcap-read-ahead", daemon=True)
    th.start()
    try:
        while True:
            got = q.get()
            if got is done:
                return
            if isinstance(got, BaseException):
                raise got
            yield from got
    finally:
        stop.set()
        th.join()


def topic_to_key(topic: str) -> str | None:
    """A channel topic as a Zenoh key: ROS-style `/a/b` becomes `a/b`; None if impossible."""
    key = "/".join(part for part in topic.split("/") if part)
    try:
        zenoh.KeyExpr(key)
    except Exception:
        return None
    return key or None


class Player:
    def __init__(
        self,
        session: zenoh.Session,
        path: str | Path,
        options: PlayOptions,
        progress: Callable[[float, float], None] | None = None,
        should_stop: Callable[[], bool] | None = None,
    ) -> None:
        self.session = session
        self.path = Path(path)
        self.opt = options
        self.progress = progress
        self.should_stop = should_stop or (lambda: False)
        self._pubs: dict[int, tuple[zenoh.Publisher, zenoh.Encoding]] = {}
        self._keys: dict[int, str | None] = {}
        self._filters = [zenoh.KeyExpr(k) for k in options.topics]

    def _wanted(self, key: str) -> bool:
        return not self._filters or any(f.intersects(zenoh.KeyExpr(key)) for f in self._filters)

    def run(self) -> PlayStats:
        stats = PlayStats()
        clock_pub = None
        if self.opt.clock:
            clock_pub = self.session.declare_publisher(keys.sim_clock(self.opt.namespace))
        t_wall0 = time.monotonic()
        while True:
            res = ScanResult(self.path, 0)
            self._play_once(stats, res, clock_pub)
            stats.scan = res
            if not self.opt.loop or self.should_stop() or res.messages == 0:
                break
            stats.loops += 1
        stats.wall_seconds = time.monotonic() - t_wall0
        for pub, _ in self._pubs.values():
            try:
                if not pub.matching_status:  # nobody listens on this key any more
                    stats.unheard_keys.append(str(pub.key_expr))
            except Exception:
                pass
            pub.undeclare()
        if clock_pub is not None:
            clock_pub.undeclare()
        if stats.scan is not None and stats.scan.messages == 0:
            why = f": {stats.scan.error}" if stats.scan.error else ""
            raise RecordingError(f"{self.path}: no readable messages{why}")
        return stats

    def _play_once(self, stats: PlayStats, res: ScanResult, clock_pub) -> None:  # noqa: ANN001
        first_log: int | None = None
        start_ns: int | None = None
        wall0 = 0.0
        last_clock = -1 << 62
        rate = self.opt.rate if self.opt.rate > 0 else 1.0
        offset_ns = int(self.opt.start_offset * 1e9)
        duration_hint = 0.0
        for _schema, channel, msg in _read_ahead(scan(self.path, result=res)):
            if self.should_stop():
                return
            if first_log is None:
                first_log = msg.log_time
            if msg.log_time < first_log + offset_ns:
                stats.skipped += 1
                continue
            key = self._keys.get(channel.id, "")
            if key == "":
                key = self._keys[channel.id] = topic_to_key(channel.topic)
            if key is None:
                if channel.topic not in stats.missing_keys:
                    stats.missing_keys.append(channel.topic)
                stats.skipped += 1
                continue
            if not self._wanted(key):
                stats.skipped += 1
                continue
            if start_ns is None:
                start_ns = msg.log_time
                wall0 = time.monotonic()
            rel = (msg.log_time - start_ns) / 1e9
            if not self.opt.max_speed:
                delay = wall0 + rel / rate - time.monotonic()
                if delay > 0:
                    time.sleep(delay)
            if clock_pub is not None and msg.log_time - last_clock >= self.opt.clock_period * 1e9:
                clock_pub.put(
                    encode(
                        Clock(
                            time=Time(
                                sec=msg.log_time // 1_000_000_000, nsec=msg.log_time % 1_000_000_000
                            ),
                            rate=0.0 if self.opt.max_speed else rate,
                        )
                    ),
                    encoding=zenoh.Encoding("application/msgpack;bw.Clock"),
                )
                last_clock = msg.log_time
            pub = self._pubs.get(channel.id)
            if pub is None:
                pub = (
                    self.session.declare_publisher(
                        key, congestion_control=zenoh.CongestionControl.BLOCK
                    ),
                    zenoh.Encoding(_encoding_of(channel)),
                )
                self._pubs[channel.id] = pub
            pub[0].put(msg.data, encoding=pub[1])
            stats.published += 1
            stats.recording_seconds = max(stats.recording_seconds, rel)
            if self.progress is not None and stats.published % 50 == 0:
                duration_hint = max(duration_hint, rel)
                self.progress(rel, res.size and res.bytes_read / res.size)
