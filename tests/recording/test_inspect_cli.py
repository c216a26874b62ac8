"""The inspector verbs against a running publisher and RPC server (real sessions, loopback)."""

import asyncio
import json
import subprocess
import sys
import threading

import pytest

from runtime import Message, Node
from runtime.testing import free_tcp_endpoint, loopback_config

pytestmark = pytest.mark.timeout(90)
CLI = [sys.executable, "-c", "import sys; from runtime.cli import main; sys.exit(main())"]


class Status(Message):
    __schema__ = "test.inspect.Status"
    seq: int
    pose: dict[str, float]
    samples: list[float]


class AddReq(Message):
    __schema__ = "test.inspect.AddReq"
    a: int
    b: int


class AddResp(Message):
    __schema__ = "test.inspect.AddResp"
    sum: int


@pytest.fixture(scope="module")
def live_system():
    ep = free_tcp_endpoint("127.0.0.3")
    ready = threading.Event()
    stop = threading.Event()

    async def serve():
        async with Node.open(loopback_config(listen=[ep], robot="ugv"), name="fixture") as node:
            pub = node.publisher(node.key("fixture/status"), Status)

            async def add(req: AddReq) -> AddResp:
                if req.a < 0:
                    raise ValueError("a must be >= 0")
                return AddResp(sum=req.a + req.b)

            node.serve(node.key("fixture/rpc/add"), AddReq, add)
            node.declare_presence("fixture")
            ready.set()
            n = 0
            while not stop.is_set():
                pub.put(Status(seq=n, pose={"x": 1.0, "y": 2.0}, samples=[0.5] * 40))
                n += 1
                await asyncio.sleep(0.02)  # 50 Hz

    th = threading.Thread(target=lambda: asyncio.run(serve()), daemon=True)
    th.start()
    ready.wait(10)
    yield ep
    stop.set()
    th.join(10)


def cli(*args: str, timeout: float = 30) -> subprocess.CompletedProcess:
    return subprocess.run([*CLI, *args], capture_output=True, text=True, timeout=timeout)


def test_topic_list_shows_key_and_schema(live_system):
    r = cli("topic", "list", "-v", "-e", live_system)
    assert r.returncode == 0, r.stderr
    assert "bw/ugv/fixture/status  [test.inspect.Status]" in r.stdout


def test_topic_echo_once_field_and_no_arr(live_system):
    r = cli("topic", "echo", "bw/ugv/fixture/status", "--once", "--no-arr", "-e", live_system)
    assert r.returncode == 0, r.stderr
    body = json.loads(r.stdout.split("\n", 1)[1])
    assert body["pose"] == {"x": 1.0, "y": 2.0}
    assert body["samples"] == "<array of 40>"
    r = cli(
        "topic", "echo", "bw/ugv/fixture/status", "--once", "--field", "pose.y", "-e", live_system
    )
    assert r.stdout.strip().endswith("2.0")
    r = cli(
        "topic", "echo", "bw/ugv/fixture/status", "--once", "--field", "pose.q", "-e", live_system
    )
    assert r.returncode == 1 and "no field 'q'" in r.stderr


def test_topic_hz_and_bw(live_system):
    r = cli("topic", "hz", "bw/ugv/fixture/status", "--duration", "2.5", "-e", live_system)
    assert r.returncode == 0, r.stderr
    rates = [float(line.split(":")[1]) for line in r.stdout.splitlines() if "average rate" in line]
    assert rates and 35 < rates[-1] < 60
    r = cli("topic", "bw", "bw/ugv/fixture/status", "--duration", "2.5", "-e", live_system)
    assert r.returncode == 0 and "KB/s from" in r.stdout


def test_node_list_and_call(live_system):
    r = cli("node", "list", "-e", live_system)
    assert r.returncode == 0, r.stderr
    assert "ugv/fixture" in r.stdout.split()
    r = cli("call", "bw/ugv/fixture/rpc/add", '{"a": 2, "b": 40}', "-e", live_system)
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout) == {"sum": 42}
    r = cli("call", "bw/ugv/fixture/rpc/add", '{"a": -1, "b": 0}', "-e", live_system)
    assert r.returncode == 1 and "remote ValueError: a must be >= 0" in r.stderr
    r = cli("call", "bw/ugv/fixture/rpc/add", "{not json", "-e", live_system)
    assert r.returncode == 1 and "not valid JSON" in r.stderr
    r = cli("call", "bw/ugv/nobody/rpc/x", "{}", "--timeout", "0.5", "-e", live_system)
    assert r.returncode == 1 and "no reply" in r.stderr
