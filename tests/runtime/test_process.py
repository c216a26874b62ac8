"""Process-level behaviour: presence on SIGKILL, clean SIGTERM shutdown, systemd notify."""

import asyncio
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from runtime import Node
from runtime.testing import free_tcp_endpoint, loopback_config

pytestmark = pytest.mark.timeout(60)
HERE = Path(__file__).parent
BRICKWORK = [sys.executable, "-c", "import sys; from runtime.cli import main; sys.exit(main())"]


def write_config(tmp_path: Path, connect: str) -> Path:
    cfg = tmp_path / "echo.toml"
    cfg.write_text(
        f"""
[runtime]
robot = "testbot"
[zenoh]
listen = ["tcp/127.0.0.1:0"]
connect = ["{connect}"]
[services.echo]
use = "svc_fixture:Echo"
period = 0.05
"""
    )
    return cfg


def start_service(cfg: Path, env_extra: dict[str, str] | None = None) -> subprocess.Popen:
    env = dict(os.environ, PYTHONPATH=str(HERE), **(env_extra or {}))
    return subprocess.Popen(
        [*BRICKWORK, "run", "echo", "-c", str(cfg)],
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


async def wait_for(pred, timeout: float, what: str):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        value = await pred()
        if value:
            return value
        await asyncio.sleep(0.1)
    raise AssertionError(f"timed out waiting for {what}")


def test_presence_appears_and_vanishes_when_the_process_is_killed(tmp_path):
    ep = free_tcp_endpoint("127.0.0.2")

    async def go():
        async with Node.open(loopback_config(listen=[ep]), name="observer") as obs:
            proc = start_service(write_config(tmp_path, ep))
            try:
                await wait_for(lambda: _has(obs, "testbot/echo"), 20, "echo to appear")
                proc.send_signal(signal.SIGKILL)
                proc.wait(5)
                await wait_for(lambda: _gone(obs, "testbot/echo"), 15, "echo to vanish")
            finally:
                proc.kill()
                proc.wait()

    asyncio.run(go())


async def _has(node, name):
    return name in await node.alive()


async def _gone(node, name):
    return name not in await node.alive()


def test_sigterm_shuts_down_cleanly_within_two_seconds_and_notifies_systemd(tmp_path):
    ep = free_tcp_endpoint("127.0.0.2")
    sock_path = str(tmp_path / "notify.sock")
    sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    sock.bind(sock_path)
    sock.settimeout(0.1)
    proc = start_service(
        write_config(tmp_path, ep), {"NOTIFY_SOCKET": sock_path, "WATCHDOG_USEC": "400000"}
    )
    got: list[str] = []
    try:
        deadline = time.monotonic() + 20
        while time.monotonic() < deadline and got.count("WATCHDOG=1") < 3:
            try:
                got.extend(sock.recv(4096).decode().split("\n"))
            except TimeoutError:
                pass
        assert "READY=1" in got
        assert got.count("WATCHDOG=1") >= 3
        t0 = time.monotonic()
        proc.send_signal(signal.SIGTERM)
        out, err = proc.communicate(timeout=10)
        elapsed = time.monotonic() - t0
        while True:
            try:
                got.extend(sock.recv(4096).decode().split("\n"))
            except TimeoutError:
                break
    finally:
        proc.kill()
        sock.close()
    assert proc.returncode == 0, err
    assert elapsed < 2.0, f"shutdown took {elapsed:.2f} s"
    assert "echo shutdown after" in out
    assert "STOPPING=1" in got


def test_up_runs_shared_and_own_process_services_and_stops_them(tmp_path):
    ep = free_tcp_endpoint("127.0.0.2")
    cfg = tmp_path / "up.toml"
    cfg.write_text(
        f"""
[runtime]
robot = "testbot"
[zenoh]
listen = ["tcp/127.0.0.1:0"]
connect = ["{ep}"]
[services.echo]
use = "svc_fixture:Echo"
[services.echo2]
use = "svc_fixture:Echo2"
process = "own"
stream = "echo2/tick"
"""
    )

    async def go():
        async with Node.open(loopback_config(listen=[ep]), name="observer") as obs:
            env = dict(os.environ, PYTHONPATH=str(HERE))
            proc = subprocess.Popen(
                [*BRICKWORK, "up", str(cfg)],
                env=env,
                stdout=subprocess.PIPE,
                stderr=subprocess.PIPE,
                text=True,
            )
            try:
                await wait_for(lambda: _has(obs, "testbot/echo"), 20, "echo")
                await wait_for(lambda: _has(obs, "testbot/echo2"), 20, "echo2 (own process)")
                proc.send_signal(signal.SIGTERM)
                out, err = proc.communicate(timeout=15)
                assert proc.returncode == 0, err
                assert out.count("echo shutdown after") == 2
                await wait_for(lambda: _gone(obs, "testbot/echo2"), 15, "echo2 to vanish")
            finally:
                proc.kill()
                proc.wait()

    asyncio.run(go())


def test_router_joins_peers_and_relays_for_clients():
    ep = free_tcp_endpoint("127.0.0.4")
    env = dict(os.environ)
    router = subprocess.Popen(
        [*BRICKWORK, "router", "--listen", ep],
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        assert router.stdout.readline().strip() == f"ready {ep}"

        async def go(mode: str):
            # The peers know only the router: it introduces them (they then mesh directly);
            # clients never listen and the router routes their traffic.
            listen = ["tcp/127.0.0.1:0"] if mode == "peer" else []
            a_cfg = loopback_config(listen=listen, connect=[ep])
            b_cfg = loopback_config(listen=listen, connect=[ep])
            a_cfg.zenoh.mode = b_cfg.zenoh.mode = mode
            from runtime import Message

            class Hello(Message):
                __schema__ = "test.process.Hello"
                text: str

            async with Node.open(a_cfg, name="a") as a, Node.open(b_cfg, name="b") as b:
                sub = b.subscribe("bw/test/hello", Hello)
                await asyncio.sleep(0.5)
                a.publisher("bw/test/hello", Hello).put(Hello(text="via router"))
                return (await sub.recv(timeout=5)).text

        assert asyncio.run(go("peer")) == "via router"
        assert asyncio.run(go("client")) == "via router"
        router.send_signal(signal.SIGTERM)
        router.wait(10)
        assert router.returncode == 0
    finally:
        router.kill()
        router.wait()


def test_log_lines_carry_syslog_priorities_under_systemd():
    code = (
        "import logging; from runtime.log import setup_logging; setup_logging('info'); "
        "logging.getLogger('ugv.arm').warning('battery low'); "
        "logging.getLogger('ugv.arm').info('moving')"
    )
    r = subprocess.run(
        [sys.executable, "-c", code],
        capture_output=True,
        text=True,
        timeout=30,
        env=dict(os.environ, INVOCATION_ID="x"),
    )
    assert r.stderr.splitlines() == ["<4>ugv.arm: battery low", "<6>ugv.arm: moving"]
    env = {k: v for k, v in os.environ.items() if k not in ("INVOCATION_ID", "JOURNAL_STREAM")}
    r = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=30, env=env
    )
    assert "WARNING ugv.arm: battery low" in r.stderr
