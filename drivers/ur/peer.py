"""Run the fake UR controller in its own process and talk to its control channel.

Tests and the simulator use `FakeUrProcess`; the `brickwork peer ur` command runs the same
module in the foreground. The fake must not share a process with ur-rtde clients (GIL).
"""

from __future__ import annotations

import json
import select
import signal
import socket
import subprocess
import sys
import tempfile
import time
from typing import Any

from drivers.ur.errors import ConnectionLost
from drivers.ur.fake_controller import CONTROL_PORT


class FakeUrProcess:
    """A fake controller child process on `host` (its own 127.0.0.x: the UR ports are fixed)."""

    def __init__(
        self,
        host: str,
        time_scale: float = 1.0,
        unlock_delay: float = 5.0,
        contact_input: int = 0,
    ) -> None:
        self.host = host
        self.args = [
            sys.executable,
            "-m",
            "drivers.ur.fake_main",
            "--host",
            host,
            "--time-scale",
            str(time_scale),
            "--unlock-delay",
            str(unlock_delay),
            "--contact-input",
            str(contact_input),
        ]
        self.proc: subprocess.Popen[str] | None = None
        self._ctl: socket.socket | None = None
        self._ctl_file: Any = None
        self._stderr: Any = None

    def start(self, timeout: float = 15.0) -> FakeUrProcess:
        # stderr goes to a file, not a pipe: nobody drains it during a long simulation.
        self._stderr = tempfile.TemporaryFile()
        self.proc = subprocess.Popen(
            self.args, stdout=subprocess.PIPE, stderr=self._stderr, text=True
        )
        assert self.proc.stdout is not None
        ready, _, _ = select.select([self.proc.stdout], [], [], timeout)
        line = self.proc.stdout.readline().strip() if ready else ""
        if line != f"ready {self.host}":
            self.kill()
            self._stderr.seek(0)
            err = self._stderr.read().decode(errors="replace").strip().splitlines()
            detail = line or (err[-1] if err else f"no 'ready' line within {timeout:g} s")
            raise ConnectionLost(f"fake UR on {self.host} did not start: {detail}")
        return self

    def messages(self) -> str:
        """What the fake wrote to stderr so far (program halts, script errors)."""
        self._stderr.seek(0)
        return self._stderr.read().decode(errors="replace")

    def __enter__(self) -> FakeUrProcess:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def control(self, op: str, **kw: Any) -> dict[str, Any]:
        """Send one control-channel request (protective_stop, contact, surfaces, state, …)."""
        if self._ctl is None:
            self._ctl = socket.create_connection((self.host, CONTROL_PORT), timeout=5.0)
            self._ctl_file = self._ctl.makefile("rwb")
        self._ctl_file.write((json.dumps({"op": op, **kw}) + "\n").encode())
        self._ctl_file.flush()
        reply = json.loads(self._ctl_file.readline())
        if not reply.get("ok"):
            raise ValueError(f"fake UR {self.host}: {op}: {reply.get('error')}")
        return reply

    def _close_ctl(self) -> None:
        if self._ctl is not None:
            self._ctl_file.close()
            self._ctl.close()
            self._ctl = self._ctl_file = None

    def stop(self) -> None:
        """SIGTERM and wait (clients must be disconnected first)."""
        self._close_ctl()
        if self.proc is not None and self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            try:
                self.proc.wait(5.0)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        self._reap()

    def kill(self) -> None:
        """SIGKILL: the controller vanishes mid-whatever (the 'controller killed' fault)."""
        self._close_ctl()
        if self.proc is not None and self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait()
        self._reap()

    def _reap(self) -> None:
        if self.proc is not None:
            if self.proc.stdout is not None:
                self.proc.stdout.close()
        self.proc = None


def wait_port_free(host: str, port: int = 30004, timeout: float = 5.0) -> None:
    """After a kill the listening socket is gone at once; this guards against a slow exit."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        with socket.socket() as s:
            s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            try:
                s.bind((host, port))
                return
            except OSError:
                time.sleep(0.05)
