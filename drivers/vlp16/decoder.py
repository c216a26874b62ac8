"""VLP-16 data packets -> points, in numpy (VLP-16 User Manual rev. E, Sec. 9).

Why numpy and not velodyne-decoder: velodyne-decoder is a dev-only dependency here (a compiled
wheel, plus dpkt and pyyaml), while numpy is already on the robot; a vectorised decode of a
whole revolution costs well under a millisecond; and owning the decode lets the driver count
and drop malformed packets itself and cut revolutions at the exact firing. velodyne-decoder
stays as an independent cross-check in the tests.

A packet is 1206 bytes: 12 blocks of (flag 0xEEFF, azimuth in 0.01 deg, 32 x (distance in
2 mm, reflectivity)), then a u32 timestamp (us past the hour) and two factory bytes (return
mode, product id). Each block holds two firing sequences of the 16 lasers; the second
sequence's azimuth is interpolated halfway to the next block.

Output frame is REP-103 (x forward, y left, z up), as the ROS velodyne driver and
velodyne-decoder give it: x = R cos(w) cos(a), y = -R cos(w) sin(a), z = R sin(w) + offset;
`ring` numbers the beams by elevation, 0 the lowest (-15 deg), as both of those do.
"""

from __future__ import annotations

import struct
from typing import Final

import numpy as np

PACKET_SIZE: Final = 1206
BLOCKS: Final = 12
LASERS: Final = 16
FLAG: Final = 0xEEFF
PRODUCT_VLP16: Final = 0x22
MODE_STRONGEST, MODE_LAST, MODE_DUAL = 0x37, 0x38, 0x39

FIRING_US: Final = 2.304
SEQUENCE_US: Final = 55.296
BLOCK_US: Final = 2 * SEQUENCE_US  # 110.592
DISTANCE_UNIT: Final = 0.002  # m
VERTICAL_DEG: Final = np.array(
    [-15, 1, -13, 3, -11, 5, -9, 7, -7, 9, -5, 11, -3, 13, -1, 15], float
)
# Manual Table 9-1 "vertical correction": each laser sits a few mm above or below the optical
# centre. velodyne-decoder applies the same offsets.
VERTICAL_OFFSET_M: Final = 1e-3 * np.array(
    [11.2, -0.7, 9.7, -2.2, 8.1, -3.7, 6.6, -5.1, 5.1, -6.6, 3.7, -8.1, 2.2, -9.7, 0.7, -11.2]
)
# Ring = rank by elevation (0 = lowest beam), the ROS velodyne driver's convention.
RING_OF_LASER: Final = np.argsort(np.argsort(VERTICAL_DEG)).astype(np.uint16)

_BLOCK = np.dtype(
    [("flag", "<u2"), ("azimuth", "<u2"), ("returns", [("d", "<u2"), ("r", "u1")], 32)]
)
PACKET_DTYPE: Final = np.dtype(
    [("blocks", _BLOCK, BLOCKS), ("stamp", "<u4"), ("mode", "u1"), ("product", "u1")]
)
assert PACKET_DTYPE.itemsize == PACKET_SIZE

POINT_DTYPE: Final = np.dtype(
    [
        ("x", "<f4"),
        ("y", "<f4"),
        ("z", "<f4"),
        ("intensity", "<f4"),
        ("ring", "<u2"),
        ("time", "<f4"),  # s, relative to the first packet of the batch
        ("azimuth", "<f4"),  # rad, in [0, 2 pi): where the revolution is cut
    ]
)

_SIN_W = np.sin(np.radians(VERTICAL_DEG))
_COS_W = np.cos(np.radians(VERTICAL_DEG))


class PacketError(ValueError):
    """Why one packet was dropped; `reason` is a short key for counting."""

    def __init__(self, reason: str, detail: str) -> None:
        super().__init__(f"{reason}: {detail}")
        self.reason = reason


# Per-packet check runs ~750 times a second: plain bytes and struct, no numpy.
_HEADS = struct.Struct("<" + "HH96x" * BLOCKS)
_FLAGS = (FLAG,) * BLOCKS


def check(packet: bytes) -> tuple[int, ...]:
    """The 12 block azimuths of a well-formed VLP-16 data packet; PacketError otherwise."""
    if len(packet) != PACKET_SIZE:
        raise PacketError("wrong size", f"{len(packet)} bytes, expected {PACKET_SIZE}")
    heads = _HEADS.unpack_from(packet)
    if heads[0::2] != _FLAGS:
        raise PacketError("bad block flag", "a block does not start with FF EE")
    az = heads[1::2]
    if max(az) >= 36000:
        raise PacketError("bad azimuth", "azimuth beyond 359.99 deg")
    if packet[1204] not in (MODE_STRONGEST, MODE_LAST, MODE_DUAL):
        raise PacketError("bad return mode", f"unknown return mode 0x{packet[1204]:02x}")
    return az


def firing_azimuths(packets: np.ndarray) -> np.ndarray:
    """(n, 12, 2) azimuth in hundredths of a degree of each block's two firing sequences,
    unwrapped within the packet (may exceed 36000), using each packet's own block spacing."""
    az = packets["blocks"]["azimuth"].astype(np.float64)
    dual = packets["mode"] == MODE_DUAL
    step = np.where(dual, 2, 1)[:, None]
    # Gap between consecutive firings (dual mode repeats each azimuth in a block pair).
    az_u = np.unwrap(az, period=36000.0, axis=1)
    idx = np.arange(BLOCKS)[None, :]
    nidx = idx + step
    valid = nidx < BLOCKS
    nxt = np.where(valid, np.take_along_axis(az_u, np.minimum(nidx, BLOCKS - 1), axis=1), np.nan)
    gap = nxt - az_u
    # The last firing(s) of a packet have no successor: use the packet's mean gap.
    mean_gap = np.nanmean(np.where(valid, gap, np.nan), axis=1, keepdims=True)
    gap = np.where(valid, gap, mean_gap)
    return np.stack([az_u, az_u + gap / 2.0], axis=2), gap


def decode(packets: np.ndarray, t0_us: float | None = None) -> np.ndarray:
    """Decode an array of PACKET_DTYPE into points (POINT_DTYPE), zero-range returns dropped.

    Times come from the packets' own microsecond stamps, relative to `t0_us` (default: the
    first packet), corrected for the hour wrap.
    """
    packets = np.atleast_1d(packets)
    n = len(packets)
    if n == 0:
        return np.zeros(0, POINT_DTYPE)
    seq_az, gap = firing_azimuths(packets)  # (n,12,2), (n,12)
    laser = np.arange(LASERS)
    # Azimuth of every single firing: sequence azimuth + the share of the gap elapsed.
    frac = (laser * FIRING_US / BLOCK_US)[None, None, None, :]
    az = seq_az[..., None] + gap[..., None, None] * frac  # (n,12,2,16)
    az = np.radians(np.mod(az, 36000.0) / 100.0)
    dual = (packets["mode"] == MODE_DUAL)[:, None]
    firing = np.where(dual, np.arange(BLOCKS)[None, :] // 2, np.arange(BLOCKS)[None, :])
    stamp = packets["stamp"].astype(np.float64)
    first = stamp[0] if t0_us is None else t0_us
    rel = np.mod(stamp - first, 3600e6)  # us; the stamp wraps at the top of the hour
    t_us = (
        rel[:, None, None, None]
        + firing[:, :, None, None] * BLOCK_US
        + np.arange(2)[None, None, :, None] * SEQUENCE_US
        + laser[None, None, None, :] * FIRING_US
    )
    ret = packets["blocks"]["returns"].reshape(n, BLOCKS, 2, LASERS)
    r = ret["d"].astype(np.float64) * DISTANCE_UNIT
    keep = r > 0
    r, az, t_us = r[keep], az[keep], t_us[keep]
    ring = np.broadcast_to(laser, keep.shape)[keep]
    out = np.empty(len(r), POINT_DTYPE)
    horiz = r * _COS_W[ring]
    out["x"] = horiz * np.cos(az)
    out["y"] = -horiz * np.sin(az)
    out["z"] = r * _SIN_W[ring] + VERTICAL_OFFSET_M[ring]
    out["intensity"] = ret["r"][keep]
    out["ring"] = RING_OF_LASER[ring]
    out["time"] = t_us * 1e-6
    out["azimuth"] = az
    return out


def as_packets(raw: list[bytes]) -> np.ndarray:
    return np.frombuffer(b"".join(raw), PACKET_DTYPE)
