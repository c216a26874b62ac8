"""`brickwork peer vlp16`: real UDP packets at the sensor's pace, decoded by velodyne_decoder."""

from __future__ import annotations

import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import typer
from typer.testing import CliRunner

pytestmark = pytest.mark.timeout(60)

HOST = "127.0.0.82"  # this helper's loopback allotment: 127.0.0.80-89, ports 24000-24999


def brickwork() -> list[str]:
    exe = Path(sys.executable).with_name("brickwork")
    if not exe.exists():
        pytest.skip("the brickwork command is not installed in this venv")
    return [str(exe)]


@pytest.fixture
def receiver():
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    for port in range(24100, 24200):
        try:
            sock.bind((HOST, port))
            break
        except OSError:
            continue
    sock.settimeout(5.0)
    yield sock, port
    sock.close()


def test_peer_streams_sensor_packets_at_10_hz_and_stops_on_sigterm(receiver):
    vd = pytest.importorskip("velodyne_decoder")
    sock, port = receiver
    proc = subprocess.Popen(
        [*brickwork(), "peer", "vlp16", "--to", f"{HOST}:{port}", "--seed", "3"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        line = proc.stdout.readline().strip()
        assert line == f"ready {HOST}:{port}"
        packets, t0 = [], None
        while len(packets) < 300:
            data = sock.recv(2048)
            t0 = t0 or time.monotonic()
            packets.append(data)
        rate = (len(packets) - 1) / (time.monotonic() - t0)
        assert all(len(p) == 1206 for p in packets)
        assert 250 < rate < 1000  # the sensor's ~754 packets/s, with slack for a busy machine
        decoder = vd.StreamDecoder(vd.Config(model=vd.Model.VLP16))
        clouds = [c for i, p in enumerate(packets) if (c := decoder.decode(i * 1.3e-3, p))]
        assert len(clouds) >= 2
        cloud = clouds[1][1]
        assert len(cloud) > 5000 and set(np.unique(cloud[:, 6]).astype(int)) == set(range(16))
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(timeout=5) == 0
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


def test_bad_options_print_one_error_line_and_exit_2():
    from services.sim.vlp16_cli import register

    app = typer.Typer()
    register(app)
    app.command("other")(lambda: None)  # a second command keeps typer in group mode
    runner = CliRunner()
    for args, msg in [
        (["--to", "localhost"], "--to: 'localhost' is not HOST:PORT"),
        (["--to", "127.0.0.1:99999"], "port 99999 outside 1..65535"),
        (["--scene", "moon"], "--scene: 'moon' is not 'pile', 'wall' or an arena .toml file"),
        (["--target", "roof"], "--target: 'roof' is not 'pile' or 'wall'"),
        (["--rate", "50"], "rate must be in (0, 20] Hz"),
    ]:
        r = runner.invoke(app, ["vlp16", *args])
        assert r.exit_code == 2, (args, r.output)
        lines = [x for x in r.output.splitlines() if x.strip()]
        assert len(lines) == 1 and lines[0].startswith("error: ") and msg in lines[0]
