"""Node: one Zenoh session per process, with typed pub/sub, RPC, presence and the clock.

    async with Node.open(config, name="arm") as node:
        pub = node.publisher(node.key("arm/state"), ArmState)
        ...

The session is always closed on exit, also after an exception: a session with callback
subscribers left open hangs the process at exit.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import logging
import time
from collections.abc import AsyncIterator, Awaitable, Callable, Coroutine
from typing import Any, TypeVar

import zenoh

from . import keys
from .clock import Clock, SimClock
from .config import RuntimeConfig
from .errors import BrickworkError, DecodeError, RemoteError, RpcTimeout
from .memory import tune_malloc
from .messages import (
    MSGPACK,
    Message,
    RpcErrorReply,
    decode,
    encode,
    split_encoding,
)
from .messages import Clock as ClockMsg
from .subscription import Policy, Subscription

M = TypeVar("M", bound=Message)
R = TypeVar("R", bound=Message)

_ERROR_ENCODING = f"{MSGPACK};{RpcErrorReply.__schema__}"


def zenoh_config(config: RuntimeConfig) -> zenoh.Config:
    z = config.zenoh
    c = zenoh.Config()
    c.insert_json5("mode", json.dumps(z.mode))
    c.insert_json5("listen/endpoints", json.dumps(z.listen))
    c.insert_json5("connect/endpoints", json.dumps(z.connect))
    c.insert_json5("scouting/multicast/enabled", json.dumps(z.multicast_scouting))
    c.insert_json5("timestamping/enabled", json.dumps(z.timestamping))
    c.insert_json5("transport/shared_memory/enabled", json.dumps(z.shared_memory))
    for path, value in z.extra.items():
        c.insert_json5(path, value)
    return c


class Publisher:
    """A typed publisher: `put(msg)` encodes with MessagePack and tags the schema.

    The encoding is declared once with the Zenoh publisher: passing it to every `put` costs
    a conversion per message, about a fifth of a small message's publish time.
    """

    def __init__(
        self, zpub: Any, key: str, msg_type: type[Message], encoding: zenoh.Encoding
    ) -> None:
        self._pub = zpub
        self._put = zpub.put
        self.key = key
        self.msg_type = msg_type
        self.encoding = encoding
        self.sent = 0

    def put(self, msg: Message, attachment: bytes | None = None) -> None:
        if type(msg) is not self.msg_type:
            raise TypeError(
                f"{self.key}: expected {self.msg_type.__name__}, got {type(msg).__name__}"
            )
        if attachment is None:
            self._put(encode(msg))
        else:
            self._put(encode(msg), attachment=attachment)
        self.sent += 1

    def put_raw(self, payload: bytes, encoding: str) -> None:
        """Publish bytes already encoded (used by replay)."""
        self._pub.put(payload, encoding=zenoh.Encoding(encoding))
        self.sent += 1

    def undeclare(self) -> None:
        with contextlib.suppress(Exception):
            self._pub.undeclare()


class Node:
    """The process's Zenoh session and everything a service needs from the runtime."""

    def __init__(self, session: zenoh.Session, config: RuntimeConfig, name: str) -> None:
        self.session = session
        self.config = config
        self.name = name
        self.namespace = config.runtime.namespace
        self.robot = config.runtime.robot
        self.log = logging.getLogger(f"{self.robot}.{name}")
        self.loop = asyncio.get_running_loop()
        self.clock: Clock = SimClock() if config.runtime.clock == "sim" else Clock()
        self._entities: list[Any] = []
        self._subs: list[Subscription[Any]] = []
        self._tokens: dict[str, Any] = {}
        self._tasks: set[asyncio.Task[Any]] = set()
        self._closed = False

    # -- lifecycle ------------------------------------------------------------------------
    @classmethod
    @contextlib.asynccontextmanager
    async def open(
        cls, config: RuntimeConfig | None = None, name: str = "node"
    ) -> AsyncIterator[Node]:
        """Open the session, yield the node, and always close everything on the way out."""
        config = config or RuntimeConfig()
        if config.runtime.tune_malloc:
            tune_malloc()
        session = await asyncio.to_thread(zenoh.open, zenoh_config(config))
        node = cls(session, config, name)
        try:
            if isinstance(node.clock, SimClock):
                node._follow_sim_clock()
            yield node
        finally:
            await node.close()

    async def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        tasks = [t for t in self._tasks if not t.done()]
        for t in tasks:
            t.cancel()
        if tasks:
            await asyncio.gather(*tasks, return_exceptions=True)
        for sub in self._subs:
            sub.close()
        for ent in self._entities:
            with contextlib.suppress(Exception):
                ent.undeclare()
        for tok in self._tokens.values():
            with contextlib.suppress(Exception):
                tok.undeclare()
        with contextlib.suppress(Exception):
            self.session.close()

    def spawn(self, coro: Coroutine[Any, Any, Any], name: str | None = None) -> asyncio.Task[Any]:
        """Run a task owned by the node: cancelled when the node closes; a crash is logged."""
        task = self.loop.create_task(coro, name=name)
        self._tasks.add(task)
        task.add_done_callback(self._task_done)
        return task

    def _task_done(self, task: asyncio.Task[Any]) -> None:
        self._tasks.discard(task)
        if not task.cancelled() and task.exception() is not None:
            exc = task.exception()
            self.log.error(f"task {task.get_name()} failed: {type(exc).__name__}: {exc}")

    # -- keys -----------------------------------------------------------------------------
    def key(self, *parts: str, robot: str | None = None) -> str:
        """`node.key("arm/state")` -> `bw/ugv/arm/state` (namespace and robot from config)."""
        return keys.join(self.namespace, robot or self.robot, *parts)

    # -- pub/sub --------------------------------------------------------------------------
    def publisher(
        self, key: str, msg_type: type[Message], *, express: bool = False, block: bool = False
    ) -> Publisher:
        cc = zenoh.CongestionControl.BLOCK if block else zenoh.CongestionControl.DROP
        encoding = zenoh.Encoding(MSGPACK).with_schema(msg_type.__schema__)
        zpub = self.session.declare_publisher(
            key, encoding=encoding, congestion_control=cc, express=express
        )
        pub = Publisher(zpub, key, msg_type, encoding)
        self._entities.append(pub)
        return pub

    def subscribe(
        self,
        key: str,
        msg_type: type[M],
        *,
        maxsize: int = 16,
        policy: Policy = Policy.DROP_OLDEST,
    ) -> Subscription[M]:
        """Typed subscription; `recv_full()` also gives each sample's key and timestamp."""
        sub: Subscription[M] = Subscription(key, msg_type, self.loop, maxsize, policy, self.log)
        sub.attach(self.session.declare_subscriber(key, sub.zenoh_handler()))
        self._subs.append(sub)
        return sub

    # -- RPC ------------------------------------------------------------------------------
    def serve(
        self, key: str, req_type: type[M], handler: Callable[[M], Awaitable[Message]]
    ) -> None:
        """Answer queries on `key`: decode the request, await the handler, reply.

        A handler's exception goes back to the caller as a RemoteError with its type name.
        """

        def on_query(query: Any) -> None:
            payload = query.payload.to_bytes() if query.payload is not None else b""
            enc = str(query.encoding) if query.encoding is not None else MSGPACK
            self.loop.call_soon_threadsafe(
                self._start_handler, query, key, payload, enc, req_type, handler
            )

        self._entities.append(self.session.declare_queryable(key, on_query, complete=True))

    def _start_handler(
        self,
        query: Any,
        key: str,
        payload: bytes,
        enc: str,
        req_type: type[Message],
        handler: Callable[[Any], Awaitable[Message]],
    ) -> None:
        if self._closed:
            with contextlib.suppress(Exception):
                query.drop()
            return
        self.spawn(self._handle(query, key, payload, enc, req_type, handler), name=f"rpc {key}")

    async def _handle(
        self,
        query: Any,
        key: str,
        payload: bytes,
        enc: str,
        req_type: type[Message],
        handler: Callable[[Any], Awaitable[Message]],
    ) -> None:
        try:
            try:
                req = decode(payload, enc, req_type) if payload else req_type()
            except DecodeError as exc:
                raise DecodeError(f"bad request: {exc}") from None
            resp = await handler(req)
            query.reply(
                key,
                encode(resp),
                encoding=zenoh.Encoding(MSGPACK).with_schema(type(resp).__schema__),
            )
        except asyncio.CancelledError:
            with contextlib.suppress(Exception):
                err = RpcErrorReply(kind="Cancelled", message="service is shutting down")
                query.reply_err(encode(err), encoding=zenoh.Encoding(_ERROR_ENCODING))
            raise
        except Exception as exc:  # the caller gets it as a typed RemoteError
            if not isinstance(exc, BrickworkError):
                self.log.warning(f"rpc {key}: handler raised {type(exc).__name__}: {exc}")
            err = RpcErrorReply(kind=type(exc).__name__, message=str(exc))
            with contextlib.suppress(Exception):
                query.reply_err(encode(err), encoding=zenoh.Encoding(_ERROR_ENCODING))
        finally:
            with contextlib.suppress(Exception):
                query.drop()

    async def call(
        self, key: str, request: Message, resp_type: type[R], *, timeout: float = 5.0
    ) -> R:
        """Call the RPC served on `key`; raises RemoteError, RpcTimeout or DecodeError."""
        t_start = self.loop.time()
        fut: asyncio.Future[Any] = self.loop.create_future()

        def settle(value: Any) -> None:
            if not fut.done():
                fut.set_result(value)

        def on_reply(reply: Any) -> None:
            self.loop.call_soon_threadsafe(settle, reply)

        def on_done() -> None:
            self.loop.call_soon_threadsafe(settle, None)

        self.session.get(
            key,
            zenoh.handlers.Callback(on_reply, on_done),
            payload=encode(request),
            encoding=zenoh.Encoding(MSGPACK).with_schema(type(request).__schema__),
            timeout=timeout,
        )
        try:
            reply = await asyncio.wait_for(fut, timeout + 0.5)
        except TimeoutError:
            raise RpcTimeout(key, timeout) from None
        if reply is None:  # the query finished with no reply: nobody serves the key
            raise RpcTimeout(key, timeout, nobody=self.loop.time() - t_start < timeout * 0.9)
        if reply.ok is not None:
            s = reply.ok
            return decode(s.payload.to_bytes(), str(s.encoding), resp_type)
        err = reply.err
        raw = err.payload.to_bytes()
        mime, schema = split_encoding(str(err.encoding))
        if schema == RpcErrorReply.__schema__:
            e = decode(raw, str(err.encoding), RpcErrorReply)
            raise RemoteError(key, e.kind, e.message)
        text = raw.decode("utf-8", "replace")
        if "timeout" in text.lower():
            raise RpcTimeout(key, timeout)
        raise RemoteError(key, "ZenohError", text)

    # -- presence -------------------------------------------------------------------------
    def declare_presence(self, service: str, status: str | None = None) -> None:
        """A liveliness token `<ns>/presence/<robot>/<service>[/<status>]` while it runs."""
        self.withdraw_presence(service)
        key = keys.presence(self.namespace, self.robot, service)
        if status:
            key = keys.join(key, status)
        self._tokens[service] = self.session.liveliness().declare_token(key)

    def withdraw_presence(self, service: str) -> None:
        tok = self._tokens.pop(service, None)
        if tok is not None:
            with contextlib.suppress(Exception):
                tok.undeclare()

    async def alive(self, robot: str = "*", timeout: float = 1.0) -> list[str]:
        """The services alive now, as `robot/service[/status]` strings."""
        sel = keys.join(keys.presence(self.namespace, robot, "*"), "**")
        base = keys.presence(self.namespace, "", "") + "/"
        replies = await asyncio.to_thread(
            lambda: list(self.session.liveliness().get(sel, timeout=timeout))
        )
        names = []
        for r in replies:
            if r.ok is not None:
                k = str(r.ok.key_expr)
                names.append(k[len(base) :] if k.startswith(base) else k)
        return sorted(set(names))

    def watch_presence(self, robot: str = "*") -> Subscription[Any]:
        """Presence changes as raw samples: kind PUT = appeared, DELETE = vanished."""
        sel = keys.join(keys.presence(self.namespace, robot, "*"), "**")
        sub: Subscription[Any] = Subscription(
            sel, Message, self.loop, 256, Policy.DROP_OLDEST, self.log
        )
        sub.attach(
            self.session.liveliness().declare_subscriber(sel, sub.zenoh_handler(), history=True)
        )
        self._subs.append(sub)
        return sub

    # -- sim clock ------------------------------------------------------------------------
    def _follow_sim_clock(self) -> None:
        clock = self.clock
        assert isinstance(clock, SimClock)
        sub = self.subscribe(
            keys.sim_clock(self.namespace), ClockMsg, maxsize=1, policy=Policy.KEEP_LATEST
        )

        async def follow() -> None:
            async for msg in sub:
                clock.update(msg.time.to_seconds(), msg.rate)

        self.spawn(follow(), name="sim clock")


def wall_time() -> float:
    return time.time()
