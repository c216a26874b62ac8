"""Contract: the real ur-rtde clients (receive, control, io) against the fake controller."""

from __future__ import annotations

import socket
import time
from collections.abc import Iterator

import numpy as np
import pytest
import rtde_control
import rtde_io
import rtde_receive

from drivers.ur import kinematics as kin
from drivers.ur.fake_arm import Profile
from drivers.ur.peer import FakeUrProcess

from .conftest import TIME_SCALE

HOST = "127.0.0.20"
pytestmark = pytest.mark.timeout(60)


@pytest.fixture(scope="module")
def clients(fake_ur: FakeUrProcess) -> Iterator[tuple]:
    r = rtde_receive.RTDEReceiveInterface(HOST, 125.0)
    io = rtde_io.RTDEIOInterface(HOST)
    c = rtde_control.RTDEControlInterface(HOST, 125.0)
    try:
        yield r, c, io
    finally:  # clients first, then (in the fixture above) the fake
        c.stopScript()
        c.disconnect()
        io.disconnect()
        r.disconnect()


def test_move_j_then_actual_tcp_pose_matches_forward_kinematics_within_1_mm(clients):
    r, c, _ = clients
    q = [0.3, -1.3, 1.4, -1.7, -1.5, 0.2]
    assert c.moveJ(q, 1.05, 1.4)
    assert np.allclose(r.getActualQ(), q, atol=1e-9)
    assert np.linalg.norm(np.subtract(r.getActualTCPPose()[:3], kin.forward(q)[:3])) < 1e-3


def test_move_l_reaches_the_pose_and_takes_the_profile_time(clients):
    r, c, _ = clients
    c.moveJ([0.0, -1.4, 1.5, -1.7, -1.57, 0.0], 1.05, 1.4)
    start = r.getActualTCPPose()
    target = list(start)
    target[0] += 0.2
    t0 = time.monotonic()
    assert c.moveL(target, 0.25, 1.2)
    wall = time.monotonic() - t0
    assert np.linalg.norm(np.subtract(r.getActualTCPPose()[:3], target[:3])) < 1e-3
    expected = Profile(0.2, 0.25, 1.2, 0.0).duration() / TIME_SCALE
    assert expected <= wall < expected + 0.5


def test_async_move_reports_progress_and_stop_l_brakes_it(clients):
    r, c, _ = clients
    start = r.getActualTCPPose()
    target = list(start)
    target[2] -= 0.3
    assert c.moveL(target, 0.1, 0.5, True)
    assert c.getAsyncOperationProgressEx().isAsyncOperationRunning()
    deadline = time.monotonic() + 5
    while r.getActualTCPPose()[2] > start[2] - 0.01 and time.monotonic() < deadline:
        time.sleep(0.005)
    c.stopL(2.0)
    assert not c.getAsyncOperationProgressEx().isAsyncOperationRunning()
    z = r.getActualTCPPose()[2]
    assert target[2] < z < start[2]


def test_standard_digital_outputs_show_in_the_output_bits(clients):
    r, _, io = clients
    assert io.setStandardDigitalOut(5, True)
    time.sleep(0.05)
    assert r.getActualDigitalOutputBits() & (1 << 5)
    assert io.setStandardDigitalOut(5, False)
    time.sleep(0.05)
    assert not r.getActualDigitalOutputBits() & (1 << 5)


def test_contact_switch_input_follows_the_control_channel(clients, fake_ur):
    r, _, _ = clients
    fake_ur.control("contact", value=True)
    time.sleep(0.05)
    assert r.getDigitalInState(0)
    fake_ur.control("contact", value=None)
    time.sleep(0.05)
    assert not r.getDigitalInState(0)


def test_injected_protective_stop_fails_the_move_and_dashboard_unlock_recovers(clients, fake_ur):
    r, c, _ = clients
    fake_ur.control("protective_stop")
    time.sleep(0.05)
    assert r.isProtectiveStopped()
    assert not c.moveJ([0.1, -1.4, 1.5, -1.7, -1.57, 0.0], 1.05, 1.4)
    time.sleep(0.15)  # the unlock delay, in simulated time
    assert _dashboard(HOST, "unlock protective stop") == "Protective stop releasing"
    assert c.reuploadScript()
    deadline = time.monotonic() + 2
    while not c.isProgramRunning() and time.monotonic() < deadline:
        time.sleep(0.01)
    assert c.moveJ([0.1, -1.4, 1.5, -1.7, -1.57, 0.0], 1.05, 1.4)


def test_dashboard_answers_the_common_commands(fake_ur):
    assert _dashboard(HOST, "PolyscopeVersion").startswith("URSoftware 5.")
    assert _dashboard(HOST, "is in remote control") == "true"
    assert _dashboard(HOST, "robotmode") == "Robotmode: RUNNING"
    assert _dashboard(HOST, "get serial number").isdigit()
    assert _dashboard(HOST, "fly to the moon").startswith("could not understand")


def _dashboard(host: str, command: str) -> str:
    with socket.create_connection((host, 29999), timeout=2) as s:
        f = s.makefile("rwb")
        assert f.readline().startswith(b"Connected: Universal Robots Dashboard Server")
        f.write(command.encode() + b"\n")
        f.flush()
        return f.readline().decode().strip()
