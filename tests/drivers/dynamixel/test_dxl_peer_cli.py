"""`brickwork peer dynamixel` runs in its own process and answers a plain dynamixel-sdk."""

from __future__ import annotations

import signal
import subprocess
import sys
from pathlib import Path

import dynamixel_sdk as sdk
import pytest
import typer
from typer.testing import CliRunner

from drivers.dynamixel.cli import parse_servos, register

pytestmark = pytest.mark.timeout(30)

BRICKWORK = str(Path(sys.executable).parent / "brickwork")  # the installed command


def ping(ph: sdk.PacketHandler, port: sdk.PortHandler, dxl_id: int) -> int:
    # The SDK waits ~34 ms for a reply; on this shared 2-core machine under a load of 10 the
    # peer process is sometimes not scheduled in time, so allow what the driver allows: a retry.
    for _ in range(3):
        model, comm, _ = ph.ping(port, dxl_id)
        if comm == sdk.COMM_SUCCESS:
            return model
    return -1


def test_default_peer_answers_ping_with_each_model_and_stops_on_sigterm(tmp_path) -> None:
    link = tmp_path / "ttyDXL"
    proc = subprocess.Popen(
        [BRICKWORK, "peer", "dynamixel", "--link", str(link)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        line = proc.stdout.readline().strip()
        assert line.startswith("ready /dev/pts/"), line
        port = sdk.PortHandler(str(link))
        assert port.openPort()
        ph = sdk.PacketHandler(2.0)
        models = [ping(ph, port, i) for i in range(1, 8)]
        port.closePort()
        assert models == [54024] * 4 + [35072] * 3
    finally:
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(timeout=5) == 0
    assert not link.exists()


def test_bad_servo_list_is_one_line_error_and_exit_2() -> None:
    app = typer.Typer()
    register(app)
    result = CliRunner().invoke(app, ["--servos", "1-4:H54-200-S500-RA"])
    assert result.exit_code == 2
    out = result.stderr if result.stderr_bytes is not None else result.output
    assert "error: --servos: unknown model 'H54-200-S500-RA'" in out
    assert "Traceback" not in result.output


def test_servo_list_parses_ranges_and_rejects_duplicates() -> None:
    table = parse_servos("1-2:H54-200-S500-R, 9:L42-10-S300-R")
    assert [(i, m.number) for i, m in table] == [(1, 54024), (2, 54024), (9, 35072)]
    with pytest.raises(ValueError, match="ID 2 given twice"):
        parse_servos("1-2:H54-200-S500-R,2:L42-10-S300-R")
