"""Reading MCAP files robustly: an indexed read when the file is whole, a linear scan that
keeps everything up to the damage when it is not (the Python mcap package has no recover)."""

from __future__ import annotations

import io
import os
import struct
import zlib
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

import zstandard
from mcap.data_stream import ReadDataStream
from mcap.exceptions import McapError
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
_zstd = zstandard.ZstdDecompressor()


def _chunk_records(chunk: Chunk, validate_crc: bool) -> list[Schema | Channel | Msg]:
    """Split a chunk with struct instead of the reader's per-field Python reads (about 10x
    faster on streams of small messages, which is what replay mostly is)."""
    if chunk.compression == "zstd":
        data = _zstd.decompress(chunk.data, max_output_size=chunk.uncompressed_size)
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
    path: str | Path, validate_crcs: bool = False, result: ScanResult | None = None
) -> Iterator[tuple[Schema | None, Channel, Message]]:
    """Yield every readable message in file order; fill `result` with what was found and why
    the scan stopped. Never raises for damage after the magic bytes: it records it."""
    path = Path(path)
    size = check_magic(path)
    res = result if result is not None else ScanResult(path, size)
    res.size = size
    with path.open("rb") as raw:
        counting = _Counting(raw)
        reader = StreamReader(
            counting,
            emit_chunks=True,
            validate_crcs=validate_crcs,
            record_size_limit=max(size, 1 << 20),
        )
        try:
            for rec in reader.records:
                records = _chunk_records(rec, validate_crcs) if isinstance(rec, Chunk) else [rec]
                for r in records:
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
                res.bytes_read = counting.pos
            res.complete = True
        except (
            McapError,
            EOFError,
            ValueError,
            KeyError,
            OSError,
        ) as exc:  # damage: keep what we have
            res.error = _describe(exc, res.bytes_read, size)
        except Exception as exc:  # zstd/lz4 errors have their own types
            res.error = _describe(exc, res.bytes_read, size)
        res.bytes_read = res.bytes_read if res.error else size


def _describe(exc: Exception, offset: int, size: int) -> str:
    name = type(exc).__name__
    text = str(exc).strip() or name
    if offset >= size - 64 and "Footer" not in text:
        return f"truncated: the file ends inside a record after byte {offset} ({text})"
    return f"unreadable from byte {offset} of {size} ({name}: {text})"


def file_size(path: str | Path) -> int:
    return os.path.getsize(path)
