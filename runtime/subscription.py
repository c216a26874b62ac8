"""A subscription as an async iterator, bridged from Zenoh's callback thread.

The Zenoh callback only appends the sample to a bounded buffer and wakes the event loop when
the consumer is waiting and no wake-up is pending: one `call_soon_threadsafe` per batch, not
per sample. The callback touches nothing of the sample: every attribute read crosses into
Rust and holds the GIL the consumer needs (reading payload, encoding, key, timestamp and kind
there halved the throughput). The buffer holds at most `maxsize` Zenoh samples, as Zenoh's own
FIFO handler does; the payload is copied out and decoded on the consumer side (large
payloads stay fast because `Node.open` keeps freed memory in the process: `runtime.memory`).
A sample that fails to decode is counted, logged (rate-limited) and skipped, and the subscription goes on.
"""

from __future__ import annotations

import asyncio
import collections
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
    """Typed, bounded subscription. Iterate it with `async for`, or `await recv()`."""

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
        self._buf: collections.deque[Any] = collections.deque()
        self._lock = threading.Lock()
        self._not_full = threading.Condition(self._lock)
        self._waiter: asyncio.Future[None] | None = None
        self._wake_pending = False
        self._producer_waiting = False
        self._closed = False
        self._zenoh_sub: Any = None
        self.received = 0
        self.dropped = 0
        self.decode_errors = 0
        self._bad_log = _RateLimitedLog(log)
        self._fast_encoding = zenoh.Encoding(MSGPACK).with_schema(msg_type.__schema__)
        self._fast_decoder = msgspec.msgpack.Decoder(msg_type)
        # FIFO streams spin before sleeping; a latest-value subscription (a clock, a pose)
        # wants its sample now, not after other threads had the GIL for a switch interval
        self._spins = 0 if policy is Policy.KEEP_LATEST else _SPINS

    # -- Zenoh thread ---------------------------------------------------------------------
    # Lock-free on the hot path: deque append/popleft are atomic, and the consumer publishes
    # its waiter *before* re-checking the buffer, so a sample is never left without a wake-up.
    def _on_sample(self, sample: Any) -> None:
        if self._closed:
            return
        buf = self._buf
        if len(buf) >= self.maxsize:
            if self.policy is Policy.BLOCK:
                with self._not_full:
                    self._producer_waiting = True
                    while len(buf) >= self.maxsize and not self._closed:
                        self._not_full.wait(0.1)
                    self._producer_waiting = False
                if self._closed:
                    return
            else:
                try:
                    buf.popleft()
                    self.dropped += 1
                except IndexError:  # the consumer emptied it meanwhile
                    pass
        buf.append(sample)
        self.received += 1
        if self._waiter is not None and not self._wake_pending:
            self._wake_pending = True
            try:
                self._loop.call_soon_threadsafe(self._wake)
            except RuntimeError:  # loop already closed during shutdown
                pass

    # -- event loop -----------------------------------------------------------------------
    def _wake(self) -> None:
        self._wake_pending = False
        w = self._waiter
        if w is not None and not w.done():
            w.set_result(None)

    def _pop(self) -> Any:
        try:
            sample = self._buf.popleft()
        except IndexError:
            return None
        if self._producer_waiting:
            with self._not_full:
                self._not_full.notify()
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
        buf = self._buf
        loop = self._loop
        deadline = None if timeout is None else loop.time() + timeout
        spins = 0
        while True:
            if buf:
                sample = self._pop()
                if sample is not None:
                    return sample
            if self._closed:
                raise SubscriptionClosed(f"{self.key}: subscription closed")
            if spins < self._spins:
                # Hand the GIL to Zenoh's callback thread for a moment before going to sleep:
                # under a stream the next sample is usually there, and sleeping would cost a
                # wake-up (a self-pipe write and an epoll round) per sample instead of per batch.
                spins += 1
                time.sleep(0)
                continue
            fut = loop.create_future()
            self._waiter = fut
            if buf:  # arrived between the check and publishing the waiter
                self._waiter = None
                continue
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
            if result is _TIMEOUT and not buf:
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
        buf = self._buf
        while True:
            # fast path, inlined: a buffered sample of the expected encoding
            try:
                sample = buf.popleft()
            except IndexError:
                sample = await self._next_sample(timeout)
            else:
                if self._producer_waiting:
                    with self._not_full:
                        self._not_full.notify()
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
        while self._buf:
            try:
                last = self._buf.popleft()
            except IndexError:
                break
        if self.policy is Policy.BLOCK:
            with self._not_full:
                self._not_full.notify_all()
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
        with self._not_full:
            self._not_full.notify_all()
        w = self._waiter
        if self._zenoh_sub is not None:
            try:
                self._zenoh_sub.undeclare()
            except Exception:  # session already closed
                pass
            self._zenoh_sub = None
        if w is not None and not w.done():
            try:
                self._loop.call_soon_threadsafe(self._wake)
            except RuntimeError:
                pass
