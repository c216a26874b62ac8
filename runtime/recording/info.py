"""`brickwork info` and `brickwork recover`: what is in a recording, and a mended copy of it."""

from __future__ import annotations

import datetime as dt
from dataclasses import dataclass, field
from pathlib import Path

from mcap.writer import CompressionType, Writer

from .mcapio import RecordingError, ScanResult, scan


@dataclass
class ChannelInfo:
    topic: str
    schema: str
    encoding: str
    count: int = 0
    first: int = 0
    last: int = 0

    @property
    def hz(self) -> float:
        span = (self.last - self.first) / 1e9
        return (self.count - 1) / span if self.count > 1 and span > 0 else 0.0


@dataclass
class Info:
    path: Path
    size: int
    messages: int = 0
    start: int | None = None
    end: int | None = None
    channels: dict[int, ChannelInfo] = field(default_factory=dict)
    scan: ScanResult | None = None

    @property
    def duration(self) -> float:
        return 0.0 if self.start is None or self.end is None else (self.end - self.start) / 1e9


def read_info(path: str | Path, validate_crcs: bool = False) -> Info:
    path = Path(path)
    res = ScanResult(path, 0)
    info = Info(path, 0)
    for schema, channel, msg in scan(path, validate_crcs=validate_crcs, result=res):
        ci = info.channels.get(channel.id)
        if ci is None:
            ci = ChannelInfo(
                channel.topic,
                schema.name if schema else "(none)",
                channel.message_encoding,
                first=msg.log_time,
            )
            info.channels[channel.id] = ci
        ci.count += 1
        ci.first = min(ci.first, msg.log_time)
        ci.last = max(ci.last, msg.log_time)
        info.messages += 1
        info.start = msg.log_time if info.start is None else min(info.start, msg.log_time)
        info.end = msg.log_time if info.end is None else max(info.end, msg.log_time)
    info.size = res.size
    info.scan = res
    if info.messages == 0 and res.error:
        raise RecordingError(f"{path}: no readable messages: {res.error}")
    return info


def _stamp(ns: int | None) -> str:
    if ns is None:
        return "-"
    t = dt.datetime.fromtimestamp(ns / 1e9, tz=dt.UTC)
    return f"{t:%Y-%m-%d %H:%M:%S.%f}"[:-3] + f" UTC ({ns / 1e9:.3f})"


def format_info(info: Info) -> str:
    lines = [
        f"Files:             {info.path}",
        f"Bag size:          {info.size / 1e6:.1f} MB",
        "Storage id:        mcap",
        f"Duration:          {info.duration:.3f} s",
        f"Start:             {_stamp(info.start)}",
        f"End:               {_stamp(info.end)}",
        f"Messages:          {info.messages}",
        "Topic information:",
    ]
    width = max((len(c.topic) for c in info.channels.values()), default=5)
    for c in sorted(info.channels.values(), key=lambda c: c.topic):
        lines.append(
            f"  {c.topic:<{width}}  count {c.count:>7}  {c.hz:8.2f} Hz  "
            f"schema {c.schema} ({c.encoding})"
        )
    return "\n".join(lines)


def recover(src: str | Path, dst: str | Path) -> ScanResult:
    """Rewrite a truncated or unindexed file from a linear scan into a valid indexed file."""
    src, dst = Path(src), Path(dst)
    if src.resolve() == dst.resolve():
        raise RecordingError(f"{dst}: the output must be a different file from the input")
    res = ScanResult(src, 0)
    tmp = dst.with_name(dst.name + ".part")
    schema_ids: dict[int, int] = {}
    channel_ids: dict[int, int] = {}
    with tmp.open("wb") as f:
        w = Writer(f, compression=CompressionType.ZSTD)
        w.start(profile="", library="brickwork-recover")
        for schema, channel, msg in scan(src, result=res):
            if channel.id not in channel_ids:
                sid = 0
                if schema is not None:
                    if schema.id not in schema_ids:
                        schema_ids[schema.id] = w.register_schema(
                            schema.name, schema.encoding, schema.data
                        )
                    sid = schema_ids[schema.id]
                channel_ids[channel.id] = w.register_channel(
                    channel.topic, channel.message_encoding, sid, dict(channel.metadata)
                )
            w.add_message(
                channel_ids[channel.id], msg.log_time, msg.data, msg.publish_time, msg.sequence
            )
        w.finish()
    if res.messages == 0:
        tmp.unlink()
        raise RecordingError(f"{src}: nothing to recover: {res.error or 'no messages'}")
    tmp.replace(dst)
    return res
