"""`brickwork peer ur`: prints `ready <host>`, answers plain ur-rtde from another process, stops on SIGINT."""

from __future__ import annotations

import os
import select
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import rtde_control
import rtde_receive
import typer
from typer.testing import CliRunner

from drivers.ur import kinematics as kin
from drivers.ur.cli import register

HOST = "127.0.0.23"
BRICKWORK = Path(sys.executable).with_name("brickwork")
pytestmark = pytest.mark.timeout(60)


def test_peer_ur_serves_ur_rtde_and_exits_cleanly_on_sigint():
    proc = subprocess.Popen(
        [str(BRICKWORK), "peer", "ur", "--host", HOST, "--time-scale", "10"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        ready, _, _ = select.select([proc.stdout], [], [], 20)
        assert ready and proc.stdout.readline().strip() == f"ready {HOST}"
        r = rtde_receive.RTDEReceiveInterface(HOST, 125.0)
        c = rtde_control.RTDEControlInterface(HOST, 125.0)
        try:
            q = [0.4, -1.2, 1.3, -1.6, -1.5, 0.1]
            assert c.moveJ(q, 1.05, 1.4)
            assert np.linalg.norm(np.subtract(r.getActualTCPPose()[:3], kin.forward(q)[:3])) < 1e-3
        finally:
            c.stopScript()
            c.disconnect()
            r.disconnect()
        proc.send_signal(signal.SIGINT)
        assert proc.wait(10) == 0
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        proc.stdout.close()
        proc.stderr.close()


def _app() -> typer.Typer:
    app = typer.Typer()
    register(app)

    @app.command("other")
    def other() -> None:  # a second command keeps typer from flattening `ur` into the app
        pass

    return app


def test_bad_arguments_are_one_line_errors():
    runner = CliRunner()
    for args, text in [
        (["ur", "--host", "10.0.0.1"], "not a loopback address"),
        (["ur", "--host", "robot"], "is not an IP address"),
        (["ur", "--host", HOST, "--time-scale", "0"], "--time-scale must be > 0"),
    ]:
        res = runner.invoke(_app(), args)
        assert res.exit_code == 2
        assert text in res.output and "Traceback" not in res.output


def test_a_taken_address_is_a_one_line_error():
    # A second peer on an address whose ports are in use (first peer still running) fails clearly.
    env = dict(os.environ)
    first = subprocess.Popen(
        [str(BRICKWORK), "peer", "ur", "--host", "127.0.0.25"],
        stdout=subprocess.PIPE,
        text=True,
        env=env,
    )
    try:
        ready, _, _ = select.select([first.stdout], [], [], 20)
        assert ready and first.stdout.readline().startswith("ready")
        res = subprocess.run(
            [str(BRICKWORK), "peer", "ur", "--host", "127.0.0.25"],
            capture_output=True,
            text=True,
            timeout=20,
        )
        assert res.returncode == 1
        assert res.stderr.strip().startswith("error: fake UR controller on 127.0.0.25:")
        assert len(res.stderr.strip().splitlines()) == 1
    finally:
        first.send_signal(signal.SIGINT)
        first.wait(10)
        first.stdout.close()
