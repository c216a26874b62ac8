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
