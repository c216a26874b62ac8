"""`brickwork peer autopilot`: bad input gives one error line; a plain mavsdk script can fly it."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
import typer
from typer.testing import CliRunner

from drivers.mavlink.cli import register

pytestmark = pytest.mark.timeout(40)
HOST, PORT = "127.0.0.46", 14660


def app() -> typer.Typer:
    a = typer.Typer(add_completion=False)
    register(a)

    @a.callback()
    def _root() -> None:
        pass

    return a


@pytest.mark.parametrize(
    "args, code, message",
    [
        (["--time-scale", "0"], 2, "error: --wind must be >= 0 and --time-scale > 0"),
        (["--mavlink", "udpin://0.0.0.0:14661"], 1, "refusing to bind all interfaces"),
        (["--mavlink", "tcp://127.0.0.46:5760"], 1, "expected udpin://HOST:PORT"),
        (["--home", "1,2"], 2, "three comma-separated numbers"),
    ],
)
def test_bad_arguments_give_one_error_line_and_a_nonzero_exit(args, code, message):
    result = CliRunner().invoke(app(), ["autopilot", *args])
    assert result.exit_code == code
    assert message in result.output
    assert "Traceback" not in result.output


PLAIN_CLIENT = textwrap.dedent(f"""
    import asyncio
    from mavsdk.asyncio import Mavsdk, Configuration, ComponentType
    from mavsdk.asyncio.plugins.action import ActionAsync
    from mavsdk.asyncio.plugins.telemetry import TelemetryAsync

    async def main():
        m = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
        await m.add_any_connection("udpin://{HOST}:{PORT}")
        s = await m.first_autopilot(timeout_s=10)
        tel, act = TelemetryAsync(s), ActionAsync(s)
        print("FOUND", s is not None, flush=True)
        await act.arm()
        await act.set_takeoff_altitude(2.5)
        await act.takeoff()
        print("TAKEOFF", flush=True)
        async for p in tel.subscribe_position():
            if p.relative_altitude_m > 2.45:
                break
        print("ALT", p.relative_altitude_m, round(p.latitude_deg, 5), flush=True)
        m.destroy()

    asyncio.run(main())
""")


def test_brickwork_peer_autopilot_prints_ready_and_a_plain_mavsdk_script_takes_off():
    brickwork = Path(sys.executable).with_name("brickwork")
    if not brickwork.exists():
        pytest.skip("the brickwork command is not installed in this environment")
    peer = subprocess.Popen(
        [
            str(brickwork),
            "peer",
            "autopilot",
            "--mavlink",
            f"udpout://{HOST}:{PORT}",
            "--time-scale",
            "3",
        ],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        stderr=subprocess.DEVNULL,
        text=True,
    )
    try:
        assert peer.stdout is not None
        first = peer.stdout.readline()
        while first.startswith("{"):  # events may come before the ready line
            first = peer.stdout.readline()
        assert first.strip() == f"ready udpout://{HOST}:{PORT}"
        try:
            out = subprocess.run(
                [sys.executable, "-c", PLAIN_CLIENT],
                capture_output=True,
                text=True,
                timeout=30,
                env={**os.environ},
            )
        except subprocess.TimeoutExpired as e:
            raise AssertionError(f"plain client hung; its output: {e.stdout!r}") from None
        alt_line = [line for line in out.stdout.splitlines() if line.startswith("ALT")]
        assert alt_line, (out.stdout[-800:], out.stderr[-800:])
        _, alt, lat = alt_line[0].split()
        assert 2.45 <= float(alt) < 2.7 and abs(float(lat) - 24.419) < 1e-3
    finally:
        assert peer.stdin is not None
        peer.stdin.write('{"cmd": "quit"}\n')
        peer.stdin.flush()
        try:
            peer.wait(timeout=5)
        except subprocess.TimeoutExpired:
            peer.kill()
            peer.wait()
