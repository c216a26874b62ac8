"""The autopilot peer's UDP link: our socket, MAVSDK behind a raw:// connection.

Owning the socket gives the peer two things MAVSDK's server plugins can't: a real link
cut (fault injection drops every datagram both ways), and the last word on COMMAND_ACKs.
ActionServer answers DO_SET_MODE itself and denies Hold; the peer answers those commands
through MavlinkDirectServer, so ActionServer's acks for them are dropped here.
"""

from __future__ import annotations

import socket
import threading
from collections import Counter
from collections.abc import Callable
from urllib.parse import urlparse

from runtime import DeviceError

from .frames import MSG_COMMAND_ACK, MSG_HEARTBEAT, command_ack, split_frames


def parse_udp_url(url: str) -> tuple[str, str, int]:
    """('udpin'|'udpout', host, port) of a MAVSDK-style URL; refuses to bind all interfaces."""
    u = urlparse(url)
    if u.scheme not in ("udpin", "udpout") or not u.hostname or not u.port:
        raise DeviceError(f"mavlink url {url!r}: expected udpin://HOST:PORT or udpout://HOST:PORT")
    if u.hostname in ("0.0.0.0", "::", ""):
        raise DeviceError(f"mavlink url {url!r}: refusing to bind all interfaces, give a host")
    return u.scheme, u.hostname, u.port


class RawUdpLink:
    """Moves datagrams between a UDP socket and a MAVSDK instance with a raw:// connection."""

    def __init__(self, url: str, deliver: Callable[[bytes], None]) -> None:
        self.url = url
        mode, host, port = parse_udp_url(url)
        self._deliver = deliver
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            self._sock.bind((host, port) if mode == "udpin" else (host, 0))
        except OSError as e:
            self._sock.close()
            raise DeviceError(f"mavlink url {url!r}: cannot bind: {e.strerror}") from e
        self._sock.settimeout(0.1)
        self._peer: tuple[str, int] | None = None if mode == "udpin" else (host, port)
        self._own_acks: set[int] = set()
        self._allowed: Counter[tuple[int, int]] = Counter()
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self.down = False  # fault injection: the radio link is cut
        self.rx_count = 0
        self.last_rx = 0.0
        self._clock: Callable[[], float] | None = None
        self.on_heartbeat: Callable[[], None] | None = None  # called once, on the first one sent
        self._thread = threading.Thread(target=self._rx_loop, name="mavlink-rx", daemon=True)

    def start(self, clock: Callable[[], float]) -> None:
        self._clock = clock
        self._thread.start()

    def answer_commands_ourselves(self, *commands: int) -> None:
        """From now on only acks announced with `allow_ack` go out for these commands."""
        self._own_acks.update(commands)

    def allow_ack(self, command: int, result: int) -> None:
        with self._lock:
            self._allowed[(command, result)] += 1

    def send(self, data: bytes) -> None:
        """MAVSDK's raw-bytes-out callback (called on MAVSDK threads)."""
        if self.down or self._peer is None:
            return
        keep = []
        for f in split_frames(data):
            if f.msg_id == MSG_HEARTBEAT and self.on_heartbeat is not None:
                hook, self.on_heartbeat = self.on_heartbeat, None
                hook()
            if f.msg_id == MSG_COMMAND_ACK:
                key = command_ack(f.payload)
                if key[0] in self._own_acks:
                    with self._lock:
                        if self._allowed[key] <= 0:
                            continue  # ActionServer's answer to a command we answer
                        self._allowed[key] -= 1
            keep.append(f.raw)
        if keep:
            try:
                self._sock.sendto(b"".join(keep), self._peer)
            except OSError:
                pass  # nobody listening yet: a radio link loses these too

    def _rx_loop(self) -> None:
        while not self._stop.is_set():
            try:
                data, addr = self._sock.recvfrom(65535)
            except (TimeoutError, ConnectionRefusedError):
                continue
            except OSError:
                return
            if self.down:
                continue
            if self._peer is None or self._peer != addr and self.url.startswith("udpin"):
                self._peer = addr
            self.rx_count += 1
            if self._clock:
                self.last_rx = self._clock()
            self._deliver(data)

    def close(self) -> None:
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout=1.0)
        self._sock.close()
