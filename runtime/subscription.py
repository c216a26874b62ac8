"""A subscription as an async iterator over one of Zenoh's own channels.

Samples queue in a Zenoh channel on the Rust side (a FIFO for `Policy.BLOCK`, a ring for the
dropping policies), so Zenoh's threads never take the GIL: a Python callback per sample, on
the thread Zenoh runs callbacks from, cost the consumer about a third of its throughput in
GIL hand-offs. The consumer drains the channel with `try_recv` on the event loop. When the
channel is empty it hands the GIL away a few times (a stream's next sample is usually on its
way), then asks the subscription's waiter thread to block in the channel's `recv` (which
releases the GIL) and sleeps until that thread hands it the sample: one wake-up per batch,
never one per sample. While the waiter is out, the consumer takes nothing from the channel
itself, so samples stay in order.

The payload is copied out and decoded on the consumer side (large payloads stay fast because
`Node.open` keeps freed memory in the process: `runtime.memory`). A sample that fails to
decode is counted, logged (rate-limited) and skipped, and the subscription goes on.
"""

from __future__ import annotations

import asyncio
import contextlib
import enum
import logging
import threading
import time
from typing import Any, Generic, TypeVar

import msgspec
import zenoh

from .errors import BrickworkError, DecodeError
from .messages import MSGPACK, Message, decode

M = TypeVar("M", bound=Message)


_SPINS = 4  # GIL hand-offs to the Zenoh thread before a consumer sleeps on an empty buffer


class Policy(enum.Enum):
    """What a full subscription queue does with the next sample."""

    KEEP_LATEST = "keep_latest"  # conflate: the consumer always gets the newest sample only
    DROP_OLDEST = "drop_oldest"  # FIFO of maxsize, overflow evicts the oldest
    BLOCK = "block"  # FIFO of maxsize, the Zenoh thread waits (back-pressure)


_TIMEOUT = object()


class SubscriptionClosed(BrickworkError):
    """The subscription (or its node) was closed while waiting."""


class Received(Generic[M]):
    """A decoded sample with its metadata."""

    __slots__ = ("msg", "key", "timestamp", "receive_time")

    def __init__(self, msg: M, key: str, timestamp: Any, receive_time: float) -> None:
        self.msg = msg
        self.key = key
        self.timestamp = timestamp
        self.receive_time = receive_time


class _RateLimitedLog:
    def __init__(self, log: logging.Logger, period: float = 5.0) -> None:
        self._log = log
        self._period = period
        self._last = -1e9
        self._suppressed = 0

    def warning(self, msg: str) -> None:
        now = time.monotonic()
        if now - self._last >= self._period:
            extra = f" ({self._suppressed} more suppressed)" if self._suppressed else ""
            self._log.warning(msg + extra)
            self._last = now
            self._suppressed = 0
        else:
            self._suppressed += 1


class Subscription(Generic[M]):
    """Typed, bounded subscription. Iterate it with `async for`, or `await recv()`.

    Made by `Node.subscribe`: it declares the Zenoh subscriber with `zenoh_handler()` and
    hands it over with `attach()`.
    """

    def __init__(
        self,
        key: str,
        msg_type: type[M],
        loop: asyncio.AbstractEventLoop,
        maxsize: int,
        policy: Policy,
        log: logging.Logger,
    ) -> None:
        if maxsize < 1:
            raise ValueError("maxsize must be >= 1")
        self.key = key
        self.msg_type = msg_type
        self.maxsize = 1 if policy is Policy.KEEP_LATEST else maxsize
        self.policy = policy
        self._loop = loop
        self._zenoh_sub: Any = None
        self._try_recv: Any = None
        self._recv: Any = None
        # The waiter thread: the consumer releases `_ask` when it wants to sleep; the thread
        # blocks in the channel's recv and hands the sample over through `_deliver`.
        self._ask = threading.Lock()
        self._ask.acquire()
        self._thread: threading.Thread | None = None
        self._out = False  # the waiter thread is receiving: the consumer must not take
        self._handed: Any = None  # the sample the waiter thread received
        self._direct = True  # neither: the consumer takes from the channel itself
        self._waiter: asyncio.Future[None] | None = None
        self._closed = False
        self.decode_errors = 0
        self._bad_log = _RateLimitedLog(log)
        self._fast_encoding = zenoh.Encoding(MSGPACK).with_schema(msg_type.__schema__)
        self._fast_decoder = msgspec.msgpack.Decoder(msg_type)
        # FIFO streams spin before sleeping; a latest-value subscription (a clock, a pose)
        # wants its sample now, not after other threads had the GIL for a switch interval
        self._spins = 0 if policy is Policy.KEEP_LATEST else _SPINS

    def zenoh_handler(self) -> Any:
        """The Zenoh channel to declare the subscriber with: its size and overflow policy."""
        if self.policy is Policy.BLOCK:
            return zenoh.handlers.FifoChannel(self.maxsize)
        return zenoh.handlers.RingChannel(self.maxsize)

    def attach(self, zenoh_sub: Any) -> None:
        """Take the Zenoh subscriber declared with `zenoh_handler()`."""
        self._zenoh_sub = zenoh_sub
        handler = zenoh_sub.handler
        self._try_recv = handler.try_recv
        self._recv = handler.recv

    # -- the waiter thread ----------------------------------------------------------------
    def _wait_loop(self) -> None:
        recv = self._recv
        while True:
            self._ask.acquire()
            if self._closed:
                break
            try:
                sample = recv()  # blocks with the GIL released
            except Exception:  # zenoh.ZError: undeclared, or the session closed
                self._closed = True
                sample = None
            try:
                self._loop.call_soon_threadsafe(self._deliver, sample)
            except RuntimeError:  # loop already closed during shutdown
                break
            if sample is None:
                break

    # -- event loop -----------------------------------------------------------------------
    def _deliver(self, sample: Any) -> None:
        self._out = False
        self._handed = sample
        w = self._waiter
        if w is not None and not w.done():
            w.set_result(None)

    def _take(self) -> Any:
        """A sample without waiting, or None."""
        if self._direct:
            try:
                return self._try_recv()
            except zenoh.ZError:  # undeclared, or the session closed
                self._closed = True
                return None
        sample = self._handed
        if sample is not None:
            self._handed = None
            self._direct = True
            if self.policy is Policy.KEEP_LATEST:  # newer ones may have come meanwhile
                while (newer := self._take()) is not None:
                    sample = newer
        return sample

    def _decode(self, sample: Any) -> M | None:
        payload = sample.payload.to_bytes()
        encoding = sample.encoding
        try:
            if encoding == self._fast_encoding:
                try:
                    return self._fast_decoder.decode(payload)
                except (msgspec.DecodeError, msgspec.ValidationError) as exc:
                    raise DecodeError(f"{self.msg_type.__schema__}: {exc}") from None
            return decode(payload, str(encoding), self.msg_type)
        except DecodeError as exc:
            self.decode_errors += 1
            self._bad_log.warning(f"{self.key}: dropped a bad sample on {sample.key_expr}: {exc}")
            return None

    @staticmethod
    def _expire(fut: asyncio.Future[Any]) -> None:
        if not fut.done():
            fut.set_result(_TIMEOUT)

    async def recv_sample(self, timeout: float | None = None) -> tuple[bytes, str, str, Any, Any]:
        """The next sample, not decoded: (payload, encoding, key_expr, timestamp, kind)."""
        s = await self._next_sample(timeout)
        return (s.payload.to_bytes(), str(s.encoding), str(s.key_expr), s.timestamp, s.kind)

    async def _next_sample(self, timeout: float | None) -> Any:
        loop = self._loop
        deadline = None if timeout is None else loop.time() + timeout
        spins = 0
        while True:
            sample = self._take()
            if sample is not None:
                return sample
            if self._closed:
                raise SubscriptionClosed(f"{self.key}: subscription closed")
            if not self._out:
                if spins < self._spins:
                    # Hand the GIL and the core away for a moment before going to sleep:
                    # under a stream the next sample is usually on its way, and sleeping
                    # costs two thread wake-ups.
                    spins += 1
                    time.sleep(0)
                    continue
                if self._thread is None:
                    self._thread = threading.Thread(
                        target=self._wait_loop, name=f"bw-sub {self.key}", daemon=True
                    )
                    self._thread.start()
                self._out = True
                self._direct = False
                self._ask.release()
            fut = loop.create_future()
            self._waiter = fut
            handle = None
            if deadline is not None:
                remaining = deadline - loop.time()
                if remaining <= 0:
                    self._waiter = None
                    raise TimeoutError(f"{self.key}: nothing received within {timeout:g} s")
                handle = loop.call_later(remaining, self._expire, fut)
            try:
                result = await fut
            finally:
                self._waiter = None
                if handle is not None:
                    handle.cancel()
            if result is _TIMEOUT and self._handed is None:
                raise TimeoutError(f"{self.key}: nothing received within {timeout:g} s")

    async def recv_full(self, timeout: float | None = None) -> Received[M]:
        """The next sample that decodes, with its key, Zenoh timestamp and receive time."""
        while True:
            sample = await self._next_sample(timeout)
            msg = self._decode(sample)
            if msg is not None:
                return Received(msg, str(sample.key_expr), sample.timestamp, time.time())

    async def recv(self, timeout: float | None = None) -> M:
        """The next message that decodes. Raises TimeoutError after `timeout` seconds."""
        while True:
            # fast path, inlined: a sample waiting in the channel, of the expected encoding
            sample = None
            if self._direct:
                try:
                    sample = self._try_recv()
                except zenoh.ZError:  # undeclared, or the session closed
                    self._closed = True
            if sample is None:
                sample = await self._next_sample(timeout)
            if sample.encoding == self._fast_encoding:
                try:
                    return self._fast_decoder.decode(sample.payload.to_bytes())
                except (msgspec.DecodeError, msgspec.ValidationError):
                    pass  # _decode counts and reports it
            msg = self._decode(sample)
            if msg is not None:
                return msg

    def latest(self) -> M | None:
        """The newest buffered message, without waiting (None if nothing new)."""
        last = None
        while (sample := self._take()) is not None:
            last = sample
        return None if last is None else self._decode(last)

    def __aiter__(self) -> Subscription[M]:
        return self

    async def __anext__(self) -> M:
        try:
            return await self.recv()
        except SubscriptionClosed:
            raise StopAsyncIteration from None

    def close(self) -> None:
        self._closed = True
        if self._zenoh_sub is not None:
            try:
                self._zenoh_sub.undeclare()  # the waiter thread's recv raises and it ends
            except Exception:  # session already closed
                pass
            self._zenoh_sub = None
        if self._thread is not None and not self._out:
            with contextlib.suppress(RuntimeError):  # closed twice
                self._ask.release()  # the waiter thread is parked on `_ask`: let it see closed
        if self._waiter is not None:
            with contextlib.suppress(RuntimeError):  # loop already closed during shutdown
                self._loop.call_soon_threadsafe(self._wake)

    def _wake(self) -> None:
        w = self._waiter
        if w is not None and not w.done():
            w.set_result(None)
