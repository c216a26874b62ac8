"""Zenoh traffic -> MCAP. Known schemas are written as JSON with their JSON Schema so Foxglove
opens the file as it is; unknown encodings are kept as they came.

The Zenoh callbacks only copy the sample into a bounded queue; one writer thread transcodes,
writes zstd chunks and flushes at least every `flush_period` seconds, so a SIGKILL loses at most
that much. If the queue ever overflows, samples are dropped and counted, never silently.
"""

from __future__ import annotations

import collections
import json
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import zenoh
from mcap.writer import CompressionType, Writer

from ..messages import JSON, MSGPACK, json_schema, lookup, msgpack_to_json, split_encoding


@dataclass
class RecorderStats:
    received: int = 0
    written: int = 0
    dropped: int = 0
    bytes_in: int = 0
    bytes_out: int = 0
    undecodable: int = 0


def _ns(ts: Any, fallback: int) -> int:
    if ts is None:
        return fallback
    try:
        return int(ts.get_time().timestamp() * 1e9)
    except Exception:
        return fallback


class Recorder:
    def __init__(
        self,
        session: zenoh.Session,
        path: str | Path,
        key_exprs: list[str],
        *,
        chunk_size: int = 4 << 20,
        flush_period: float = 1.0,
        max_queue_bytes: int = 1 << 30,
    ) -> None:
        self.session = session
        self.path = Path(path)
        self.key_exprs = key_exprs
        self.flush_period = flush_period
        self.max_queue_bytes = max_queue_bytes
        self.stats = RecorderStats()
        self._queue: collections.deque[tuple[bytes, str, str, Any, int]] = collections.deque()
        self._queued_bytes = 0
        self._cv = threading.Condition()
        self._stop = False
        self._subs: list[Any] = []
        self._chunk_size = chunk_size
        self._channels: dict[tuple[str, str], int] = {}
        self._schemas: dict[str, int] = {}
        self._thread: threading.Thread | None = None
        self._error: BaseException | None = None

    # -- Zenoh threads --------------------------------------------------------------------
    def _on_sample(self, sample: zenoh.Sample) -> None:
        payload = sample.payload.to_bytes()
        item = (
            payload,
            str(sample.encoding),
            str(sample.key_expr),
            sample.timestamp,
            time.time_ns(),
        )
        n = len(payload)
        with self._cv:
            self.stats.received += 1
            self.stats.bytes_in += n
            if self._queued_bytes + n > self.max_queue_bytes:
                self.stats.dropped += 1
                return
            self._queue.append(item)
            self._queued_bytes += n
            if len(self._queue) == 1:
                self._cv.notify()

    # -- lifecycle ------------------------------------------------------------------------
    def start(self) -> None:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._file = self.path.open("wb")
        self._writer = Writer(
            self._file, chunk_size=self._chunk_size, compression=CompressionType.ZSTD
        )
        self._writer.start(profile="", library="brickwork-record")
        self._thread = threading.Thread(target=self._write_loop, name="mcap-writer", daemon=True)
        self._thread.start()
        for k in self.key_exprs:
            self._subs.append(self.session.declare_subscriber(k, self._on_sample))

    def stop(self) -> RecorderStats:
        """Stop subscribing, write everything queued, and finish the file (index, summary)."""
        for s in self._subs:
            try:
                s.undeclare()
            except Exception:
                pass
        self._subs.clear()
        with self._cv:
            self._stop = True
            self._cv.notify()
        if self._thread is not None:
            self._thread.join()
        self._writer.finish()
        self._file.close()
        if self._error is not None:
            raise self._error
        return self.stats

    # -- writer thread --------------------------------------------------------------------
    def _write_loop(self) -> None:
        last_flush = time.monotonic()
        dirty = False
        try:
            while True:
                with self._cv:
                    if not self._queue and not self._stop:
                        self._cv.wait(
                            timeout=max(0.01, self.flush_period - (time.monotonic() - last_flush))
                        )
                    batch = list(self._queue)
                    self._queue.clear()
                    self._queued_bytes = 0
                    stopping = self._stop
                for item in batch:
                    self._write(item)
                dirty = dirty or bool(batch)
                now = time.monotonic()
                if dirty and now - last_flush >= self.flush_period:
                    self._writer.flush()
                    self._file.flush()
                    last_flush, dirty = now, False
                elif not dirty:
                    last_flush = now if now - last_flush >= self.flush_period else last_flush
                if stopping and not self._queue:
                    return
        except BaseException as exc:  # surfaced by stop()
            self._error = exc

    def _channel(self, key: str, encoding: str) -> tuple[int, bool]:
        ck = (key, encoding)
        cid = self._channels.get(ck)
        mime, schema_name = split_encoding(encoding)
        as_json = mime in (MSGPACK, JSON)
        if cid is None:
            if as_json:
                name = schema_name or "unknown"
                sid = self._schemas.get(name)
                if sid is None:
                    cls = lookup(name) if schema_name else None
                    schema = (
                        json_schema(cls) if cls is not None else {"title": name, "type": "object"}
                    )
                    sid = self._writer.register_schema(
                        name, "jsonschema", json.dumps(schema).encode()
                    )
                    self._schemas[name] = sid
                cid = self._writer.register_channel(key, "json", sid, {"zenoh_encoding": encoding})
            else:
                cid = self._writer.register_channel(
                    key, mime or "application/octet-stream", 0, {"zenoh_encoding": encoding}
                )
            self._channels[ck] = cid
        return cid, as_json

    def _write(self, item: tuple[bytes, str, str, Any, int]) -> None:
        payload, encoding, key, ts, recv_ns = item
        cid, as_json = self._channel(key, encoding)
        data = payload
        if as_json and encoding.startswith(MSGPACK):
            try:
                data = msgpack_to_json(payload)
            except Exception:
                self.stats.undecodable += 1
                data = json.dumps({"undecodable_msgpack_base64": _b64(payload)}).encode()
        self.stats.bytes_out += len(data)
        self._writer.add_message(
            cid,
            log_time=recv_ns,
            data=data,
            publish_time=_ns(ts, recv_ns),
            sequence=self.stats.written,
        )
        self.stats.written += 1


def _b64(b: bytes) -> str:
    import base64

    return base64.b64encode(b).decode()
