"""How a machine reaches the robot: RPC calls and the latest sample of a topic.

`NodeLink` goes over Zenoh through a runtime Node. `DirectLink` calls the same handlers in
this process (the testbed's), round-tripping every message through MessagePack so that both
links see the same types and the same `RemoteError`s; it lets the machines' logic be tested
fast and deterministically, while the kill campaign runs over Zenoh.
"""

from __future__ import annotations

import asyncio
from collections.abc import Awaitable, Callable
from typing import Any, Protocol, TypeVar

import msgspec

from runtime import BrickworkError, Message, Node, Policy, RemoteError

R = TypeVar("R", bound=Message)
Handler = Callable[[Any], Awaitable[Message]]


class Link(Protocol):
    async def call(
        self, key: str, request: Message, resp_type: type[R], *, timeout: float = ...
    ) -> R: ...

    async def next_message(self, key: str, msg_type: type[R], *, timeout: float) -> R | None: ...

    def now(self) -> float: ...


class NodeLink:
    """RPCs and topics through the node's Zenoh session; keys relative to the node's robot."""

    def __init__(self, node: Node, rpc_timeout: float = 30.0) -> None:
        self.node = node
        self.rpc_timeout = rpc_timeout
        self._subs: dict[str, Any] = {}

    async def call(
        self, key: str, request: Message, resp_type: type[R], *, timeout: float | None = None
    ) -> R:
        return await self.node.call(
            self.node.key(key), request, resp_type, timeout=timeout or self.rpc_timeout
        )

    async def next_message(self, key: str, msg_type: type[R], *, timeout: float) -> R | None:
        """The first sample that arrives after this call (what is buffered is older), or None.

        Arrival order, not the sample's stamp, decides: the publisher's clock is not ours."""
        sub = self._subs.get(key)
        if sub is None:
            sub = self._subs[key] = self.node.subscribe(
                self.node.key(key), msg_type, maxsize=1, policy=Policy.KEEP_LATEST
            )
        else:
            sub.latest()  # drop the sample that came before the question
        try:
            return await sub.recv(timeout=timeout)
        except (TimeoutError, BrickworkError):
            return None

    def now(self) -> float:
        return self.node.clock.now()


class DirectLink:
    """Calls handlers in this process; errors come back as RemoteError as over Zenoh."""

    def __init__(self, handlers: dict[str, Handler], topics: dict[str, Callable[[], Message]] | None = None,
                 clock: Callable[[], float] | None = None) -> None:  # fmt: skip
        import time

        self.handlers = handlers
        self.topics = topics or {}
        self._clock = clock or time.time
        self.calls: list[str] = []

    async def call(
        self, key: str, request: Message, resp_type: type[R], *, timeout: float | None = None
    ) -> R:
        handler = self.handlers.get(key)
        if handler is None:
            raise RemoteError(key, "NotServed", "nobody serves this key")
        self.calls.append(key)
        await asyncio.sleep(0)  # a real link always yields to the loop
        req = msgspec.msgpack.decode(msgspec.msgpack.encode(request), type=type(request))
        try:
            resp = await handler(req)
        except Exception as exc:
            raise RemoteError(key, type(exc).__name__, str(exc)) from None
        return msgspec.msgpack.decode(msgspec.msgpack.encode(resp), type=resp_type)

    async def next_message(self, key: str, msg_type: type[R], *, timeout: float) -> R | None:
        make = self.topics.get(key)
        return None if make is None else msgspec.convert(msgspec.to_builtins(make()), msg_type)

    def now(self) -> float:
        return self._clock()
