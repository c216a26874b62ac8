"""Typed messages: msgspec Structs with a schema name, MessagePack on the wire.

A message type subclasses `Message` and sets `__schema__`. The Zenoh encoding of a sample is
`application/msgpack;<schema>`, so any receiver knows the type from the sample alone.
Decoders also accept `application/json;<schema>` (replayed recordings, foreign tools).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from functools import cache
from typing import Any, ClassVar, TypeVar

import msgspec

from .errors import DecodeError

MSGPACK = "application/msgpack"
JSON = "application/json"

_REGISTRY: dict[str, type[Message]] = {}

M = TypeVar("M", bound="Message")


class Message(msgspec.Struct, kw_only=True, gc=False):
    """Base of every wire message. Subclasses set `__schema__ = "pkg.Name"`.

    Messages are plain data and never part of a reference cycle, so the garbage collector
    does not track them (`gc=False`): a stream of decoded messages then triggers no
    collections, which cost about a fifth of a small message's decode.
    """

    __schema__: ClassVar[str] = ""

    def __init_subclass__(cls, **kwargs: Any) -> None:
        super().__init_subclass__(**kwargs)
        schema = cls.__dict__.get("__schema__", "")
        if not schema:
            cls.__schema__ = f"{cls.__module__}.{cls.__qualname__}"
        # Two layers may mirror one wire type (a client's view of a service's message): the
        # first registration names the schema for tools; decoding always uses the caller's type.
        _REGISTRY.setdefault(cls.__schema__, cls)


def load_plugins() -> list[str]:
    """Import the message modules the layers above declare (entry points `brickwork.messages`),
    so tools such as the recorder know every schema. Returns the modules that failed."""
    from importlib.metadata import entry_points

    failed = []
    for ep in entry_points(group="brickwork.messages"):
        try:
            ep.load()
        except ImportError as exc:
            failed.append(f"{ep.value}: {exc}")
    return failed


def registry() -> dict[str, type[Message]]:
    """Schema name -> message type, for every message type imported so far."""
    return dict(_REGISTRY)


def lookup(schema: str) -> type[Message] | None:
    return _REGISTRY.get(schema)


def split_encoding(encoding: str) -> tuple[str, str]:
    """`application/msgpack;bw.X` -> (`application/msgpack`, `bw.X`)."""
    mime, _, schema = encoding.partition(";")
    return mime, schema


def encoding_of(cls: type[Message], mime: str = MSGPACK) -> str:
    return f"{mime};{cls.__schema__}"


_encoder = msgspec.msgpack.Encoder()
_json_encoder = msgspec.json.Encoder()


# The encoders' own methods, not wrappers: a Python call less on every publish.
encode: Callable[[Message], bytes] = _encoder.encode
encode_json: Callable[[Message], bytes] = _json_encoder.encode


@cache
def _decoders(cls: type[Message]) -> tuple[msgspec.msgpack.Decoder, msgspec.json.Decoder]:
    return msgspec.msgpack.Decoder(cls), msgspec.json.Decoder(cls)


def decode(payload: bytes | memoryview, encoding: str, cls: type[M]) -> M:
    """Decode a payload of the given Zenoh encoding into `cls`, or raise DecodeError."""
    mime, schema = split_encoding(encoding)
    if schema and schema != cls.__schema__:
        raise DecodeError(f"schema mismatch: got {schema!r}, expected {cls.__schema__!r}")
    mp, js = _decoders(cls)
    try:
        if mime == MSGPACK:
            return mp.decode(payload)
        if mime in (JSON, "text/json"):
            return js.decode(payload)
    except (msgspec.DecodeError, msgspec.ValidationError) as exc:
        raise DecodeError(f"{cls.__schema__}: {exc}") from None
    raise DecodeError(f"unsupported encoding {mime!r} for {cls.__schema__}")


def to_builtins(msg: Message) -> Any:
    """A JSON-ready view of a message (bytes become base64 strings, as Foxglove expects)."""
    return msgspec.to_builtins(msg)


def msgpack_to_json(payload: bytes) -> bytes:
    """Transcode MessagePack to JSON without knowing the type (bytes -> base64)."""
    return _json_encoder.encode(msgspec.msgpack.decode(payload))


def json_schema(cls: type[Message]) -> dict[str, Any]:
    """JSON Schema of a message type, inlined (no $ref), with the schema name as title."""
    schema = msgspec.json.schema(cls)
    defs = schema.pop("$defs", {})

    def inline(node: Any) -> Any:
        if isinstance(node, dict):
            ref = node.get("$ref")
            if ref is not None:
                return inline(defs[ref.rsplit("/", 1)[-1]])
            return {k: inline(v) for k, v in node.items()}
        if isinstance(node, list):
            return [inline(v) for v in node]
        return node

    out = inline(schema)
    out["title"] = cls.__schema__
    return out


# --- common geometry and time ------------------------------------------------------------


class Time(msgspec.Struct, kw_only=True):
    """A time stamp as Foxglove and ROS have it: whole seconds and nanoseconds."""

    sec: int = 0
    nsec: int = 0

    @classmethod
    def from_seconds(cls, t: float) -> Time:
        sec = math.floor(t)
        nsec = int(round((t - sec) * 1e9))
        if nsec >= 1_000_000_000:
            sec, nsec = sec + 1, nsec - 1_000_000_000
        return cls(sec=sec, nsec=nsec)

    def to_seconds(self) -> float:
        return self.sec + self.nsec * 1e-9

    def to_ns(self) -> int:
        return self.sec * 1_000_000_000 + self.nsec


class Vector3(msgspec.Struct, kw_only=True):
    x: float = 0.0
    y: float = 0.0
    z: float = 0.0


class Quaternion(msgspec.Struct, kw_only=True):
    x: float = 0.0
    y: float = 0.0
    z: float = 0.0
    w: float = 1.0


class Pose(msgspec.Struct, kw_only=True):
    position: Vector3 = msgspec.field(default_factory=Vector3)
    orientation: Quaternion = msgspec.field(default_factory=Quaternion)


class Pose2D(msgspec.Struct, kw_only=True):
    """A planar pose: x, y in metres, yaw in radians."""

    x: float = 0.0
    y: float = 0.0
    yaw: float = 0.0


class Clock(Message):
    """Simulation time, published on `<ns>/sim/clock`."""

    __schema__ = "bw.Clock"
    time: Time
    rate: float = 1.0


class Empty(Message):
    __schema__ = "bw.Empty"


class RpcErrorReply(Message):
    """What a failed RPC handler sends back: the exception's type name and message."""

    __schema__ = "bw.RpcError"
    kind: str
    message: str
