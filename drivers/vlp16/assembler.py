"""Assemble VLP-16 packets into full revolutions, cut where the azimuth wraps past 0.

Packets are only checked on arrival (a few array reads); they are decoded in one batch when
a revolution completes. Points after the cut belong to the next revolution and are carried
over, so no firing is lost or duplicated. The first, partial revolution is not emitted.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field

import numpy as np

from drivers.vlp16 import decoder as d


@dataclass(frozen=True)
class Revolution:
    points: np.ndarray  # decoder.POINT_DTYPE; `time` in s since the first point
    stamp: float  # host time (s) of the first point
    packets: int


@dataclass
class Stats:
    packets: int = 0
    revolutions: int = 0
    dropped: Counter = field(default_factory=Counter)  # reason -> count

    @property
    def dropped_total(self) -> int:
        return sum(self.dropped.values())


class Assembler:
    def __init__(self, max_packets: int = 400) -> None:
        # 600 rpm gives 76 packets a revolution, 300 rpm about 151; a stream that never wraps
        # (a stuck or fake sensor) is flushed at max_packets rather than growing forever.
        self.max_packets = max_packets
        self.stats = Stats()
        self._pending: list[bytes] = []
        self._host: list[float] = []
        self._carry = np.zeros(0, d.POINT_DTYPE)  # time: us-relative to _carry_t0
        self._carry_t0 = 0.0  # sensor us of the carry's time base
        self._last_az: int | None = None
        self._started = False

    def add(self, packet: bytes, host_time: float) -> Revolution | None:
        """Feed one UDP payload; returns a revolution when this packet completes one."""
        try:
            az = d.check(packet)
        except d.PacketError as e:
            self.stats.dropped[e.reason] += 1
            return None
        self.stats.packets += 1
        prev = az[0] if self._last_az is None else self._last_az
        wraps = False
        for a in az:
            if a - prev < -18000:
                wraps = True
                break
            prev = a
        self._pending.append(packet)
        self._host.append(host_time)
        self._last_az = az[-1]
        if not wraps and len(self._pending) < self.max_packets:
            return None
        return self._cut()

    def _cut(self) -> Revolution | None:
        packets = d.as_packets(self._pending)
        t0 = float(packets["stamp"][0])
        pts = d.decode(packets, t0_us=t0)
        pts["time"] *= 1e6  # work in us against t0
        if len(self._carry):
            carry = self._carry.copy()
            # Rebase the carry onto t0 (hour wrap handled like the decoder).
            carry["time"] -= (t0 - self._carry_t0) % 3600e6
            pts = np.concatenate([carry, pts])
        drop = np.flatnonzero(np.diff(pts["azimuth"]) < -np.pi)
        cut = int(drop[0]) + 1 if len(drop) else len(pts)
        rev_pts, rest = pts[:cut], pts[cut:]
        n_packets = len(self._pending)
        # Host time of a point: the first pending packet's arrival, shifted by the sensor clock.
        host0 = self._host[0]
        self._pending, self._host = [], []
        out = None
        if self._started and len(rev_pts):
            first = float(rev_pts["time"][0])
            rev = rev_pts.copy()
            rev["time"] = (rev["time"] - first) * 1e-6
            out = Revolution(points=rev, stamp=host0 + first * 1e-6, packets=n_packets)
            self.stats.revolutions += 1
        self._started = self._started or bool(len(drop))
        self._carry = rest.copy()
        self._carry_t0 = t0
        return out
