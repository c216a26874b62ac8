"""A VLP-16 on the network: simulated revolutions sent as UDP data packets, paced like the sensor.

The real sensor sends about 754 packets a second, evenly; this sends each revolution's 75
packets spread over its 100 ms (in bursts of a few milliseconds), with the packet timestamps
in microseconds past the hour of the wall clock, as a GPS-synchronised sensor does.
"""

from __future__ import annotations

import socket
import threading
import time
from collections.abc import Callable

import numpy as np

from services.sim.lidar import Vlp16Sim

BURST_S = 0.005  # send what is due every 5 ms


def parse_endpoint(text: str, option: str = "--to") -> tuple[str, int]:
    """`127.0.0.1:2368` -> ("127.0.0.1", 2368); ValueError with a one-line reason."""
    host, sep, port = text.rpartition(":")
    if not sep or not host:
        raise ValueError(f"{option}: {text!r} is not HOST:PORT (e.g. 127.0.0.1:2368)")
    try:
        p = int(port)
    except ValueError:
        raise ValueError(f"{option}: port {port!r} is not a number") from None
    if not 0 < p < 65536:
        raise ValueError(f"{option}: port {p} outside 1..65535")
    try:
        socket.inet_aton(host)
    except OSError:
        raise ValueError(f"{option}: {host!r} is not an IPv4 address") from None
    return host, p


class Vlp16Emitter:
    """Streams revolutions of `sim` seen from `pose_fn()` to `dest` until `stop` is set."""

    def __init__(
        self,
        sim: Vlp16Sim,
        pose_fn: Callable[[], np.ndarray],
        dest: tuple[str, int],
        rate_hz: float = 10.0,
        bind: str | None = None,
    ) -> None:
        if not 0 < rate_hz <= 20:
            raise ValueError(f"vlp16: rate must be in (0, 20] Hz, got {rate_hz}")
        self.sim, self.pose_fn, self.dest, self.period = sim, pose_fn, dest, 1.0 / rate_hz
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        if bind:
            self.sock.bind((bind, 0))
        self.sent = 0
        self.revolutions = 0

    def run(self, stop: threading.Event, revolutions: int = 0) -> None:
        """Send until `stop` is set (or `revolutions` revolutions, if > 0)."""
        t_next = time.monotonic()
        try:
            while not stop.is_set() and (revolutions <= 0 or self.revolutions < revolutions):
                us_past_hour = int((time.time() % 3600.0) * 1e6)
                packets = self.sim.packets(self.pose_fn(), t0_us=us_past_hour)
                t_rev = t_next
                for i, p in enumerate(packets):
                    due = t_rev + self.period * i / len(packets)
                    wait = due - time.monotonic()
                    if wait > BURST_S and stop.wait(wait):
                        return
                    self.sock.sendto(p, self.dest)
                    self.sent += 1
                self.revolutions += 1
                t_next += self.period
                lag = time.monotonic() - t_next
                if lag > self.period:  # fell behind (a slow machine): skip, don't burst
                    t_next = time.monotonic()
                elif lag < 0 and stop.wait(-lag):
                    return
        finally:
            self.sock.close()
