"""VLP-16 data packets: the sensor's own 1206-byte UDP payload, encoded from a revolution.

Layout (VLP-16 manual, shared/notes/drivers.md): 12 blocks of [0xFFEE flag, azimuth u16 in
0.01 deg, 32 x (distance u16 in 2 mm, reflectivity u8)] = two firing sequences of 16 lasers
per block; then a u32 timestamp in microseconds past the hour, return mode, product id.
"""

from __future__ import annotations

import numpy as np

PACKET_SIZE = 1206
BLOCKS_PER_PACKET = 12
SEQUENCES_PER_PACKET = 2 * BLOCKS_PER_PACKET
LASERS = 16
# Vertical angle of laser id 0..15, which is also the firing order within a sequence.
ELEVATION_DEG = np.array([-15, 1, -13, 3, -11, 5, -9, 7, -7, 9, -5, 11, -3, 13, -1, 15], float)
# Each laser sits a little above or below the optical centre (VLP-16 manual, vertical correction).
VERTICAL_OFFSET_M = 1e-3 * np.array(
    [11.2, -0.7, 9.7, -2.2, 8.1, -3.7, 6.6, -5.1, 5.1, -6.6, 3.7, -8.1, 2.2, -9.7, 0.7, -11.2]
)
FIRING_US = 2.304
SEQUENCE_US = 55.296
DISTANCE_UNIT = 0.002  # m
RETURN_STRONGEST = 0x37
PRODUCT_VLP16 = 0x22
FLAG = 0xEEFF  # the bytes FF EE, little endian

_RETURN = np.dtype([("distance", "<u2"), ("reflectivity", "u1")])
_BLOCK = np.dtype([("flag", "<u2"), ("azimuth", "<u2"), ("returns", _RETURN, (32,))])
PACKET_DTYPE = np.dtype(
    [
        ("blocks", _BLOCK, (BLOCKS_PER_PACKET,)),
        ("timestamp", "<u4"),
        ("mode", "u1"),
        ("product", "u1"),
    ]
)
assert PACKET_DTYPE.itemsize == PACKET_SIZE


def ring_of_laser() -> np.ndarray:
    """Ring number (0 = lowest beam) of each laser id, as ROS and velodyne_decoder number them."""
    return np.argsort(np.argsort(ELEVATION_DEG))


def encode(
    azimuth_cdeg: np.ndarray,
    distance: np.ndarray,
    reflectivity: np.ndarray,
    t0_us: int = 0,
) -> list[bytes]:
    """Packets of one or more revolutions.

    azimuth_cdeg: (S,) azimuth of each firing sequence in 0.01 deg; S a multiple of 24.
    distance: (S, 16) metres, 0 or NaN = no return; reflectivity: (S, 16) 0..255.
    """
    s = azimuth_cdeg.shape[0]
    if s % SEQUENCES_PER_PACKET:
        raise ValueError(f"vlp16: {s} sequences is not a whole number of packets (24 each)")
    n = s // SEQUENCES_PER_PACKET
    d = np.nan_to_num(np.asarray(distance, float), nan=0.0) / DISTANCE_UNIT
    d = np.clip(np.rint(d), 0, 65535).astype("<u2")
    pk = np.zeros(n, PACKET_DTYPE)
    blocks = pk["blocks"]
    blocks["flag"] = FLAG
    blocks["azimuth"] = (np.rint(azimuth_cdeg[0::2]).astype(np.int64) % 36000).reshape(n, 12)
    # Block b holds sequences 2b and 2b+1, lasers 0..15 then 0..15 again.
    blocks["returns"]["distance"] = d.reshape(n, 12, 32)
    blocks["returns"]["reflectivity"] = (
        np.clip(np.rint(reflectivity), 0, 255).astype("u1").reshape(n, 12, 32)
    )
    packet_us = SEQUENCES_PER_PACKET * SEQUENCE_US
    pk["timestamp"] = (t0_us + np.rint(np.arange(n) * packet_us)).astype(np.int64) % 3_600_000_000
    pk["mode"] = RETURN_STRONGEST
    pk["product"] = PRODUCT_VLP16
    raw = pk.tobytes()
    return [raw[i * PACKET_SIZE : (i + 1) * PACKET_SIZE] for i in range(n)]


def decode(packets: list[bytes]) -> np.ndarray:
    """(N, 5) float32 x y z intensity ring of every return; sensor frame x forward, y left, z up.

    A reference decoder for tests and for the driver; the second sequence of each block gets
    the azimuth halfway to the next block's, as the manual prescribes.
    """
    if not packets:
        return np.zeros((0, 5), np.float32)
    for p in packets:
        if len(p) != PACKET_SIZE:
            raise ValueError(f"vlp16: packet of {len(p)} bytes, expected {PACKET_SIZE}")
    pk = np.frombuffer(b"".join(packets), PACKET_DTYPE)
    az = pk["blocks"]["azimuth"].reshape(-1).astype(float)
    gap = np.diff(az, append=az[-1] + (az[-1] - az[-2] if az.size > 1 else 40.0)) % 36000
    seq = np.arange(32) // 16
    laser = np.arange(32) % 16
    t = seq * SEQUENCE_US + laser * FIRING_US
    az_f = (az[:, None] + gap[:, None] * t[None, :] / (2 * SEQUENCE_US)) * (np.pi / 18000.0)
    r = pk["blocks"]["returns"]["distance"].reshape(-1, 32) * DISTANCE_UNIT
    refl = pk["blocks"]["returns"]["reflectivity"].reshape(-1, 32).astype(np.float32)
    om = np.deg2rad(ELEVATION_DEG)[laser][None, :]
    xyz = np.stack(
        [r * np.cos(om) * np.cos(az_f), -r * np.cos(om) * np.sin(az_f), r * np.sin(om)], axis=-1
    )
    xyz[..., 2] += np.where(r > 0, VERTICAL_OFFSET_M[laser][None, :], 0.0)
    ring = np.broadcast_to(ring_of_laser()[laser], r.shape)
    ok = r > 0
    out = np.column_stack([xyz[ok], refl[ok], ring[ok]])
    return out.astype(np.float32)
