"""Child process that owns the ur-rtde clients; the async driver talks to it over a Pipe.

ur-rtde's constructors hold the GIL, its reconnect logic can block a call for tens of seconds,
and a client left connected to a vanished controller aborts its process at exit. All three stay
inside this process: the parent kills it when a call overruns, and never blocks its event loop.
Requests are (id, method, args); replies are (id, ok, result_or_message).
"""

from __future__ import annotations

import os
import socket
from multiprocessing.connection import Connection
from typing import Any

DASHBOARD_PORT = 29999


def _dashboard(host: str, command: str, timeout: float = 2.0) -> str:
    """One command on the dashboard server (text lines); returns the reply line."""
    with socket.create_connection((host, DASHBOARD_PORT), timeout=timeout) as s:
        f = s.makefile("rwb")
        f.readline()  # greeting
        f.write((command + "\n").encode())
        f.flush()
        reply = f.readline().decode(errors="replace").strip()
        f.write(b"quit\n")
        f.flush()
        return reply


class _Clients:
    def __init__(self, host: str, frequency: float) -> None:
        import rtde_control
        import rtde_io
        import rtde_receive

        self.host = host
        self.r = rtde_receive.RTDEReceiveInterface(host, frequency)
        self.io = rtde_io.RTDEIOInterface(host)
        self.c = rtde_control.RTDEControlInterface(host, frequency)

    def status(self) -> dict[str, Any]:
        r, c = self.r, self.c
        connected = bool(r.isConnected() and c.isConnected())
        prog = c.getAsyncOperationProgressEx()
        return {
            "connected": connected,
            "q": list(r.getActualQ()),
            "qd": list(r.getActualQd()),
            "tcp_pose": list(r.getActualTCPPose()),
            "robot_mode": int(r.getRobotMode()),
            "safety_status_bits": int(r.getSafetyStatusBits()),
            "protective_stop": bool(r.isProtectiveStopped()),
            "emergency_stop": bool(r.isEmergencyStopped()),
            "runtime_state": int(r.getRuntimeState()),
            "digital_in": int(r.getActualDigitalInputBits()),
            "digital_out": int(r.getActualDigitalOutputBits()),
            "async_running": bool(prog.isAsyncOperationRunning()),
            "program_running": bool(c.isProgramRunning()),
        }

    def move_j(self, q: list[float], speed: float, accel: float) -> bool:
        return bool(self.c.moveJ(q, speed, accel, True))

    def move_l(self, pose: list[float], speed: float, accel: float) -> bool:
        return bool(self.c.moveL(pose, speed, accel, True))

    def stop_l(self, decel: float) -> None:
        self.c.stopL(decel, False)

    def stop_j(self, decel: float) -> None:
        self.c.stopJ(decel, False)

    def set_outputs(self, indices: list[int], value: bool) -> bool:
        return all(self.io.setStandardDigitalOut(i, value) for i in indices)

    def set_tcp(self, offset: list[float]) -> bool:
        return bool(self.c.setTcp(offset))

    def reupload(self) -> bool:
        return bool(self.c.reuploadScript())

    def dashboard(self, command: str) -> str:
        return _dashboard(self.host, command)

    def close(self) -> None:
        """Stop the control script; the sockets close when this process exits.

        ur-rtde's disconnect() sleeps 0.5 s per client while holding the GIL, and a client
        whose controller vanished aborts the process in its destructor. The worker therefore
        ends with os._exit after stopScript: the kernel closes the three connections (the
        controller sees them end, as on any disconnect) and no destructor runs.
        """
        try:
            if self.c.isConnected() and self.c.isProgramRunning():
                self.c.stopScript()
        except RuntimeError:
            pass


def main(conn: Connection, host: str, frequency: float) -> None:
    try:
        clients = _Clients(host, frequency)
    except Exception as e:  # noqa: BLE001 - ur-rtde raises RuntimeError, ValueError, …
        conn.send(("error", str(e).splitlines()[0] if str(e) else type(e).__name__))
        conn.close()
        os._exit(1)  # no destructors: a half-built client set may not be safe to tear down
    conn.send(("ready", None))
    try:
        while True:
            try:
                req = conn.recv()
            except EOFError:
                break
            if req is None:
                break
            rid, method, args = req
            try:
                conn.send((rid, True, getattr(clients, method)(*args)))
            except Exception as e:  # noqa: BLE001 - every failure goes back to the parent
                conn.send((rid, False, f"{type(e).__name__}: {e}"))
    finally:
        clients.close()
        conn.close()
        os._exit(0)


if __name__ == "__main__":  # python -m drivers.ur._worker FD HOST FREQUENCY (started by the driver)
    import sys

    main(Connection(int(sys.argv[1])), sys.argv[2], float(sys.argv[3]))
