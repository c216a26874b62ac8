"""Test-side VLP-16 packet encoder, written from the VLP-16 manual independently of the driver.

Renders a wall at x = WALL_X (REP-103, x forward) into 1206-byte packets with the real
firing timing, so decoder tests have ground truth.
"""

from __future__ import annotations

import math
import struct

ELEVATION = [-15, 1, -13, 3, -11, 5, -9, 7, -7, 9, -5, 11, -3, 13, -1, 15]
WALL_X = 4.0


def wall_range(azimuth_deg: float, laser: int) -> float:
    a = math.radians(azimuth_deg)
    w = math.radians(ELEVATION[laser])
    forward = math.cos(w) * math.cos(a)
    if forward < 0.5:
        return 0.0
    return WALL_X / forward


def packets(
    n: int,
    rpm: float = 600.0,
    start_deg: float = 0.0,
    start_us: int = 0,
    mode: int = 0x37,
    scene=wall_range,
) -> list[bytes]:
    """`n` consecutive data packets, the first block firing at `start_deg`."""
    deg_per_us = rpm * 360.0 / 60e6
    out = []
    for k in range(n):
        t_pkt = start_us + k * 12 * 110.592 if mode != 0x39 else start_us + k * 6 * 110.592
        body = b""
        for b in range(12):
            firing = b if mode != 0x39 else b // 2
            t_block = t_pkt + firing * 110.592
            az_block = (start_deg + (t_block - start_us) * deg_per_us) % 360.0
            chans = b""
            for seq in range(2):
                for laser in range(16):
                    t = t_block + seq * 55.296 + laser * 2.304
                    az = (start_deg + (t - start_us) * deg_per_us) % 360.0
                    r = scene(az, laser)
                    if mode == 0x39 and b % 2 and r:
                        r += 0.5  # the second return of a dual pair lies further away
                    chans += struct.pack("<HB", round(r / 0.002), 10 * laser % 256)
            body += struct.pack("<HH", 0xEEFF, round(az_block * 100) % 36000) + chans
        stamp = round(t_pkt) % 3_600_000_000
        out.append(body + struct.pack("<IBB", stamp, mode, 0x22))
    return out


def revolution_packets(revs: float, rpm: float = 600.0, start_deg: float = 0.0) -> list[bytes]:
    per_rev = 60e6 / rpm / (12 * 110.592)
    return packets(math.ceil(revs * per_rev), rpm=rpm, start_deg=start_deg)
