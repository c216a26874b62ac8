"""Reading MCAP files robustly: an indexed read when the file is whole, a linear scan that
keeps everything up to the damage when it is not (the Python mcap package has no recover)."""

from __future__ import annotations

import collections
import io
import os
import struct
import threading
import zlib
from collections.abc import Iterator
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import zstandard
from mcap.data_stream import ReadDataStream
from mcap.opcode import Opcode
from mcap.records import Channel, Chunk, Message, Schema
from mcap.stream_reader import CRCValidationError, StreamReader

from ..errors import BrickworkError

MAGIC = b"\x89MCAP0\r\n"


class RecordingError(BrickworkError):
    """A recording cannot be read at all (missing, not MCAP, or nothing readable)."""


@dataclass
class ScanResult:
    """What a linear scan found. `error` says where and why it stopped early, if it did."""

    path: Path
    size: int
    schemas: dict[int, Schema] = field(default_factory=dict)
    channels: dict[int, Channel] = field(default_factory=dict)
    messages: int = 0
    bytes_read: int = 0
    error: str | None = None
    complete: bool = False


def check_magic(path: Path) -> int:
    try:
        size = path.stat().st_size
        with path.open("rb") as f:
            head = f.read(len(MAGIC))
    except FileNotFoundError:
        raise RecordingError(f"{path}: no such file") from None
    except OSError as exc:
        raise RecordingError(f"{path}: cannot read: {exc}") from None
    if head != MAGIC:
        raise RecordingError(f"{path}: not an MCAP file (bad magic bytes)")
    return size


class Msg:
    """A message record read from a chunk (the fields of mcap.records.Message)."""

    __slots__ = ("channel_id", "sequence", "log_time", "publish_time", "data")

    def __init__(
        self, channel_id: int, sequence: int, log_time: int, publish_time: int, data: bytes
    ) -> None:
        self.channel_id = channel_id
        self.sequence = sequence
        self.log_time = log_time
        self.publish_time = publish_time
        self.data = data


_MSG_HEAD = struct.Struct("<HIQQ")
_REC_HEAD = struct.Struct("<BQ")
_OP_SCHEMA, _OP_CHANNEL, _OP_MESSAGE = 0x03, 0x04, 0x05
_local = threading.local()  # a ZstdDecompressor is not thread-safe: one per worker


def _chunk_records(chunk: Chunk, validate_crc: bool) -> list[Schema | Channel | Msg]:
    """Split a chunk with struct instead of the reader's per-field Python reads (about 10x
    faster on streams of small messages, which is what replay mostly is)."""
    if chunk.compression == "zstd":
        zstd = getattr(_local, "zstd", None)
        if zstd is None:
            zstd = _local.zstd = zstandard.ZstdDecompressor()
        data = zstd.decompress(chunk.data, max_output_size=chunk.uncompressed_size)
    elif chunk.compression == "":
        data = chunk.data
    else:
        import lz4.frame

        data = lz4.frame.decompress(chunk.data)
    if validate_crc and chunk.uncompressed_crc != 0 and zlib.crc32(data) != chunk.uncompressed_crc:
        raise CRCValidationError(chunk.uncompressed_crc, zlib.crc32(data), chunk)
    out: list[Schema | Channel | Msg] = []
    mv = memoryview(data)
    pos, end = 0, len(data)
    while pos < end:
        op, length = _REC_HEAD.unpack_from(mv, pos)
        body = pos + 9
        if op == _OP_MESSAGE:
            cid, seq, log_t, pub_t = _MSG_HEAD.unpack_from(mv, body)
            out.append(Msg(cid, seq, log_t, pub_t, bytes(mv[body + 22 : body + length])))
        elif op in (_OP_CHANNEL, _OP_SCHEMA):
            stream = ReadDataStream(io.BytesIO(bytes(mv[body : body + length])))
            out.append(Channel.read(stream) if op == _OP_CHANNEL else Schema.read(stream))
        pos = body + length
    return out


class _ScanReader(StreamReader):
    """A StreamReader that skips the index records a linear scan does not use: parsing the
    per-chunk message indexes in Python took a quarter of a replay's file reading."""

    _SKIP = frozenset(
        {
            Opcode.MESSAGE_INDEX,
            Opcode.CHUNK_INDEX,
            Opcode.ATTACHMENT_INDEX,
            Opcode.METADATA_INDEX,
            Opcode.SUMMARY_OFFSET,
        }
    )

    def _read_record(self, opcode: int, length: int) -> Any:
        if opcode in self._SKIP:
            self._stream.read(length)
            return None
        return super()._read_record(opcode, length)


class _Counting:
    def __init__(self, f) -> None:  # noqa: ANN001
        self.f = f
        self.pos = 0

    def read(self, n: int = -1) -> bytes:
        b = self.f.read(n)
        self.pos += len(b)
        return b

    def readinto(self, b) -> int:  # noqa: ANN001
        n = self.f.readinto(b)
        self.pos += n
        return n


def scan(
    path: str | Path,
    validate_crcs: bool = False,
    result: ScanResult | None = None,
    workers: int = 2,
) -> Iterator[tuple[Schema | None, Channel, Message]]:
    """Yield every readable message in file order; fill `result` with what was found and why
    the scan stopped. Never raises for damage after the magic bytes: it records it.

    Chunks are decompressed and split by `workers` threads a few chunks ahead of the consumer
    (zstd releases the GIL; decompression is most of a replay's work), and yielded in order."""
    path = Path(path)
    size = check_magic(path)
    res = result if result is not None else ScanResult(path, size)
    res.size = size
    pending: collections.deque[tuple[int, Any]] = collections.deque()
    with path.open("rb") as raw, ThreadPoolExecutor(max(1, workers), "mcap-chunk") as pool:
        counting = _Counting(raw)
        reader = _ScanReader(
            counting,
            emit_chunks=True,
            validate_crcs=validate_crcs,
            record_size_limit=max(size, 1 << 20),
        )
        records = iter(reader.records)
        ahead = max(1, workers) + 1
        read_error: Exception | None = None  # where the file's damage starts, once found
        try:
            while True:
                while read_error is None and len(pending) < ahead:
                    try:
                        rec = next(records, None)
                    except Exception as exc:  # damage: first hand out what came before it
                        read_error = exc
                        break
                    if rec is None:
                        break
                    if isinstance(rec, Chunk):
                        item: Any = pool.submit(_chunk_records, rec, validate_crcs)
                    else:
                        item = [rec]
                    pending.append((counting.pos, item))
                if not pending:
                    break
                end_pos, item = pending.popleft()
                for r in item if isinstance(item, list) else item.result():
                    if isinstance(r, Schema):
                        res.schemas[r.id] = r
                    elif isinstance(r, Channel):
                        res.channels[r.id] = r
                    elif isinstance(r, Msg | Message):
                        ch = res.channels.get(r.channel_id)
                        if ch is None:
                            continue
                        res.messages += 1
                        yield res.schemas.get(ch.schema_id), ch, r
                res.bytes_read = end_pos
            if read_error is not None:
                raise read_error
            res.complete = True
        except Exception as exc:  # damage (mcap, EOF, zstd/lz4, OS errors): keep what we have
            res.error = _describe(exc, res.bytes_read, size)
        finally:
            for _, item in pending:
                if not isinstance(item, list):
                    item.cancel()
        res.bytes_read = res.bytes_read if res.error else size


def _describe(exc: Exception, offset: int, size: int) -> str:
    name = type(exc).__name__
    text = str(exc).strip() or name
    if offset >= size - 64 and "Footer" not in text:
        return f"truncated: the file ends inside a record after byte {offset} ({text})"
    return f"unreadable from byte {offset} of {size} ({name}: {text})"


def file_size(path: str | Path) -> int:
    return os.path.getsize(path)
