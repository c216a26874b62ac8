"""Typed pub/sub over two real Zenoh sessions on loopback."""

import asyncio

import pytest
import zenoh

from runtime import Message, Policy
from runtime.messages import encode
from runtime.testing import node_pair


class Ping(Message):
    __schema__ = "test.pubsub.Ping"
    seq: int
    note: str = ""
    blob: bytes = b""


class Other(Message):
    __schema__ = "test.pubsub.Other"
    value: float


pytestmark = pytest.mark.timeout(30)


def test_typed_round_trip_keeps_values_and_order():
    async def go():
        async with node_pair() as (a, b):
            sub = b.subscribe("bw/test/ping", Ping, maxsize=100)
            await asyncio.sleep(0.2)
            pub = a.publisher("bw/test/ping", Ping, block=True)
            sent = [Ping(seq=i, note=f"n{i}", blob=bytes([i]) * 10) for i in range(50)]
            for m in sent:
                pub.put(m)
            got = [await sub.recv(timeout=5) for _ in sent]
            assert got == sent

    asyncio.run(go())


@pytest.mark.parametrize("policy", [Policy.KEEP_LATEST, Policy.DROP_OLDEST, Policy.BLOCK])
def test_flood_into_small_queue(policy):
    n = 2000

    async def go():
        async with node_pair() as (a, b):
            sub = b.subscribe("bw/test/flood", Ping, maxsize=4, policy=policy)
            await asyncio.sleep(0.2)
            pub = a.publisher("bw/test/flood", Ping, block=True)
            for i in range(n):
                pub.put(Ping(seq=i))
            await asyncio.sleep(0.5)  # the consumer was not reading: the queue overflowed
            got = []
            if policy is Policy.BLOCK:
                # Back-pressure: nothing is lost, the consumer drains everything in order.
                while len(got) < n:
                    got.append((await sub.recv(timeout=5)).seq)
                assert got == list(range(n))
            elif policy is Policy.KEEP_LATEST:
                assert (await sub.recv(timeout=5)).seq == n - 1
            else:
                for _ in range(4):
                    got.append((await sub.recv(timeout=5)).seq)
                assert got == list(range(n - 4, n))
            # nothing else is queued: the next receive waits, and gets the next sample
            with pytest.raises(TimeoutError):
                await sub.recv(timeout=0.2)
            pub.put(Ping(seq=n))
            assert (await sub.recv(timeout=5)).seq == n

    asyncio.run(go())


def test_malformed_samples_are_counted_and_the_subscriber_goes_on():
    async def go():
        async with node_pair() as (a, b):
            sub = b.subscribe("bw/test/bad", Ping, maxsize=32)
            await asyncio.sleep(0.2)
            s = a.session
            key = "bw/test/bad"
            s.put(
                key,
                b"{not json",
                encoding=zenoh.Encoding("application/json").with_schema("test.pubsub.Ping"),
            )
            s.put(
                key,
                b'{"seq": 1}',
                encoding=zenoh.Encoding("application/json").with_schema("test.pubsub.Other"),
            )
            s.put(key, b'{"seq": "one"}', encoding=zenoh.Encoding("application/json"))
            s.put(key, b"\xc1\xff\x00garbage", encoding=zenoh.Encoding("application/msgpack"))
            s.put(key, encode(Other(value=1.0)), encoding=zenoh.Encoding("application/msgpack"))
            s.put(
                key,
                b'{"seq": 7, "note": "json ok"}',
                encoding=zenoh.Encoding("application/json").with_schema("test.pubsub.Ping"),
            )
            a.publisher(key, Ping).put(Ping(seq=8))
            first = await sub.recv(timeout=5)
            second = await sub.recv(timeout=5)
            assert (first.seq, first.note) == (7, "json ok")
            assert second.seq == 8
            assert sub.decode_errors == 5

    asyncio.run(go())


def test_recv_timeout_names_the_key():
    async def go():
        async with node_pair() as (_a, b):
            sub = b.subscribe("bw/test/silent", Ping)
            with pytest.raises(TimeoutError, match="bw/test/silent"):
                await sub.recv(timeout=0.2)

    asyncio.run(go())


@pytest.mark.parametrize("policy", [Policy.KEEP_LATEST, Policy.DROP_OLDEST, Policy.BLOCK])
def test_a_sample_after_a_timeout_is_not_lost_and_closing_ends_the_waiter(policy):
    """A receive that timed out leaves the subscription's waiter thread in Zenoh's recv: the
    next sample still arrives, in order, and closing the node ends that thread."""

    async def go():
        async with node_pair() as (a, b):
            sub = b.subscribe("bw/test/late", Ping, maxsize=8, policy=policy)
            await asyncio.sleep(0.2)
            with pytest.raises(TimeoutError):
                await sub.recv(timeout=0.1)
            pub = a.publisher("bw/test/late", Ping, block=True)
            pub.put(Ping(seq=1))
            pub.put(Ping(seq=2))
            await asyncio.sleep(0.2)
            got = [(await sub.recv(timeout=5)).seq]
            if policy is not Policy.KEEP_LATEST:
                got.append((await sub.recv(timeout=5)).seq)
                assert got == [1, 2]
            else:
                assert got == [2]  # the newest only
            with pytest.raises(TimeoutError):
                await sub.recv(timeout=0.1)  # the waiter thread is in recv again
            waiter = sub._thread
            assert waiter is not None and waiter.is_alive()
        waiter.join(2)
        assert not waiter.is_alive()
        with pytest.raises(StopAsyncIteration):
            await sub.__anext__()

    asyncio.run(go())
