"""RPC over queryables: result, remote error, timeout."""

import asyncio

import pytest

from runtime import Message, RemoteError, RpcTimeout
from runtime.testing import node_pair

pytestmark = pytest.mark.timeout(30)


class Req(Message):
    __schema__ = "test.rpc.Req"
    x: int


class Resp(Message):
    __schema__ = "test.rpc.Resp"
    y: int


class Boom(Exception):
    pass


def test_rpc_result_remote_error_and_timeout():
    async def go():
        async with node_pair() as (server, client):

            async def double(req: Req) -> Resp:
                if req.x < 0:
                    raise Boom(f"negative input {req.x}")
                await asyncio.sleep(0.01)
                return Resp(y=2 * req.x)

            async def slow(req: Req) -> Resp:
                await asyncio.sleep(5)
                return Resp(y=0)

            server.serve("bw/test/rpc/double", Req, double)
            server.serve("bw/test/rpc/slow", Req, slow)
            await asyncio.sleep(0.3)
            assert (await client.call("bw/test/rpc/double", Req(x=21), Resp)).y == 42
            results = await asyncio.gather(
                *(client.call("bw/test/rpc/double", Req(x=i), Resp) for i in range(20))
            )
            assert [r.y for r in results] == [2 * i for i in range(20)]
            with pytest.raises(RemoteError) as err:
                await client.call("bw/test/rpc/double", Req(x=-1), Resp)
            assert err.value.kind == "Boom"
            assert "negative input -1" in str(err.value)
            with pytest.raises(RpcTimeout, match="bw/test/rpc/slow"):
                await client.call("bw/test/rpc/slow", Req(x=1), Resp, timeout=0.3)
            with pytest.raises(RpcTimeout, match="bw/test/rpc/nobody: no service answered"):
                await client.call("bw/test/rpc/nobody", Req(x=1), Resp, timeout=0.3)

    asyncio.run(go())


def test_bad_request_type_comes_back_as_remote_error():
    async def go():
        async with node_pair() as (server, client):

            async def handler(req: Req) -> Resp:
                return Resp(y=req.x)

            server.serve("bw/test/rpc/typed", Req, handler)
            await asyncio.sleep(0.3)
            with pytest.raises(RemoteError) as err:
                await client.call("bw/test/rpc/typed", Resp(y=1), Resp)
            assert err.value.kind == "DecodeError"

    asyncio.run(go())
