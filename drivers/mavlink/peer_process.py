"""Run the autopilot peer in its own process and talk to its control/event lines.

Used by tests and the simulator: MAVSDK's client and server each own C++ threads, and
keeping them in separate processes is how they run on the robot (autopilot vs companion).
"""

from __future__ import annotations

import json
import queue
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from typing import Any

from runtime import DeviceError


class PeerProcess:
    """`with PeerProcess("udpout://127.0.0.41:14610") as peer: ...`"""

    def __init__(
        self,
        url: str,
        *,
        time_scale: float = 1.0,
        wind: float = 0.0,
        seed: int = 0,
        ready_timeout: float = 15.0,
    ) -> None:
        self.url = url
        self.cmd = [
            sys.executable,
            "-m",
            "drivers.mavlink.cli",
            "autopilot",
            "--mavlink",
            url,
            "--time-scale",
            str(time_scale),
            "--wind",
            str(wind),
            "--seed",
            str(seed),
        ]
        self.ready_timeout = ready_timeout
        self.events: list[dict[str, Any]] = []
        self._lock = threading.Lock()
        self._replies: queue.Queue[dict[str, Any]] = queue.Queue()
        self._proc: subprocess.Popen[str] | None = None

    def __enter__(self) -> PeerProcess:
        self._proc = subprocess.Popen(
            self.cmd,
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=subprocess.DEVNULL,
            text=True,
            bufsize=1,
        )
        ready = threading.Event()
        threading.Thread(target=self._read, args=(ready,), daemon=True).start()
        if not ready.wait(self.ready_timeout):
            self.close()
            raise DeviceError(
                f"autopilot peer on {self.url} did not print 'ready' within {self.ready_timeout:g} s"
            )
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _read(self, ready: threading.Event) -> None:
        assert self._proc is not None and self._proc.stdout is not None
        for line in self._proc.stdout:
            if line.startswith("ready "):
                ready.set()
                continue
            try:
                event = json.loads(line)
            except ValueError:
                continue
            with self._lock:
                self.events.append(event)
            if event.get("event") in (
                "stats",
                "link_fault",
                "wind_burst",
                "refusing",
                "bricks",
                "error",
            ):
                self._replies.put(event)

    def control(self, cmd: dict[str, Any], timeout: float = 5.0) -> dict[str, Any]:
        assert self._proc is not None and self._proc.stdin is not None
        while not self._replies.empty():
            self._replies.get_nowait()
        self._proc.stdin.write(json.dumps(cmd) + "\n")
        self._proc.stdin.flush()
        try:
            return self._replies.get(timeout=timeout)
        except queue.Empty:
            raise DeviceError(f"autopilot peer on {self.url}: no reply to {cmd['cmd']!r}") from None

    def stats(self) -> dict[str, Any]:
        return self.control({"cmd": "stats"})

    def mark(self) -> int:
        """Position in the event list, for `wait_event(..., since=mark)`."""
        with self._lock:
            return len(self.events)

    def wait_event(
        self, match: Callable[[dict[str, Any]], bool], timeout: float, since: int = 0
    ) -> dict[str, Any]:
        """The first event from index `since` on that matches, waiting up to `timeout` s."""
        deadline = time.monotonic() + timeout
        seen = since
        while time.monotonic() < deadline:
            with self._lock:
                new, seen = self.events[seen:], len(self.events)
            for e in new:
                if match(e):
                    return e
            time.sleep(0.01)
        raise TimeoutError(f"autopilot peer on {self.url}: no matching event within {timeout:g} s")

    def close(self) -> None:
        p, self._proc = self._proc, None
        if p is None:
            return
        try:
            if p.stdin:
                p.stdin.write('{"cmd": "quit"}\n')
                p.stdin.flush()
            p.wait(timeout=5)
        except (OSError, subprocess.TimeoutExpired):
            p.terminate()
            try:
                p.wait(timeout=3)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()
